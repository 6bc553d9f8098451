"""REPORT section: the generated C in the closed loop (issue 24, software in the loop).

fig10 and exp2 are run twice more with the module controllers replaced by the ``module_step`` of
the C bundle that ``vrs codegen`` writes (``vrs simulate SCENARIO --controller c --precision
double|float``), one instance per module with its own state, and compared with the CasADi loop
of the same plan. :func:`sil_runs` computes; :func:`sil_markdown` only formats.
"""

from __future__ import annotations

import numpy as np

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.report.common import _fmt

__all__ = ["SIL_CASES", "SIL_PRECISIONS", "ARM_CASE", "ARM_DURATION_S", "sil_runs", "arm_runs", "sil_markdown", "section_sil"]

#: The scenarios of the section (issue 24: "a row per precision for fig10 and exp2").
SIL_CASES = ("fig10", "exp2")
#: The C bundle's ``casadi_real`` of each SIL row.
SIL_PRECISIONS = ("double", "float")


def _positions(result) -> np.ndarray:
    return np.asarray(result.modules.X[..., :2], float)


def sil_runs(cases=SIL_CASES) -> dict:
    """The CasADi loop and the C loop per precision of each case: ``{"rows": [...]}`` or, without a C
    compiler, ``{"rows": [], "skipped": reason}``.

    Each row: ``scenario``, ``controller`` (``casadi``, ``c-double``, ``c-float``), the metrics
    ``mean_pos_err_after_5s_m``, ``max_pos_err_after_5s_m``, ``link_force_rms_n``, ``diverged``, and
    against the CasADi loop of the same plan ``position_deviation_m`` (largest module position
    difference over the run; None when the runs differ in length) and ``mean_err_relative``
    (relative difference of the mean error after 5 s).
    """
    from vrs_symbolic.codegen.sil import c_module_step, controller_label
    from vrs_symbolic.sim import plan_run, run_plan
    from vrs_symbolic.sim.compiled import c_compiler

    if c_compiler() is None:
        return {"rows": [], "skipped": "no C compiler (cc, gcc or clang) on this machine"}
    rows = []
    for name in cases:
        plan = plan_run(name)
        reference = run_plan(plan)
        ref_metrics = compute_metrics(reference)
        runs = [("casadi", reference, ref_metrics)]
        for precision in SIL_PRECISIONS:
            step = c_module_step(plan.law_options, precision)
            result = run_plan(plan, module_loop="python", module_step=step)
            runs.append((controller_label("c", precision), result, compute_metrics(result)))
        for label, result, m in runs:
            same = result.modules.X.shape == reference.modules.X.shape
            deviation = float(np.max(np.abs(_positions(result) - _positions(reference)))) if same else None
            e, e_ref = m["mean_pos_err_after_5s_m"], ref_metrics["mean_pos_err_after_5s_m"]
            relative = abs(e - e_ref) / e_ref if (e is not None and e_ref) else None
            rows.append({"scenario": name, "controller": label,
                         **{k: m[k] for k in ("mean_pos_err_after_5s_m", "max_pos_err_after_5s_m", "link_force_rms_n",
                                              "diverged")},
                         "position_deviation_m": deviation, "mean_err_relative": relative})
    return {"rows": rows, "arm": arm_runs()}


#: The ARM closed loop of the section: fig10's first 10 s (issue 24, "a short case").
ARM_CASE, ARM_DURATION_S = "fig10", 10.0


def arm_runs() -> dict:
    """fig10's first 10 s with the module controllers built for 32-bit ARM under qemu against the same C
    built for the host, per precision: ``{"rows": [{precision, calls, position_deviation_m}]}``, or
    ``{"rows": [], "skipped": reason}`` without the cross tools."""
    from vrs_symbolic.codegen.arm_loop import arm_toolchain_missing, qemu_module_step
    from vrs_symbolic.codegen.sil import c_module_step
    from vrs_symbolic.sim import plan_run, run_plan

    missing = arm_toolchain_missing()
    if missing:
        return {"rows": [], "skipped": missing}
    plan = plan_run(ARM_CASE, duration_s=ARM_DURATION_S)
    rows = []
    for precision in SIL_PRECISIONS:
        host = run_plan(plan, module_loop="python", module_step=c_module_step(plan.law_options, precision))
        with qemu_module_step(plan.law_options, precision) as step:
            arm = run_plan(plan, module_loop="python", module_step=step)
            calls = step.calls
        same = arm.modules.X.shape == host.modules.X.shape
        rows.append({"precision": precision, "calls": calls,
                     "position_deviation_m": float(np.max(np.abs(_positions(arm) - _positions(host)))) if same else None})
    return {"rows": rows}


def sil_markdown(runs: dict) -> str:
    """The section's Markdown from :func:`sil_runs`."""
    lines = ["Each case run three times from the same plan: the CasADi loop, then the module controllers as "
             "the generated C of `vrs codegen` (`vrs simulate SCENARIO --controller c --precision double|float`: "
             "the bundle built once for the host and cached, one controller instance per module with its own state, "
             "stepped period after period with the plant of the toolkit). Deviation: the largest module position "
             "difference from the CasADi loop over the run. Issue 24's targets: double within 1e-9 m of the "
             "CasADi loop; float within 1 % of the double run's mean error after 5 s, no divergence where double "
             "converges. The on-board image (reference, tracking, admittance, estimator, PPC-PID and the path "
             "table) and its timing: docs/firmware.rst.", ""]
    if not runs["rows"]:
        return "\n".join(lines + [f"Not computed: {runs.get('skipped', 'no runs')}."])
    lines += ["| scenario | controller | mean pos err >5 s (m) | max pos err >5 s (m) | link force RMS (N) | diverged "
              "| deviation from CasADi (m) | mean err, relative to CasADi |",
              "|---|---|---|---|---|---|---|---|"]
    for r in runs["rows"]:
        relative = "-" if r["mean_err_relative"] is None else f"{r['mean_err_relative']:.2g}"
        deviation = "-" if r["position_deviation_m"] is None else f"{r['position_deviation_m']:.2g}"
        lines.append(f"| `{r['scenario']}` | `{r['controller']}` | {_fmt(r['mean_pos_err_after_5s_m'])} | "
                     f"{_fmt(r['max_pos_err_after_5s_m'])} | {_fmt(r['link_force_rms_n'])} | {_fmt(r['diverged'])} | "
                     f"{deviation} | {relative} |")
    verdicts = []
    for name in dict.fromkeys(r["scenario"] for r in runs["rows"]):
        by = {r["controller"]: r for r in runs["rows"] if r["scenario"] == name}
        double, single = by.get("c-double"), by.get("c-float")
        if double is None or single is None:
            continue
        d_ok = double["position_deviation_m"] is not None and double["position_deviation_m"] <= 1e-9
        e_d, e_f = double["mean_pos_err_after_5s_m"], single["mean_pos_err_after_5s_m"]
        f_ok = (e_d is not None and e_f is not None and abs(e_f - e_d) <= 0.01 * abs(e_d)
                and not (single["diverged"] and not double["diverged"]))
        verdicts.append(f"`{name}`: double {'within' if d_ok else '**not** within'} 1e-9 m of the CasADi loop; "
                        f"float {'within' if f_ok else '**not** within'} 1 % of double")
    lines += ["", "; ".join(verdicts) + "."]
    arm = runs.get("arm", {"rows": [], "skipped": "not run"})
    if arm["rows"]:
        parts = [f"{r['precision']}: {r['calls']} calls, largest module position difference "
                 f"{'-' if r['position_deviation_m'] is None else format(r['position_deviation_m'], '.2g')} m"
                 for r in arm["rows"]]
        lines += ["", f"On the target architecture: `{ARM_CASE}`'s first {ARM_DURATION_S:g} s with the module "
                      "controllers cross-compiled for 32-bit ARM (`arm-linux-gnueabihf-gcc`, static) and stepped under "
                      "`qemu-arm` (`vrs_symbolic.codegen.arm_loop`), against the same C built for the host: "
                  + "; ".join(parts) + "."]
    else:
        lines += ["", f"On the target architecture: not run ({arm.get('skipped', 'not run')})."]
    return "\n".join(lines)


def section_sil(cases=SIL_CASES) -> str:
    """Compute and format the section (for a worker of ``vrs reproduce``)."""
    return sil_markdown(sil_runs(cases))
