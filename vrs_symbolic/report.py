"""Run every scenario, write figures, metrics and ``reports/REPORT.md`` (``vrs reproduce``).

Every number in REPORT.md comes from this run (simulations with the exact laws, the verifier,
the tuned gain files present in ``gains/``); the prose around them is conditional on what was
measured, so the report cannot claim what the run did not show.
"""

from __future__ import annotations

import io
import json
import math
import os
import platform
import tempfile
import time
import warnings
from pathlib import Path as FsPath
from typing import Sequence

import casadi as ca
import numpy as np

from vrs_symbolic import __version__
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import REPO_ROOT, atomic_write_bytes, atomic_write_text, load_gains
from vrs_symbolic.symbolic.layouts import PLANT_STATE, TRACKING_ERROR, VELOCITY
from vrs_symbolic.formation import load_formation
from vrs_symbolic.scenarios import known_scenarios, load_scenario
from vrs_symbolic.report_common import _fmt, has_random_inputs  # noqa: F401 (has_random_inputs: public here)
from vrs_symbolic.report_passage import section_passage
from vrs_symbolic.report_robust import section_robust_layer
from vrs_symbolic.sim import GainsOverriddenWarning, simulate

#: Where :func:`~vrs_symbolic.report.reproduce` writes unless told otherwise.
DEFAULT_REPORT_DIR = REPO_ROOT / "reports"

TABLE_KEYS = (
    ("mean_pos_err_after_5s_m", "mean pos err >5 s (m)"),
    ("max_pos_err_after_5s_m", "max pos err >5 s (m)"),
    ("mean_speed_err_mps", "mean speed err (m/s)"),
    ("vrs_mean_cross_track_after_5s_m", "VRS mean XTE >5 s (m)"),
    ("vrs_max_cross_track_after_5s_m", "VRS max XTE >5 s (m)"),
    ("steering_total_variation_rad", "steering TV (rad)"),
    ("torque_saturation_fraction", "torque sat."),
    ("link_force_rms_n", "link force RMS (N)"),
    ("diverged", "diverged"),
    ("duration_s", "t end (s)"),
    ("wall_time_s", "wall (s)"),
)

READINGS = (
    ("eq (5) look-ahead", "L_d = k_kappa (k_v v_F + L0) tanh(kappa)/kappa, clamped to [L_min, L_max] (default reading; `reading = \"reduction\"` is the alternative)", "symbolic/pursuit.py lookahead_distance"),
    ("eq (5) curvature", "Menger curvature of the path points at s, s + h, s + 2h ahead of the projection, h = max(ds, 0.5 m)", "paths/geometry.py curvature_ahead"),
    ("eq (3) L_d", "the chord to the look-ahead point (equal to L_d when the point is at L_d; stays geometric when the VRS is farther than L_d from the path)", "symbolic/pursuit.py ppc_pid_step_function"),
    ("look-ahead point", "last exit of the circle of radius L_d within s + 3 L_d (at sharp corners the first exit can lie behind the corner)", "paths/geometry.py lookahead_point"),
    ("eq (6)", "v_F^d = max(v_min, v_max exp(-k_delta |delta_F|)), v_min = 0.5 m/s (not in the paper), capped near the end of an open path so that the VRS stops there", "symbolic/pursuit.py"),
    ("PID", "on e = v_F^d - v_F, output = VRS acceleration clamped to +-a_max, conditional-integration anti-windup; k_d = 0 (not given)", "symbolic/pursuit.py pid_speed_step"),
    ("eq (9)", "M_a dv_a/dt + B_a v_a = F_ext on the force vector (reading `vector`; the printed scalar form along phi is `compensation`, the module-velocity form `module_velocity`), one Euler step per control period; F_ext = the sum of the module's link forces at t_k; M_a = 200 kg, B_a = 150 N s/m (not in the paper)", "symbolic/frames.py admitted_reference_function"),
    ("links", "connectors between the module centres as long as the slots are apart, revolute joints at both ends, 2e4 N/m and 800 N s/m (not in the paper); tracks slip sideways against mu_turn m g", "symbolic/links.py, formations/*.toml"),
    ("eq (12)", "omega_r = omega_F (paper; `omega_r = \"heading_rate\"` gives d th_r/dt)", "symbolic/frames.py"),
    ("eq (13)", "th_r held while v_r < 1e-3 m/s; unwrapped so that it is continuous", "symbolic/frames.py reference_heading"),
    ("eq (16)", "Mbar = diag(m, I), Cbar = 0, Bbar = (1/r) [[1, 1], [-b, b]] for tau = (left, right); smoothed Coulomb + viscous rolling force and turning moment", "symbolic/module.py"),
    ("plant", "mass, inertia and resistance 20 % above the nominal model (resistance: force at equal velocity)", "params.py PlantParams"),
    ("eq (25)", "edot_c resolved exactly: sdot = D edot_c + K_s e_c with D = 1 + k_s1 sgn(e_c) z, so edot_c = -K_s e_c / D (`resolution = \"previous\"` uses last step's difference)", "symbolic/smc.py equivalent_torque"),
    ("eq (26)", "tau_sw = -gamma Bbar^-1 Mbar sat(s, eps), eps = 0.2 (not in the paper): on the nominal model sdot = -gamma D sat(s, eps)", "symbolic/smc.py switching_torque"),
    ("Vdot_c", "backward difference of V_c over one control period (what a microcontroller can compute)", "symbolic/smc.py"),
    ("Fig. 9 arrow", "l = (5, 5, 5), th = (0, 2pi/3, -2pi/3): fits the listed initial poses (printed geometry kept as `arrow3-printed`)", "formations/arrow3.toml"),
    ("Fig. 10 start", "heading offsets +0.1 pi for the front modules and -0.1 pi for the rear ones (signs lost in the text)", "scenarios/fig10.toml"),
    ("Fig. 10 noise", "uniform +-0.25 m/s added to each module's measured speed, seeded", "scenarios/fig10.toml"),
    ("Fig. 11 baseline of ref. [4]", "RECONSTRUCTED (the paper gives only k_p = 0.56, k_i = 0.098, k_d = 0.005): each module steers to its own desired point, v_c = v_r + PID(e_x), omega_c = omega_r + PID(phi), phi = bearing of p_i^d blended on the unit circle into the heading error within d_0 = 0.1 m (chosen), same gains on both channels, backward-difference derivative, rectangle-rule integral; the same ASMC torque layer below it, so only the kinematic layer differs from fig10", "symbolic/baseline.py"),
)




def run_scenarios(names, out_dir: FsPath, *, plots: bool = True, log=print, executor=None) -> dict:
    """Simulate each scenario; write its metrics and figures; return {name: (result, metrics)}.

    One line per scenario goes to ``log``; on an interactive terminal a progress bar runs below.
    With an ``executor`` (``concurrent.futures``-style) the figures are drawn there while the
    next scenario runs; this returns after every figure is written.
    """
    from vrs_symbolic.plots import plot_result
    from vrs_symbolic.progress import ProgressBar
    from vrs_symbolic.sim import prebuild_loop_functions

    names = list(names)
    # the module loops the scenarios need are independent builds: compile them side by side first
    prebuild_loop_functions(names)
    results, figures = {}, []
    with ProgressBar(len(names), "vrs reproduce", log=log, unit="scenario") as bar:
        for name in names:
            t0 = time.perf_counter()
            result = simulate(name)
            metrics = compute_metrics(result)
            (out_dir / "metrics").mkdir(parents=True, exist_ok=True)
            atomic_write_text(out_dir / "metrics" / f"{name}.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n")
            if plots:
                if executor is None:
                    plot_result(result, out_dir / "figures")
                else:
                    figures.append(executor.submit(rendered_figures, result))
            results[name] = (result, metrics)
            bar.write(f"  {name:22s} {time.perf_counter() - t0:6.2f} s  diverged={metrics['diverged']}")
            bar.update(postfix=name)
    for done in figures:  # only this process writes into out_dir: a stopped worker leaves nothing there
        for file_name, data in done.result().items():  # a figure that failed raises here
            atomic_write_bytes(out_dir / "figures" / file_name, data)
    return results


def rendered_figures(result) -> dict[str, bytes]:
    """The figures of one run as {file name: PNG bytes}, as :func:`vrs_symbolic.plots.plot_result`
    would write them (drawn in a scratch folder)."""
    from vrs_symbolic.plots import plot_result

    with tempfile.TemporaryDirectory(prefix="vrs_figures_") as scratch:
        return {FsPath(f).name: FsPath(f).read_bytes() for f in plot_result(result, scratch)}


def _executor(workers: int):
    """This process (1) or spawned workers that leave Ctrl-C to it (the campaign's executors)."""
    from vrs_symbolic.campaign.executors import open_executor

    return open_executor(workers)


def _stop(executor) -> None:
    """Cancel what is queued and end the workers now (they write no files: nothing is lost)."""
    processes = list((getattr(executor, "_processes", None) or {}).values())  # no public API before 3.14
    executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join()


def default_workers() -> int:
    """Processes :func:`~vrs_symbolic.report.reproduce` uses besides its own: two, or one on a single core."""
    return 2 if (os.cpu_count() or 1) > 1 else 1


def metrics_table(results) -> str:
    head = "| scenario | paper | " + " | ".join(label for _, label in TABLE_KEYS) + " |"
    sep = "|" + "---|" * (2 + len(TABLE_KEYS))
    rows = [head, sep]
    for name, (result, m) in results.items():
        rows.append(f"| `{name}` | {result.scenario.paper} | " + " | ".join(_fmt(m[k]) for k, _ in TABLE_KEYS) + " |")
    return "\n".join(rows)


def _reference_text(claim, ref) -> str:
    if claim.op == "between":
        return f"in [{_fmt(claim.band[0])}, {_fmt(claim.band[1])}]"
    if claim.op == "same_sign":
        return (f"sign of {_fmt(ref)}, magnitude in [{_fmt(abs(ref) / claim.factor)}, "
                f"{_fmt(abs(ref) * claim.factor)}]")
    return f"{claim.op} {_fmt(ref)}" if claim.factor == 1 else f"{claim.op} {claim.factor:g} x {_fmt(ref)}"


def claims_table(results, from_paper: bool = True, repeats: dict | None = None) -> str:
    """The claims of the paper (``from_paper``) or the toolkit's own targets, measured.

    ``repeats`` (scenario name -> :func:`repeat_rows`) adds each claim's spread over seeds: the
    mean of its metric with a Student-t 95 % interval, and the runs in which it holds with a
    Wilson 95 % interval (a claim against another scenario pairs run k with its run k). A
    scenario without random inputs is marked deterministic: every seed gives its one run.
    """
    repeated = repeats is not None
    head = "| scenario | claim | source | measured | reference | holds |"
    rows = [head + (f" over {CLAIM_REPEATS} seeds: mean [95 % CI] | holds in [95 % CI] |" if repeated else ""),
            "|---|---|---|---|---|---|" + ("---|---|" if repeated else "")]
    for name, (result, m) in results.items():
        for claim in result.scenario.claims:
            if claim.from_paper != from_paper:
                continue
            measured = m.get(claim.metric) if claim.metric else None
            if isinstance(measured, bool):  # "diverged <= 0": booleans compare as 0/1
                measured = float(measured)
            ref = None
            ref_text = "-"
            if claim.compare_to:
                other = results.get(claim.compare_to)
                if other is not None:
                    ref = other[1].get(claim.metric)
                    scale = "" if claim.factor == 1 else f"{claim.factor:g} x "
                    if claim.op == "between":
                        ref_text = (f"ratio to {scale}{_fmt(ref)} (`{claim.compare_to}`) in "
                                    f"[{_fmt(claim.band[0])}, {_fmt(claim.band[1])}]")
                    else:
                        ref_text = f"{claim.op} {scale}{_fmt(ref)} (`{claim.compare_to}`)"
                else:
                    ref_text = f"`{claim.compare_to}` not run"
            elif claim.value is not None or claim.op == "between":
                ref = claim.value
                ref_text = _reference_text(claim, ref)
            holds = claim.holds(measured, ref)
            verdict = {True: "yes", False: "**no**", None: "not measurable"}[holds]
            row = f"| `{name}` | {claim.text} | {claim.source} | {_fmt(measured)} | {ref_text} | {verdict} |"
            if repeated:
                row += " " + " | ".join(_claim_spread(claim, name, ref, results, repeats)) + " |"
            rows.append(row)
    return "\n".join(rows) if len(rows) > 2 else "_none in the scenarios run_"


CLAIM_REPEATS = 10  # seeds per scenario with random inputs, for the claims' intervals




def repeat_rows(name: str, repeats: int = CLAIM_REPEATS) -> list[dict] | None:
    """``trials.csv`` rows of ``repeats`` runs of scenario ``name`` that differ only in the seed
    (a campaign with nothing varied: trial k from (0, k)); None without random inputs."""
    from vrs_symbolic.campaign.trials import CampaignSpec, trial_rows

    if not has_random_inputs(load_scenario(name)):
        return None
    return trial_rows(CampaignSpec(name, repeats, vary="", seed=0), range(repeats))


def _claim_spread(claim, name, ref, results, repeats) -> tuple[str, str]:
    """The two interval cells of a claim: its metric over the seeds, and where it holds."""
    from vrs_symbolic.campaign.statistics import claim_holds_count, mean_interval

    own = repeats.get(name)
    other = repeats.get(claim.compare_to) if claim.compare_to else None
    if own is None and other is None:
        return "deterministic", "deterministic"
    if claim.metric is None or (claim.compare_to and claim.compare_to not in results):
        return "-", "-"
    n = len(own if own is not None else other)

    def series(rows, single):  # a scenario's metric per run; a deterministic one is its run n times
        if rows is None:
            return [single] * n
        if claim.metric not in rows[0]:
            return None
        return [float(r[claim.metric]) for r in rows]

    values = series(own, results[name][1].get(claim.metric))
    refs = series(other, ref) if claim.compare_to else [ref] * n
    if values is None or refs is None:
        return "not repeated", "not repeated"
    values = [float(v) if v is not None else math.nan for v in values]
    finite = [v for v in values if math.isfinite(v)]
    if len(finite) < 2:
        spread = f"no value in {n - len(finite)} of {n} runs"
    else:
        mean, (lo, hi) = mean_interval(finite)
        spread = f"{_fmt(mean)} [{_fmt(lo)}, {_fmt(hi)}]" + (f" ({len(finite)} of {n} runs)" if len(finite) < n else "")
    k, n, (lo, hi) = claim_holds_count(claim, values, refs)
    return spread, f"{k} of {n} [{lo:.2f}, {hi:.2f}]"


def _get(results, name, key):
    entry = results.get(name)
    return None if entry is None else entry[1].get(key)


def vrs_findings(results) -> str:
    if not all(n in results for n in ("fig6", "fig8a", "fig8b")):
        return "_fig6, fig8a and fig8b were not all run._"
    g = lambda n, k: _get(results, n, k)
    tv6, tv1, tv5 = (g(n, "steering_total_variation_rad") for n in ("fig6", "fig8a", "fig8b"))
    x6, x1, x5 = (g(n, "vrs_mean_cross_track_m") for n in ("fig6", "fig8a", "fig8b"))
    tradeoff = x1 < x6 < x5 and tv1 > tv6 > tv5
    lines = [
        f"- Dynamic look-ahead (fig6): mean cross-track error {x6:.4f} m over the run "
        f"({g('fig6', 'vrs_mean_cross_track_after_5s_m'):.4f} m after the first 5 s, max "
        f"{g('fig6', 'vrs_max_cross_track_after_5s_m'):.3f} m), steering total variation {tv6:.2f} rad.",
        f"- Static L_d = 1 m (fig8a): {x1:.4f} m, {tv1:.2f} rad. Static L_d = 5 m (fig8b): {x5:.4f} m, {tv5:.2f} rad.",
        ("- The paper's Fig. 8 trade-off **holds**: the small static look-ahead tracks closer but steers "
         "more, the large one steers more smoothly but tracks worse, and the dynamic look-ahead sits between."
         if tradeoff else
         "- The paper's Fig. 8 trade-off does **not** hold in this run: see the claims table."),
        _lookahead_at_worst(results["fig6"][0]),
    ]
    return "\n".join(lines)


def _lookahead_at_worst(result) -> str:
    """Where fig6's largest cross-track error after 5 s is, and what eq (5) did to L_d there (computed)."""
    v, n = result.vrs, result.n_steps
    t, after = v["t"][:n], v["t"][:n] >= 5.0
    if not after.any():
        return "- fig6 ends before 5 s: no look-ahead statement."
    xte, L_d, kappa = np.abs(v["cross_track"][:n]), v["L_d"][:n], v["kappa"][:n]
    k = int(np.flatnonzero(after)[np.argmax(xte[after])])
    median_L, median_kappa = float(np.median(L_d[after])), float(np.median(np.abs(kappa[after])))
    shorter = L_d[k] < median_L
    return (f"- fig6's largest cross-track error after 5 s, {xte[k]:.3f} m, is at t = {t[k]:.1f} s, where the path "
            f"curvature ahead is {abs(kappa[k]):.3f} 1/m (median after 5 s: {median_kappa:.3f} 1/m) and eq (5) gives "
            f"L_d = {L_d[k]:.2f} m against a median of {median_L:.2f} m: eq (5) "
            + ("**shortens** L_d there" if shorter else "does **not** shorten L_d there")
            + " (Fig. 7 analogue: `figures/fig6_lookahead.png`).")


def formation_findings(results) -> str:
    out = []
    if "fig9" in results:
        r9, m9 = results["fig9"]
        vr = r9.modules.logs["V_r"][:, :, VELOCITY.index("v")]
        if m9["diverged"]:
            out.append(
                f"- **fig9 as the paper states it (paper gains, 10 Hz) diverges**: the run stops at t = {m9['duration_s']:.1f} s "
                f"with a module {m9['max_pos_err_m']:.1f} m off its slot; torque saturation "
                f"{100 * m9['torque_saturation_fraction']:.0f} % of samples. We did not change the scenario to make it work; "
                "the variants below isolate the cause.")
        else:
            out.append(f"- fig9 (paper gains, 10 Hz): mean module position error after 5 s {m9['mean_pos_err_after_5s_m']:.3f} m.")
        out.append(f"- Module reference speeds in fig9 reach {np.nanmax(vr):.1f} m/s before the end of the run "
                   "(v_F up to 5 m/s plus l |omega_F| with l = 5 m at the outer slots).")
    for name in ("fig9-20hz", "fig9-100hz"):
        if name in results:
            r, m = results[name]
            vr = r.modules.logs["V_r"][:, :, VELOCITY.index("v")]
            out.append(f"- `{name}` (same case, faster control): diverged = {_fmt(m['diverged'])}, mean position error after "
                       f"5 s {_fmt(m['mean_pos_err_after_5s_m'])} m, max {_fmt(m['max_pos_err_after_5s_m'])} m; module "
                       f"reference speeds up to {np.nanmax(vr):.1f} m/s.")
    spins = [(n, results[n][0]) for n in ("fig9", "fig9-20hz", "fig9-100hz") if n in results]
    if spins:
        parts = []
        for name, r in spins:
            w_c, w = np.abs(r.modules.logs["V_c"][:, :, VELOCITY.index("omega")]), np.abs(r.modules.X[:, :, PLANT_STATE.index("omega")])
            k, i = np.unravel_index(np.nanargmax(w_c), w_c.shape)
            parts.append(f"`{name}` {np.nanmax(w_c):.0f} rad/s commanded (module {r.formation.names[i]} at t = "
                         f"{r.vrs['t'][k]:.1f} s, |e_y| = {abs(r.modules.logs['e'][k, i, TRACKING_ERROR.index('e_y')]):.2f} m), {np.nanmax(w):.1f} rad/s reached")
        K_y = spins[0][1].gains.module.K_y
        out.append("- The yaw-rate command of eq (21), omega_c = omega_r + v_r (K_y e_y + K_th sin e_th), grows with v_r "
                   f"and has no limit: at 5 m/s a lateral error of 3 m asks for 5 x {K_y:g} x 3 = {5 * K_y * 3:.0f} rad/s "
                   "(K_y of the gain set). Largest |omega_c|: "
                   + "; ".join(parts) + ". Where the torque limits cannot deliver it, the module spins about itself "
                   "and the position error peaks (the large 'max' errors above; the verifier's nonlinear sampled-data "
                   "check below starts from such errors). The paper's law has no limit on omega_c; the rate-aware "
                   "layer (section below) adds one.")
    if "fig10" in results:
        m10 = results["fig10"][1]
        out.append(f"- fig10 (paper gains, 10 Hz, speed noise +-0.25 m/s): mean module position error after 5 s "
                   f"{m10['mean_pos_err_after_5s_m']:.4f} m, max {m10['max_pos_err_after_5s_m']:.3f} m, diverged = "
                   f"{_fmt(m10['diverged'])}.")
        if "fig10-nominal-plant" in results:
            mn = results["fig10-nominal-plant"][1]
            ratio = mn["mean_pos_err_after_5s_m"] / m10["mean_pos_err_after_5s_m"]
            out.append(f"- `fig10-nominal-plant` (no model mismatch): {mn['mean_pos_err_after_5s_m']:.4f} m, "
                       f"{ratio:.2f} x fig10's: "
                       + ("the 20 % plant mismatch changes the error by less than 20 %, so most of the error comes from "
                          "sampling and noise, not from the mismatch." if abs(ratio - 1) < 0.2 else
                          "the 20 % plant mismatch accounts for a large part of fig10's error."))
    if "fig11" in results:
        # the Fig. 11 baseline of ref. [4] (reconstructed, symbolic/baseline.py) next to fig10
        r11, m11 = results["fig11"]
        pe11, ve11 = m11["mean_pos_err_after_5s_m"], m11["mean_abs_speed_err_after_5s_mps"]
        line = (f"- fig11, the Fig. 11 baseline of ref. [4], is a **reconstruction** (the paper gives only the PID gains; "
                f"`symbolic/baseline.py`; same ASMC torque layer, so only the kinematic layer differs from fig10): mean "
                f"module position error after 5 s {_fmt(pe11)} m (max {_fmt(m11['max_pos_err_after_5s_m'])} m), mean "
                f"|speed error| after 5 s {_fmt(ve11)} m/s, diverged = {_fmt(m11['diverged'])}.")
        m10 = results["fig10"][1] if "fig10" in results else None
        if m10 is None or m10["diverged"] or m11["diverged"] or not pe11 or not ve11:
            out.append(line + " No ratio to fig10: fig10 was not run, or a run diverged.")
        else:
            rp, rv = m10["mean_pos_err_after_5s_m"] / pe11, m10["mean_abs_speed_err_after_5s_mps"] / ve11
            out.append(
                line + f" Ratio fig10 / fig11 of the mean position error after 5 s: {rp:.2f} ({100 * rp:.0f} %); of the "
                f"mean |speed error| after 5 s: {rv:.2f}. The paper's \"approximately 10 %\" "
                + ("**holds** for this reconstruction (ratio <= 0.1)" if rp <= 0.1 else
                   "does **not** hold for this reconstruction (ratio > 0.1), although the baseline is worse")
                + "; the paper's method " + ("has" if rv < 1 else "does **not** have")
                + " smaller velocity errors than the baseline, " + ("as" if rv < 1 else "against what") + " the paper says.")
            # d_0 is the one unpublished number of the reconstruction: show how much the verdict rests on it
            sweep, verdicts = [], set()
            for d0 in (0.05, 0.1, 0.2, 0.5):
                m = (m11 if abs(d0 - r11.scenario.bearing_blend_m) < 1e-12
                     else compute_metrics(simulate(r11.scenario.replace(bearing_blend_m=d0))))
                pe = m["mean_pos_err_after_5s_m"]
                ratio = None if m["diverged"] or not pe else m10["mean_pos_err_after_5s_m"] / pe
                verdicts.add(ratio is not None and ratio <= 0.1)
                sweep.append(f"d_0 = {d0:g} m: {_fmt(pe)} m, ratio {'-' if ratio is None else f'{ratio:.2f}'}")
            out.append("  The baseline's error depends on d_0, the distance within which it steers on its heading error "
                       "instead of the bearing of its point (the bearing of a point beside the module is +-90 degrees: "
                       "a relay in the steering loop), same seed: " + "; ".join(sweep) + ". "
                       + ("The verdict on the 10 % claim is the same for every d_0 tried"
                          if len(verdicts) == 1 else
                          "The verdict on the 10 % claim thus rests on a choice the paper does not make")
                       + f"; d_0 = {r11.scenario.bearing_blend_m:g} m was fixed before any run.")
    if "exp1" in results:
        me = results["exp1"][1]
        out.append(f"- exp1 (simulated stand-in of experiment 1): mean position error {me['mean_pos_err_m']:.4f} m (paper: "
                   f"0.022 m measured), mean speed error {me['mean_speed_err_mps']:+.4f} m/s (paper: -0.051 m/s). The "
                   "path with sharp corners is our stand-in; the paper shows its path only as a figure.")
    if "exp2" in results:
        r2, m2 = results["exp2"]
        sc2 = r2.scenario
        low, high = (sc2.ground_mean - sc2.stick_slip_amplitude if sc2.ground_model == "zero_mean" else sc2.ground_mean,
                     sc2.ground_mean + sc2.stick_slip_amplitude)
        out.append(f"- exp2 (simulated stand-in of experiment 2, stick-slip ground, `[ground] model = "
                   f"\"{sc2.ground_model}\"`: resistance factor uniform in [{low:g}, {high:g}]): mean position error "
                   f"{m2['mean_pos_err_m']:.4f} m, {m2['mean_pos_err_after_5s_m']:.4f} m after 5 s (paper: 0.053 m "
                   f"measured), mean speed error {m2['mean_speed_err_mps']:+.4f} m/s (paper: -0.024 m/s).")
        if "exp2-biased" in results:
            mb = results["exp2-biased"][1]
            out.append(f"  On the biased ground of `exp2-biased` (factor in [1, 1.5], never below the model, on top of "
                       f"the plant's own 20 % mismatch; the ground exp2 ran on before issue 20) the same law gives "
                       f"{mb['mean_pos_err_m']:.4f} m, {mb['mean_pos_err_after_5s_m']:.4f} m after 5 s.")
        out.append("  Sensitivity to the ground model (the paper gives none), same seed:")
        out.append("")
        from vrs_symbolic import verify

        out.append("  | ground model | resistance multiplier range | mean position error (m) | max (m) | diverged | "
                   "largest plant-nominal mismatch at the top of the range, m/s^2 and rad/s^2 (gamma = "
                   f"{r2.gains.module.gamma:g}) |")
        out.append("  |---|---|---|---|---|---|")
        errors = []
        for model, amp in (("zero_mean", 0.0), ("zero_mean", 0.25), ("zero_mean", 0.5), ("biased", 0.25),
                           ("biased", 0.5), ("biased", 1.0)):
            case = sc2.replace(stick_slip_amplitude=amp, ground_model=model, ground_mean=1.0)
            m = compute_metrics(simulate(case))
            if model == "biased" or amp == 0.0:
                errors.append(m["mean_pos_err_m"])
            top = 1 + amp
            worst = r2.gains.with_overrides({"plant": {"friction_scale": r2.gains.plant.friction_scale * top}})
            mis = verify.smc_check(worst, verify.OperatingRegion(), n_samples=20_000)["plant"]["max_abs_mismatch"]
            span = f"[{1 - amp:g}, {top:g}]" if model == "zero_mean" else f"[1, {top:g}]"
            out.append(f"  | {model} | {span} | {m['mean_pos_err_m']:.4f} | {m['max_pos_err_m']:.3f} | "
                       f"{_fmt(m['diverged'])} | {mis[0]:.2f}, {mis[1]:.2f} |")
        out.append("")
        grows = all(b >= a for a, b in zip(errors, errors[1:]))
        out.append(f"  From the flattest to the roughest biased ground the mean error goes from {errors[0]:.4f} m to "
                   f"{errors[-1]:.4f} m ({errors[-1] / errors[0]:.1f} x)"
                   + (", growing with the ground variation: " if grows else ", not monotonically: ")
                   + "the sliding-mode layer absorbs a resistance mismatch only while the acceleration it causes stays "
                   "below gamma (see the verification section). A ground that varies about the model's resistance "
                   "costs far less than one that is always heavier.")
    return "\n".join(out)


def section_links(results) -> str:
    """Physically linked modules (issue 11): admittance on against off, with the independent modules."""
    from vrs_symbolic.verify.links import admittance_discrete_stability, linked_plant_passivity

    names = [n for n in ("fig10", "exp1", "exp2") if n in results and results[n][0].modules is not None
             and results[n][0].modules.links is not None]
    if not names:
        return "_No linked scenario was run._"
    gains = load_gains("paper")
    fms = {n: results[n][0].formation for n in names}
    links = [k for fm in fms.values() for k in fm.links]

    def span(values, unit):  # the shipped value, or its range over the formations' links
        lo, hi = min(values), max(values)
        return f"{lo:g} {unit}" if lo == hi else f"{lo:g}-{hi:g} {unit}"
    free = all(k.rot_stiffness_nm_per_rad == 0 for k in links)
    lines = [
        "The formations of " + ", ".join(f"`{n}` (`{fm.name}`, {fm.n_links} link{'' if fm.n_links == 1 else 's'})" for n, fm in fms.items())
        + " are linked (`formations/*.toml`): connectors of stiffness "
        + span([k.stiffness_n_per_m for k in links], "N/m") + " and damping " + span([k.damping_ns_per_m for k in links], "N s/m")
        + (", revolute joints free about the vertical axis (as in the paper)" if free else "")
        + f" (not in the paper: a bushed coupling that deflects {1e3 * 100.0 / max(k.stiffness_n_per_m for k in links):.0f} mm "
        "or more under 100 N). The tracks slip sideways against the ground "
        "(mu_turn m g), see `symbolic/links.py`. Each module senses the sum of its link forces at the control rate; "
        f"eq (9) runs on it (reading `{results[names[0]][0].scenario.admittance_reading}`) and eq (10) adds v_a to "
        "eq (8). Forces are sampled at the control instants.",
        "",
        "| scenario | run | mean pos err >5 s (m) | link force RMS (N) | RMS >5 s (N) | max (N) | max elongation (mm) | diverged |",
        "|---|---|---|---|---|---|---|---|",
    ]
    ratios = []
    for name in names:
        result, on = results[name]
        adm_default = result.extra.get("links", {}).get("admittance")
        other = compute_metrics(simulate(name, admittance=not adm_default))
        off, on = (other, on) if adm_default else (on, other)
        free = compute_metrics(simulate(name, links=False))
        for label, m in (("admittance on", on), ("admittance off", off), ("independent modules", free)):
            linked = m["link_force_rms_n"] is not None
            lines.append(f"| `{name}` | {label} | {_fmt(m['mean_pos_err_after_5s_m'])} | {_fmt(m['link_force_rms_n'])} | "
                         f"{_fmt(m.get('link_force_rms_after_5s_n'))} | {_fmt(m['link_force_max_n'])} | "
                         f"{_fmt(1e3 * m['link_stretch_max_m']) if linked else '-'} | {_fmt(m['diverged'])} |")
        ratios.append((name, on["link_force_rms_n"] / off["link_force_rms_n"],
                       on["mean_pos_err_after_5s_m"] / off["mean_pos_err_after_5s_m"]))
    lines.append("")
    lines.append("Admittance on / off: " + "; ".join(
        f"`{n}` RMS link force {f:.2f} x, mean error after 5 s {e:.2f} x" for n, f, e in ratios) + ". "
        + " ".join(f"In `{n}` the admittance " + ("lowers" if f < 0.95 else "does not lower" if f <= 1.05 else "raises")
                   + " the link force." for n, f, _ in ratios))
    stab = admittance_discrete_stability(gains.admittance, results[names[0]][0].scenario.dt)
    fm = results[names[0]][0].formation
    pas = linked_plant_passivity(fm.n_modules, fm.link_pairs(), fm.link_parameters(), n_samples=2000)
    light = gains.with_overrides({"admittance": {"M_a": 20.0, "B_a": 40.0}})
    with warnings.catch_warnings():  # the scenario's own gains with two values changed: its overrides apply
        warnings.simplefilter("ignore", GainsOverriddenWarning)
        light_m = compute_metrics(simulate(names[0], gains=light, admittance=True))
    a = gains.admittance
    lines += ["", f"Eq (9) at {1 / results[names[0]][0].scenario.dt:g} Hz with M_a = {a.M_a:g} kg, B_a = {a.B_a:g} N s/m: "
              f"dt B_a / M_a = {stab.ratio:.3f} "
              f"({'< 2: the Euler step is stable' if stab.stable else '>= 2: the Euler step is UNSTABLE'}; Euler pole "
              f"{stab.euler_pole:.3f}, exact discretisation {stab.exact_pole:.3f}). The loop through the links and the "
              f"module controllers is another matter: with the earlier placeholder M_a = 20 kg, B_a = 40 N s/m "
              f"(dt B_a / M_a = 0.2, stable on its own) `{names[0]}` reaches a mean error after 5 s of "
              f"{_fmt(light_m['mean_pos_err_after_5s_m'])} m and an RMS link force of {_fmt(light_m['link_force_rms_n'])} N. "
              "Passivity of the linked plant without "
              f"torques and ground resistance (`{fm.name}`, {pas.n_samples} random states): dE/dt + sum c (d|d|/dt)^2 "
              f"<= {pas.max_residual:.1e} W against damper powers up to {pas.scale:.1e} W; max dE/dt "
              f"{pas.max_energy_rate:.3g} W ({'passive' if pas.passive else 'NOT passive'}).",
              "", f"![links](figures/{names[-1]}_links.png)"]
    return "\n".join(lines)


def section_left_out() -> str:
    """What the simulated stand-ins leave out (fixed facts of the toolkit, not measurements)."""
    return "\n".join([
        "- Positions and velocities: in fig6-fig11 the controllers read the plant state exactly, except the seeded "
        "speed noise of fig10/fig11 (+-0.25 m/s), and so do exp1 and exp2; `exp1-sensors` and `exp2-sensors` read it "
        "through a `[sensors]` model (UWB position errors with outliers, IMU-aided heading and velocity, one period "
        "of latency) whose numbers are ours: the paper states neither its sensor accuracies nor its latency. The paper "
        "does not say how it fused UWB and IMU; the `-sensors-kf` cases filter the readings with a Kalman filter of "
        "ours (its noise levels reasoned, not tuned), the others read them raw.",
        "- Paths: fig6-fig11 use the paper's parametric curves (exact). exp1 and exp2 run on stand-in paths "
        "(`scenarios/exp1_path.csv`, `exp2_path.csv`): the paper shows its paths only as figures.",
        "- Ground: a resistance multiplier drawn per module and held 0.5 s stands in for the dirt of experiment 2; "
        "the paper gives no ground model.",
        "- Module model: the paper gives no numbers (30 kg, 2 kg m^2, tracks of params.py); the plant is 20 % off the "
        "nominal model in mass, inertia and resistance.",
        "- Links: the paper gives no connector geometry, stiffness or admittance gains; the numbers of the links "
        "section are ours. Link forces are sampled at the control rate (peaks between samples are missed).",
    ])


def section_verification(results, gains) -> str:
    """REPORT.md section from the verifier (continuous and sampled-data checks)."""
    from vrs_symbolic import verify

    return verify.report_section(results, gains)




def section_experiment_repeats(repeats: dict | None = None) -> str:
    """REPORT.md section: exp1 and exp2 as campaigns of :data:`CLAIM_REPEATS` runs (Sec. 4.3 as it was run).

    Only the seed of the random draws changes from run to run (sensor errors, the ground of exp2):
    :func:`repeat_rows`, trial k from (0, k). Means carry a Student-t 95 % interval, each claim
    the fraction of runs where it holds with a Wilson 95 % interval. ``repeats``: the rows
    already run (scenario name -> rows), else they are run here.
    """
    from vrs_symbolic.campaign.statistics import claim_holds_count, mean_interval

    names = ("exp1-sensors", "exp1-sensors-kf", "exp2-sensors", "exp2-sensors-kf")
    repeats = repeats or {}
    n = CLAIM_REPEATS
    lines = [f"The experiments ran each case five times on UWB positions with an IMU; here each is a campaign of "
             f"{n} runs (`vrs campaign NAME --trials {n} --vary ''`: only the seed of the sensor errors and "
             "of the ground changes), on `exp1-sensors` and `exp2-sensors`: exp1 and exp2 with the `[sensors]` model "
             "of those files (UWB sigma, outliers, IMU, latency). The `-kf` cases are the same runs with a "
             "constant-velocity Kalman filter per module (`[sensors] estimator = \"kalman\"`: UWB position and "
             "IMU-aided velocity, a chi-square gate against the outliers), whose position estimate the controller "
             "reads. Means with Student-t 95 % intervals; each claim holds in the fraction of runs "
             "shown, with a Wilson 95 % interval.", "",
             "The *sensed* columns are the error the robots themselves can measure: the position the controllers "
             "read (the UWB reading, or the filter's estimate, one period late) against the desired one "
             "(`mean_pos_err_sensed_m` of metrics.json; the true error is the simulated position against it).", "",
             "| scenario | mean pos err (m) | mean pos err >5 s (m) | sensed pos err (m) | sensed pos err >5 s (m) | "
             "mean speed err (m/s) | claim | holds in | 95 % interval |",
             "|---|---|---|---|---|---|---|---|---|"]
    rows_of = {}
    for name in names:
        sc = load_scenario(name)
        rows = rows_of[name] = repeats.get(name) or repeat_rows(name)

        def mean_ci(key):
            m, (lo, hi) = mean_interval([float(r[key]) for r in rows])
            return f"{m:.4f} [{lo:.4f}, {hi:.4f}]"

        first = True
        for claim in sc.claims:
            if claim.metric is None or claim.compare_to is not None or claim.value is None:
                continue
            k, n_runs, (lo, hi) = claim_holds_count(claim, [float(r[claim.metric]) for r in rows])
            cells = ([f"`{name}`", mean_ci("mean_pos_err_m"), mean_ci("mean_pos_err_after_5s_m"),
                      mean_ci("mean_pos_err_sensed_m"), mean_ci("mean_pos_err_sensed_after_5s_m"),
                      mean_ci("mean_speed_err_mps")] if first else ["", "", "", "", "", ""])
            lines.append("| " + " | ".join(cells + [claim.text, f"{k} of {n_runs}", f"[{lo:.2f}, {hi:.2f}]"]) + " |")
            first = False
    lines.append("")
    for raw in ("exp1-sensors", "exp2-sensors"):  # the filter against the raw readings, run k against run k
        key = "mean_pos_err_after_5s_m"
        diff = [float(a[key]) - float(b[key]) for a, b in zip(rows_of[f"{raw}-kf"], rows_of[raw])]
        m, (lo, hi) = mean_interval(diff)
        better = sum(d < 0 for d in diff)
        lines.append(f"- `{raw}-kf` against `{raw}`, paired by seed: the mean error after 5 s changes by {m:+.4f} m "
                     f"[{lo:+.4f}, {hi:+.4f}]; lower in {better} of {len(diff)} runs.")
    sensed = {name: float(np.mean([float(r["mean_pos_err_sensed_m"]) for r in rows_of[name]])) for name in names}
    true = {name: float(np.mean([float(r["mean_pos_err_m"]) for r in rows_of[name]])) for name in names}
    lines.append("- The paper's 0.022 m (exp1) and 0.053 m (exp2) are below the accuracy of UWB ranging (about 0.1 m), "
                 "so they are most likely the robots' own estimate of their error, not a ground truth. The "
                 "like-for-like figure here is the sensed error: "
                 + "; ".join(f"`{n}` {sensed[n]:.4f} m (true {true[n]:.4f} m)" for n in names) + ". "
                 + _sensed_verdict(sensed, true, {n: 0.022 if n.startswith("exp1") else 0.053 for n in names}))
    return "\n".join(lines)


def _sensed_verdict(sensed: dict, true: dict, paper: dict) -> str:
    """One sentence on the sensed error against the true one and the paper's figure, per case."""
    below_true = [f"`{n}`" for n in sensed if sensed[n] < true[n]]
    above_paper = all(sensed[n] > paper[n] for n in sensed)
    out = (f"The sensed error is above the true one in {len(sensed) - len(below_true)} of {len(sensed)} cases (the "
           "reading errors add to it)" + (f"; below it in {', '.join(below_true)}, where the controllers track "
                                          "their filtered estimate" if below_true else ""))
    return out + (". Even the like-for-like figure stays above the paper's in every case: the gap is not only "
                  "a matter of what is measured." if above_paper else
                  ". The like-for-like figure reaches the paper's in some cases.")


#: The robustness campaigns of REPORT (issue 14's fig10 variations, then each half alone, the
#: offsets without links, and the offsets as drawn, the connectors stretched at the start): label,
#: variations, trials, links (None: the scenario's). Small, for the
#: report's time; ``vrs campaign`` runs the 1000-trial one.
ROBUSTNESS_CAMPAIGNS = (
    ("plant and start offsets (issue 14's set)", "mass=0.3,inertia=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2", 40,
     None),
    ("plant only", "mass=0.3,inertia=0.3,resistance=0.4", 20, None),
    ("start offsets only", "offset_m=0.3,offset_rad=0.2", 20, None),
    ("start offsets only, links off", "offset_m=0.3,offset_rad=0.2", 20, False),
    ("start offsets only, stretched starts", "offset_m=0.3,offset_rad=0.2,stretched_starts", 20, None),
)


def campaign_summary(scenario: str, vary: str, trials: int, links: bool | None = None, seed: int = 0) -> dict:
    """``summary.json`` of a campaign run in memory (:func:`vrs_symbolic.campaign.runner.summarize`
    of the same trials ``vrs campaign`` would write)."""
    from vrs_symbolic.campaign.runner import expected_columns, summarize
    from vrs_symbolic.campaign.trials import CampaignSpec, trial_rows

    spec = CampaignSpec(scenario, trials, vary=vary, seed=seed, links=links)
    rows = trial_rows(spec, range(trials))
    header = expected_columns(spec)
    data = np.array([[float(r[c]) for c in header] for r in rows], float)
    return summarize(spec, header, data, scenario, load_scenario(scenario).claims)


def section_robustness(summaries=None, scenario: str = "fig10") -> str:
    """REPORT.md section: the paper's gains under the spread of a real fleet, as campaigns with intervals.

    ``summaries``: the :func:`campaign_summary` of each of :data:`ROBUSTNESS_CAMPAIGNS`, in order
    (run here when not given).
    """
    if summaries is None:
        summaries = [campaign_summary(scenario, vary, n, links) for _, vary, n, links in ROBUSTNESS_CAMPAIGNS]
    sc = load_scenario(scenario)
    linked = "with its physical links" if sc.links_enabled else "without links"
    threshold = summaries[0]["threshold_m"]
    lines = [f"Issue 14's target: with the paper's gains, at least 99 % of `{scenario}` runs ({linked}) stay bounded "
             f"(max module error after 5 s below {threshold:g} m, not diverged, no link broken) under mass and inertia "
             "+-30 %, ground resistance +-40 % and start offsets +-0.3 m, +-0.2 rad per module, each drawn uniformly "
             "per trial; linked, the perturbed starts are moved to the nearest poses with every connector at rest "
             "length (unless `stretched_starts` is asked for). "
             "Fractions with Wilson 95 % intervals, quantiles with percentile-bootstrap intervals; a driver is the "
             "Spearman rank correlation of a drawn parameter with the max error after 5 s. The campaigns are small "
             f"for the report's time: `vrs campaign {scenario} --trials 1000 --out DIR` runs the first at full size.",
             "",
             "| variations | trials | bounded | 95 % interval | diverged | p50 mean err >5 s (m) | p90 (m) | strongest driver |",
             "|---|---|---|---|---|---|---|---|"]
    for (label, *_), summary in zip(ROBUSTNESS_CAMPAIGNS, summaries):
        b = summary["bounded_fraction"]
        q = summary["mean_pos_err_after_5s_m"]
        drivers = {c: d["spearman_rho_with_max_err"] for c, d in summary["failure_drivers"].items()
                   if d["spearman_rho_with_max_err"] is not None}
        top = max(drivers, key=lambda c: abs(drivers[c])) if drivers else None
        driver = f"`{top}` (rho = {drivers[top]:+.2f})" if top else "-"
        lines.append(f"| {label} | {summary['completed']} | {summary['bounded']} ({b['value']:.2f}) | "
                     f"[{b['ci95'][0]:.2f}, {b['ci95'][1]:.2f}] | {summary['diverged']} | {_fmt(q['p50']['value'])} | "
                     f"{_fmt(q['p90']['value'])} | {driver} |")
    full, plant, offsets, unlinked, stretched = summaries
    lo, hi = full["bounded_fraction"]["ci95"]
    verdict = "holds" if lo >= 0.99 else ("does not hold" if hi < 0.99 else "is not settled by these trials")
    fraction = lambda summary: f"{summary['bounded_fraction']['value']:.2f}"
    peak = lambda summary: _fmt(summary.get("metric_means", {}).get("link_force_max_n", {}).get("mean"))
    plant_driver = plant["failure_drivers"].get("resistance_scale", {})
    lines += ["", f"The 99 % target **{verdict}** for the paper's gains (interval [{lo:.2f}, {hi:.2f}]). Where the "
              f"bounded fraction is lost: with the plant varied alone {fraction(plant)} of the runs stay bounded, and "
              f"the failures are the runs on a heavier ground (resistance factor {_fmt(plant_driver.get('mean_not_bounded'))} "
              f"on average in the runs not bounded, {_fmt(plant_driver.get('mean_bounded'))} in the others); with the "
              f"start offsets alone {fraction(offsets)} linked (the connectors at rest length at the start), "
              f"{fraction(stretched)} with the starts as drawn (the connectors stretched, as the campaigns before issue "
              f"20 started: peak link force {peak(stretched)} N on average, against {peak(offsets)} N at rest length), "
              "against {fraction(unlinked)} with the links off (p90 of the mean error "
              f"after 5 s, linked: {_fmt(offsets['mean_pos_err_after_5s_m']['p90']['value'])} m). "
              + (f"`{sc.formation}` declares no `force_limit_n` (a breakaway), so no link can break in these runs."
                 if not any(k.force_limit_n is not None for k in load_formation(sc.formation).links) else
                 f"{full.get('trials_with_broken_link')} trials of the first campaign broke a link (not bounded).")]
    return "\n".join(lines)


RATE_AWARE_CASES = ("fig9", "fig10", "fig9-cross9", "fig10-lemniscate")


def section_rate_aware() -> str:
    """REPORT.md section: the paper's law against ``gains/paper-rate-aware.toml`` (issue 12).

    Each case runs as its scenario says (linked where its formation has links); the verdicts
    are ``vrs verify --rate 10 --vr-max 13.3 --omega-max 1.4`` on both gain sets. Needs none of
    the report's runs.
    """
    from vrs_symbolic import verify
    from vrs_symbolic.tune.evaluate import resolve_case

    sets = {name: load_gains(name) for name in ("paper", "paper-rate-aware")}
    lines = ["`gains/paper-rate-aware.toml` keeps the paper's K_x, K_y, K_th and switches on the options of the "
             "rate-aware layer (speed-scheduled K_y, K_th derived from the verifier's one-period map, the |omega_c| "
             "limit, anti-windup of eq (22), the formation-aware speed cap of eq (6); `vrs verify --derive-schedule`). "
             "Mean module position error after 5 s (m), each case as its scenario runs it:", "",
             "| case | paper | paper-rate-aware | run time paper / rate-aware (s of motion) | diverged (paper, rate-aware) |",
             "|---|---|---|---|---|"]
    with warnings.catch_warnings():  # the cases' own overrides apply to both sets, by design
        warnings.simplefilter("ignore", GainsOverriddenWarning)
        for label in RATE_AWARE_CASES:
            sc, path, fm = resolve_case(label).load()
            m = {n: compute_metrics(simulate(sc, gains=g, path=path, formation=fm)) for n, g in sets.items()}
            p, r = m["paper"], m["paper-rate-aware"]
            lines.append(f"| {label} | {_fmt(p['mean_pos_err_after_5s_m'])} | {_fmt(r['mean_pos_err_after_5s_m'])} | "
                         f"{p['duration_s']:.1f} / {r['duration_s']:.1f} | {_fmt(p['diverged'])}, {_fmt(r['diverged'])} |")
    region = verify.OperatingRegion(vr_max=13.3, omega_r_max=1.4)
    lines.append("")
    for name, g in sets.items():
        res = verify.verify(g, rate_hz=10.0, region=region)
        checks = sorted({v.check for v in res.violations})
        lines.append(f"- `vrs verify --gains {name} --rate 10 --vr-max 13.3 --omega-max 1.4`: "
                     + ("**certified** (exit 0)" if res.ok else f"**not certified** (exit 1: {', '.join(checks)})"))
    lines.append("- A longer run time with the rate-aware set is the cost of the speed cap: the formation slows where "
                 "an outer module's reference speed would leave the certified range.")
    lines.append("- The stability map over control rate and reference speed, both laws, with simulated fig9 runs: "
                 "`reports/evidence/stability_map.png`, from `vrs verify --gains paper-rate-aware --map --omega-max 1.4 "
                 "--out reports/evidence/stability_map.png` (not rerun by `vrs reproduce`).")
    return "\n".join(lines)


def section_tuning(results) -> str:
    from vrs_symbolic import tune
    from vrs_symbolic.tune.evaluate import error_breakdown_markdown
    from vrs_symbolic.tune.landscape import evidence_section

    with warnings.catch_warnings():
        # the tuned sets run each case with its scenario's overrides, as the tuner did: by design
        warnings.simplefilter("ignore", GainsOverriddenWarning)
        text = tune.report_section(results)
        breakdown = error_breakdown_markdown("fig9")
    if breakdown:
        # the numbers are in the table (computed by this run); no fixed prose repeats them
        text += ("\n\n### Where the fig9 error comes from\n\n" + breakdown + "\nPer tuned set: when the largest "
                 "error after 5 s occurs, how much of the error the window after it holds, the error outside it, how "
                 "far the integral z of eq (22) winds up and how often the torques saturate.")
    evidence = evidence_section()
    if evidence:
        text += ("\n\n### What the tuned gains can reach at all (`vrs landscape`)\n\n"
                 "Exact simulations over a grid of gains, refined locally, with and without the stability constraint of "
                 "`vrs tune`; computed by the command named under each table (minutes, so not rerun by `vrs reproduce`)."
                 "\n\n" + evidence)
    return text


def write_report(results, out_dir: FsPath, *, wall_s: float, sections: dict[str, str],
                 repeats: dict | None = None) -> FsPath:
    gains = load_gains("paper")
    import control

    buf = io.StringIO()
    w = lambda s="": buf.write(s + "\n")
    w("# vrs-symbolic: reproduction of Wei et al. (2024)")
    w()
    w(f"Generated by `vrs reproduce` (vrs-symbolic {__version__}, casadi {ca.__version__}, python-control "
      f"{control.__version__}, Python {platform.python_version()}) in {wall_s:.0f} s. Gain set `gains/paper.toml` "
      f"(digest `{gains.digest()}`). Every number below comes from this run; the per-scenario metrics are in "
      "`metrics/`, the figures in `figures/`.")
    w()
    w("## Readings of the paper used")
    w()
    w("The text of the paper lost signs and operators, and leaves several values open ([docs/readings.rst](../docs/readings.rst) "
      "says which reading of each equation the toolkit uses, and why). The toolkit "
      "makes each choice explicit; these are the ones behind every number here.")
    w()
    w("| item | reading used | where |")
    w("|---|---|---|")
    for item, reading, where in READINGS:
        w(f"| {item} | {reading} | `{where}` |")
    w()
    w("## Results")
    w()
    w(metrics_table(results))
    w()
    w("XTE: cross-track error of the VRS. Position error: |p_i - p_i^d| of each module, averaged over modules and time.")
    w()
    w("## The paper's claims next to what was measured")
    w()
    w("Claims the paper makes (its simulations and experiments), each checked as the paper words it: a figure the "
      "paper reports holds within a band around it, a signed figure when it has the paper's sign and a magnitude "
      "within the stated factor of the paper's both ways, a comparison with another scenario as a ratio band or an "
      "ordering; the band is written in the claim.")
    if repeats is not None:
        w()
        w(f"'measured' is the scenario's own run (its seed); the last two columns are {CLAIM_REPEATS} runs of the "
          "scenario that differ only in the seed of its random inputs (a campaign with nothing varied): the metric's "
          "mean with a Student-t 95 % interval, and the runs in which the claim holds, with a Wilson 95 % interval. A "
          "claim against another scenario pairs run k with that scenario's run k. Deterministic: the scenario has no "
          "random input, so every seed gives its one run.")
    w()
    w(claims_table(results, from_paper=True, repeats=repeats))
    w()
    w("## The toolkit's own targets")
    w()
    w("Targets set by the toolkit's issues, not by the paper.")
    w()
    w(claims_table(results, from_paper=False, repeats=repeats))
    w()
    w("## VRS path following (Sec. 4.1, Figs. 6-8)")
    w()
    w(vrs_findings(results))
    w()
    w("![fig6](figures/fig6_vrs.png)")
    w()
    w("## Coordinated motion (Sec. 4.2-4.3, Figs. 9-10, experiments)")
    w()
    w(formation_findings(results))
    w()
    w("![fig10](figures/fig10_modules.png)")
    w()
    for title, text in sections.items():
        w(f"## {title}")
        w()
        w(text)
        w()
    path = out_dir / "REPORT.md"
    atomic_write_text(path, buf.getvalue())
    return path


def selected_scenarios(names: Sequence[str] | None = None) -> list[str]:
    """The scenarios a reproduction runs: ``names``, each checked, or every known one.

    Raises
    ------
    ValueError
        An unknown scenario (the message lists the known ones).
    """
    names = list(names) if names else known_scenarios()
    for name in names:
        load_scenario(name)  # fail before any simulation, with the list of known scenarios
    return names


def reproduce(out_dir: str | os.PathLike = DEFAULT_REPORT_DIR, scenarios: Sequence[str] | None = None, *,
              plots: bool = True, log=print, workers: int | None = None) -> FsPath:
    """Run the scenarios and write ``metrics/``, ``figures/``, ``metrics.csv`` and ``REPORT.md``.

    Parameters
    ----------
    out_dir : path
        Output folder (created if missing); default ``reports/`` of the checkout.
    scenarios : sequence of str, optional
        Scenario names (default: every known scenario).
    plots : bool
        Draw the figures.
    log : callable
        Receives one line per scenario as it completes.
    workers : int, optional
        Worker processes besides this one (default :func:`default_workers`): the figures and
        the sections that need none of the runs (tuned gains, the rate-aware law) are made
        there while this process simulates. ``1`` does everything here, in order. The files
        are the same.

    Returns
    -------
    Path
        The ``REPORT.md`` written.
    """
    t0 = time.perf_counter()
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")
    names = selected_scenarios(scenarios)
    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gains = load_gains("paper")
    executor = _executor(workers)
    try:
        tuning = executor.submit(section_tuning, None)  # re-simulates on its own: needs none of the runs
        rate_aware = executor.submit(section_rate_aware)  # likewise
        robust = executor.submit(section_robust_layer)  # likewise
        # the seeds of every scenario with random inputs (the claims' intervals), and the experiments'
        experiments = ("exp1-sensors", "exp1-sensors-kf", "exp2-sensors", "exp2-sensors-kf")
        wanted = [n for n in dict.fromkeys([*names, *experiments]) if has_random_inputs(load_scenario(n))]
        pending = {n: executor.submit(repeat_rows, n) for n in wanted}
        campaigns = [executor.submit(campaign_summary, "fig10", vary, n, links)
                     for _, vary, n, links in ROBUSTNESS_CAMPAIGNS]
        results = run_scenarios(names, out, plots=plots, log=log, executor=executor)
        repeats = {n: f.result() for n, f in pending.items()}
        sections = {
            "Physically linked modules: admittance on against off (eqs (9)-(10))": section_links(results),
            "Sec. 4.3 as it was run: the experiments repeated, with sensor errors": section_experiment_repeats(repeats),
            "Robustness: the paper's gains under a fleet's spread (`vrs campaign`)":
                section_robustness([f.result() for f in campaigns]),
            "Through a narrow passage: the formation changes shape, the links hold (issue 21)":
                section_passage(results, out / "figures"),
            "What the simulation leaves out": section_left_out(),
            "Stability verification (`vrs verify`)": section_verification(results, gains),
            "Deployable at 10 Hz: the rate-aware law (`gains/paper-rate-aware.toml`)": rate_aware.result(),
            "Robust to the ground: the robust torque layer (`gains/paper-robust.toml`)": robust.result(),
            "Tuned gains (`vrs tune`)": tuning.result(),
        }
    except BaseException:
        # Ctrl-C or a failure: stop at once instead of drawing the queued figures first
        _stop(executor)
        raise
    executor.shutdown(wait=True)
    rows = io.StringIO()
    keys = [k for k, _ in TABLE_KEYS]
    rows.write("scenario," + ",".join(keys) + "\n")
    for name, (_, m) in results.items():
        rows.write(name + "," + ",".join("" if m[k] is None else str(m[k]) for k in keys) + "\n")
    atomic_write_text(out / "metrics.csv", rows.getvalue())
    return write_report(results, out, wall_s=time.perf_counter() - t0, sections=sections, repeats=repeats)
