"""REPORT.md's findings on the paper's figures (Secs. 4.1-4.3), and what the simulation leaves out.

The findings read the report's runs; where a finding needs runs of its own (the ground models
of exp2) they are computed first
(:func:`ground_sensitivity`) and the prose receives them.
"""

from __future__ import annotations

import numpy as np

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.report.common import _fmt
from vrs_symbolic.sim import simulate
from vrs_symbolic.symbolic.layouts import PLANT_STATE, TRACKING_ERROR, VELOCITY

__all__ = ["GROUND_CASES", "vrs_findings", "ground_sensitivity", "findings_runs",
           "formation_findings", "section_left_out"]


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


#: The ground models of exp2 that :func:`ground_sensitivity` runs: (``[ground] model``, amplitude).
GROUND_CASES = (("zero_mean", 0.0), ("zero_mean", 0.25), ("zero_mean", 0.5), ("biased", 0.25), ("biased", 0.5),
                ("biased", 1.0))


def ground_sensitivity(results) -> list[tuple] | None:
    """exp2 on each of :data:`GROUND_CASES`, same seed: ``(model, amplitude, metrics, mismatch)``, the
    mismatch being the verifier's largest plant-nominal acceleration mismatch at the top of the
    range; None without exp2."""
    from vrs_symbolic import verify

    if "exp2" not in results:
        return None
    r2 = results["exp2"][0]
    out = []
    for model, amp in GROUND_CASES:
        case = r2.scenario.replace(stick_slip_amplitude=amp, ground_model=model, ground_mean=1.0)
        m = compute_metrics(simulate(case))
        worst = r2.gains.with_overrides({"plant": {"friction_scale": r2.gains.plant.friction_scale * (1 + amp)}})
        mis = verify.smc_check(worst, verify.OperatingRegion(), n_samples=20_000)["plant"]["max_abs_mismatch"]
        out.append((model, amp, m, mis))
    return out


def findings_runs(results) -> dict:
    """The runs :func:`formation_findings` shows besides the report's: ``{"ground": ...}`` (the baseline's
    d_0 sweep is the fair-baseline section's, :mod:`vrs_symbolic.report.fair_baseline`)."""
    return {"ground": ground_sensitivity(results)}


def formation_findings(results, runs: dict | None = None) -> str:
    """Coordinated motion (Figs. 9-11, the experiments) from the report's runs and :func:`findings_runs`
    (computed here when not given)."""
    if runs is None:
        runs = findings_runs(results)
    ground = runs["ground"]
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
            w_c = np.abs(r.modules.logs["V_c"][:, :, VELOCITY.index("omega")])
            w = np.abs(r.modules.X[:, :, PLANT_STATE.index("omega")])
            k, i = np.unravel_index(np.nanargmax(w_c), w_c.shape)
            e_y = r.modules.logs["e"][k, i, TRACKING_ERROR.index("e_y")]
            parts.append(f"`{name}` {np.nanmax(w_c):.0f} rad/s commanded (module {r.formation.names[i]} at t = "
                         f"{r.vrs['t'][k]:.1f} s, |e_y| = {abs(e_y):.2f} m), {np.nanmax(w):.1f} rad/s reached")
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
            claim = next((c for c in r11.scenario.claims if c.compare_to == "fig10" and c.band is not None
                          and c.metric == "mean_pos_err_after_5s_m"), None)
            holds = None if claim is None else claim.holds(pe11, m10["mean_pos_err_after_5s_m"])
            band = ("" if claim is None else
                    f" (the claim's band: fig10 / baseline in [{1 / claim.band[1]:.2f}, {1 / claim.band[0]:.2f}])")
            out.append(
                line + f" Ratio fig10 / fig11 of the mean position error after 5 s: {rp:.3f} ({100 * rp:.0f} %); of the "
                f"mean |speed error| after 5 s: {rv:.2f}. In this single run the paper's \"approximately 10 %\""
                + band + " " + {True: "**holds**", False: "does **not** hold", None: "is not checked"}[holds]
                + " for this reconstruction as first shipped (d_0 = "
                f"{r11.scenario.bearing_blend_m:g} m, chosen before any run); the section \"The ref. [4] baseline "
                "judged fairly\" judges it against the tuned reconstruction, next to a d_0 sweep over seeds. The paper's "
                "method " + ("has" if rv < 1 else "does **not** have")
                + " smaller velocity errors than the baseline, " + ("as" if rv < 1 else "against what") + " the paper says.")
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
        out.append("  | ground model | resistance multiplier range | mean position error (m) | max (m) | diverged | "
                   "largest plant-nominal mismatch at the top of the range, m/s^2 and rad/s^2 (gamma = "
                   f"{r2.gains.module.gamma:g}) |")
        out.append("  |---|---|---|---|---|---|")
        errors = []
        for model, amp, m, mis in ground:
            if model == "biased" or amp == 0.0:
                errors.append(m["mean_pos_err_m"])
            top = 1 + amp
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
