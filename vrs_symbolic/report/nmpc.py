"""REPORT.md section: the paper's law against the per-module tracking NMPC (issue 27 item 3 and the NMPC rows of item 4).

:func:`nmpc_results` computes it: each scenario of :data:`NMPC_CASES` run with the paper's law
(``vrs_asmc``) and with ``law="nmpc"`` (the gain set's ``[nmpc]``), the tracking and link
metrics, each controller's step replayed alone on the very inputs it had in its run
(:func:`replay_step_times`: host time per module and per formation period, median and p99),
and the Cortex-M4F footprint of each controller's generated C (float profile). With
``instructions=True`` it adds the NMPC's instructions per control period counted under
qemu-arm (:func:`vrs_symbolic.codegen.nmpc_export.instruction_count`), slow. :func:`nmpc_markdown`
words it, with the claim row of the paper's Sec. 1 sentence that MPC is computationally costly.

``vrs reproduce`` runs it on a worker with 30 s runs (``report.run.NMPC_DURATION_S``: the NMPC
costs about a run's own length on fig10); ``python bench/bench_nmpc.py --report`` prints it with
the full scenario lengths and, with ``--instructions``, the qemu-arm instruction counts.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.report.common import _fmt

__all__ = ["NMPC_CASES", "NMPC_LAWS", "INSTRUCTION_STARTS", "REAL_TIME_BUDGET_S", "M4_CLOCK_HZ", "M4_CPI", "replay_step_times",
           "nmpc_results", "nmpc_markdown", "section_nmpc"]

#: The scenarios the section compares the laws on (linked where the formation has links).
NMPC_CASES = ("fig9", "fig10", "exp1", "exp2")
#: The laws compared: the paper's, and the NMPC.
NMPC_LAWS = ("vrs_asmc", "nmpc")
#: The rows of the comparison table (issue 27 item 4), per case: (label, gain set or None for the
#: scenario's own, law, scenario whose ``[baseline]`` constants the law takes or None). The paper's
#: law first and the NMPC last: the claim row compares those two.
COMPARISON_ROWS = (("paper law", None, "vrs_asmc", None), ("rate-aware", "paper-rate-aware", "vrs_asmc", None),
                   ("robust", "paper-robust", "vrs_asmc", None), ("ref. [4] fair", None, "individual_pid", "fig11-fair"),
                   ("NMPC", None, "nmpc", None))
PAPER_ROW, NMPC_ROW = COMPARISON_ROWS[0][0], COMPARISON_ROWS[-1][0]
#: One control period at 10 Hz: the real-time budget of a formation's controllers (issue 27's target).
REAL_TIME_BUDGET_S = 0.1
#: The closed loops of the instruction count (straight line at 1 m/s): a start 0.3 m and 0.2 rad off the
#: reference at 0.9 m/s (a transient, as after a disturbance), and a start on it at its speed (steady tracking).
INSTRUCTION_STARTS = {"offset start": (0.0, 0.3, 0.2, 0.9, 0.0), "on the reference": (0.0, 0.0, 0.0, 1.0, 0.0)}
#: The M4F estimate's assumptions: a 168 MHz Cortex-M4F (STM32F4 class) and 1.5 cycles per
#: instruction (loads, stores and branches above 1 cycle, FPU multiply-adds at 1-3).
M4_CLOCK_HZ = 168e6
M4_CPI = 1.5


def replay_step_times(result, repeat: int = 3):
    """Host seconds of each controller step of ``result``, replayed alone on its logged inputs.

    Every (period k, module i) step is called again with the compiled controller step Function
    of the run's law options, on the state the controller read, its reference sample and its
    controller state from the run's log; the fastest of ``repeat`` calls is kept. Returns
    ``(times (K, N), worst |tau - logged tau|)``: the second shows the replay is the run's.
    """
    from vrs_symbolic.sim.compiled import FastFunction, prepare

    sc, gs, m, plan = result.scenario, result.gains, result.modules, result.plan
    options = plan.law_options  # the law the run ran, with its numbers
    f = FastFunction(prepare(options.controller_function()))
    f.set("gains", plan.loop_parameters.controller_vector(options))
    f.set("model", gs.model.to_vector())
    f.set("dt", sc.dt)
    read = m.X[..., :5] + m.reading_error
    K, N = read.shape[:2]
    times, worst = np.full((K, N), np.inf), 0.0
    for k in range(K):
        for i in range(N):
            for name, value in (("q", read[k, i, :3]), ("V", read[k, i, 3:5]), ("q_r", m.logs["q_r"][k, i]),
                                ("V_r", m.logs["V_r"][k, i]), ("ctrl_state", m.C[k, i])):
                f.set(name, value)  # by name, outside the timed call
            for _ in range(repeat):
                t0 = time.perf_counter()
                f()
                times[k, i] = min(times[k, i], time.perf_counter() - t0)
            worst = max(worst, float(np.max(np.abs(f.result("tau") - m.logs["tau"][k, i]))))
    return times, worst


def _time_stats(times) -> dict:
    per_module, per_formation = times.ravel(), times.sum(axis=1)
    return {"module_median_s": float(np.median(per_module)), "module_p99_s": float(np.percentile(per_module, 99)),
            "formation_median_s": float(np.median(per_formation)),
            "formation_p99_s": float(np.percentile(per_formation, 99)), "n_modules": int(times.shape[1])}


def _paper_step_footprint(options) -> dict | None:
    """M4F footprint of the paper's module step (its generated C, float profile) as the NMPC's is measured."""
    from vrs_symbolic.codegen.nmpc_export import m4_footprint

    with tempfile.TemporaryDirectory(prefix="vrs_step_m4_") as tmp:
        gen = ca.CodeGenerator("module_step.c", {"with_header": False, "casadi_real": "float"})
        gen.add(options.controller_function())
        gen.generate(tmp + os.sep)
        return m4_footprint(Path(tmp) / "module_step.c")


def _nmpc_footprint(nmpc_options) -> dict | None:
    from vrs_symbolic.codegen.nmpc_export import export_nmpc_c, m4_footprint

    with tempfile.TemporaryDirectory(prefix="vrs_nmpc_m4_") as tmp:
        c_file, _ = export_nmpc_c(nmpc_options, tmp, precision="float")
        return m4_footprint(c_file)


def nmpc_results(cases=NMPC_CASES, *, repeat: int = 3, instructions: bool = False, duration_s: float | None = None) -> dict:
    """What the section shows: ``{"runs": {case: {law: {metrics, times}}}, "footprint": {law: sizes or None},
    "instructions": dict or None, "nmpc": NmpcOptions, "wall_s": seconds}``."""
    import warnings

    from vrs_symbolic.scenarios import load_scenario
    from vrs_symbolic.sim import plan_loop, simulate, with_law

    t0 = time.perf_counter()
    runs: dict = {}
    options_of: dict = {}
    for case in cases:
        runs[case] = {}
        for label, gains, law, constants_from in COMPARISON_ROWS:
            sc = with_law(load_scenario(case), law)
            if constants_from is not None:  # the baseline with its tuned constants (report/fair_baseline.py)
                sc = sc.replace(baseline_pid=load_scenario(constants_from).baseline_pid)
            with warnings.catch_warnings():  # the scenario's overrides apply to every gain set (said elsewhere)
                warnings.simplefilter("ignore")
                r = simulate(sc, gains=gains, duration_s=duration_s)
            times, worst = replay_step_times(r, repeat)
            runs[case][label] = {"metrics": compute_metrics(r), "times": _time_stats(times), "replay_mismatch": worst}
            options_of.setdefault(label, r.plan.law_options)  # the law that ran
    nmpc_plan = plan_loop(cases[0], law="nmpc")
    gs, nmpc_options = nmpc_plan.gains, nmpc_plan.law_options.controller.options
    footprint = {label: (_nmpc_footprint(nmpc_options) if label == NMPC_ROW else _paper_step_footprint(options))
                 for label, options in options_of.items()}
    counted = None
    if instructions:
        from vrs_symbolic.codegen.nmpc_export import instruction_count

        counted = {label: instruction_count(nmpc_options, gains=gs.nmpc, model=gs.model, x0=x0)
                   for label, x0 in INSTRUCTION_STARTS.items()}
    return {"runs": runs, "footprint": footprint, "instructions": counted, "nmpc": nmpc_options,
            "wall_s": time.perf_counter() - t0, "duration_s": duration_s}


def _ms(seconds) -> str:
    return f"{1e3 * seconds:.3g}"


def _kib(sizes) -> str:
    return "-" if sizes is None else f"{sizes['text'] / 1024:.1f}"


def nmpc_markdown(computed: dict) -> str:
    """The section's Markdown from :func:`nmpc_results`."""
    o = computed["nmpc"]
    fp = computed["footprint"]
    lines = [f"The per-module tracking NMPC (`--law nmpc`, `vrs_symbolic/symbolic/nmpc.py`): horizon N = {o.horizon} "
             f"control periods, {o.substeps} RK4 steps of eqs (15)-(16) per interval on the controller's nominal model, "
             f"torque bounds, multiple shooting, {o.solver} (qrqp QPs, Gauss-Newton Hessian), at most {o.max_iter} "
             "iterations per period, warm-started from the shifted last solution; weights from the gain set's `[nmpc]`. "
             + ("Each run as its scenario says" if computed.get("duration_s") is None else
                f"Each run as its scenario says but cut to {computed['duration_s']:g} s, every row alike (so fig10's "
                "paper-law figure is not the full run's of the tables above)")
             + " (linked where the formation has links). Host time: each controller step "
             "replayed alone on the inputs it had in its run, compiled (per module; per formation = the sum over the "
             "modules of one period). Code: the controller's generated C, float profile, `arm-none-eabi-gcc -Os` "
             "Cortex-M4F .text.", "",
             "| case | law | mean err after 5 s (m) | max err after 5 s (m) | link force max (N) | host us / module "
             "period, median / p99 | host ms / formation period, median / p99 | M4F .text (KiB) | diverged |",
             "|---|---|---|---|---|---|---|---|---|"]
    for case, by_law in computed["runs"].items():
        for law, run in by_law.items():
            m, t = run["metrics"], run["times"]
            lines.append(f"| {case} | {law} | {_fmt(m['mean_pos_err_after_5s_m'])} | {_fmt(m['max_pos_err_after_5s_m'])} "
                         f"| {_fmt(m['link_force_max_n'])} | {1e6 * t['module_median_s']:.3g} / {1e6 * t['module_p99_s']:.3g} "
                         f"| {_ms(t['formation_median_s'])} / {_ms(t['formation_p99_s'])} ({t['n_modules']} modules) "
                         f"| {_kib(fp[law])} | {_fmt(m['diverged'])} |")
    lines.append("")
    ratios = [by[NMPC_ROW]["times"]["module_median_s"] / by[PAPER_ROW]["times"]["module_median_s"]
              for by in computed["runs"].values()]
    ratio_time = min(ratios)  # the least of the cases: the claim's verdict rests on the cheapest
    span = f"{min(ratios):.0f}x" if len(ratios) == 1 else f"{min(ratios):.0f}-{max(ratios):.0f}x"
    worst_p99 = max(by[NMPC_ROW]["times"]["formation_p99_s"] for by in computed["runs"].values())
    tracks = all(by[NMPC_ROW]["metrics"]["mean_pos_err_after_5s_m"] <= by[PAPER_ROW]["metrics"]["mean_pos_err_after_5s_m"]
                 for by in computed["runs"].values())
    size_ratio = (None if fp[PAPER_ROW] is None or fp[NMPC_ROW] is None
                  else fp[NMPC_ROW]["text"] / fp[PAPER_ROW]["text"])
    ic = computed["instructions"] or {}
    m4_ms = {label: 1e3 * c["per_period"] * M4_CPI / M4_CLOCK_HZ for label, c in ic.items() if c is not None}
    fits_m4 = {label: ms < 1e3 * REAL_TIME_BUDGET_S for label, ms in m4_ms.items()}
    costly = ratio_time > 10 and (size_ratio is None or size_ratio > 10)
    parts = [f"{span} the host time per module step (median, by case)"]
    if size_ratio is not None:
        parts.append(f"{size_ratio:.0f}x the M4F .text ({fp[NMPC_ROW]['text'] / 1024:.0f} KiB against "
                     f"{fp[PAPER_ROW]['text'] / 1024:.1f} KiB)")
    host_ok = worst_p99 < REAL_TIME_BUDGET_S
    budget = [f"the worst per-formation p99 on the host is {_ms(worst_p99)} ms of the {_ms(REAL_TIME_BUDGET_S)} ms period"]
    for label, ms in m4_ms.items():
        budget.append(f"on a 168 MHz M4F, {label}: about {ms:.3g} ms per module period ({ic[label]['per_period'] / 1e6:.3g} M "
                      f"instructions per warm period of the float C under qemu-arm x {M4_CPI} cycles each, cold start "
                      f"{ic[label]['first'] / 1e6:.3g} M), " + ("within" if fits_m4[label] else "beyond") + " the 10 Hz budget")
    feasible = host_ok and all(fits_m4.values())
    verdict = (("**holds** relative to the paper's law" if costly else "**does not hold**") + f" ({'; '.join(parts)}); "
               + ("yet real-time feasible: " if feasible else "and not everywhere within budget: ") + "; ".join(budget))
    lines += ["| claim (paper, Sec. 1) | measured | verdict |", "|---|---|---|",
              f"| MPC is computationally costly for the modules | NMPC / paper law: {span} host time per module "
              f"step, formation p99 {_ms(worst_p99)} ms at 10 Hz | {verdict} |", ""]
    lines.append("- Tracking: the NMPC " + ("tracks no worse than" if tracks else "tracks worse than")
                 + " the paper's law on every case above (mean module error after 5 s).")
    lines.append(f"- Section computed in {computed['wall_s']:.0f} s on a worker of `vrs reproduce`, beside the "
                 "other jobs (host times under that load); `python bench/bench_nmpc.py --report` computes it alone, "
                 "at the scenarios' full lengths.")
    return "\n".join(lines)


def section_nmpc(**kwargs) -> str:
    """REPORT.md section: :func:`nmpc_markdown` of :func:`nmpc_results`."""
    return nmpc_markdown(nmpc_results(**kwargs))
