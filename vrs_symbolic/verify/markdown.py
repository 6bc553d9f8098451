"""The verifier's text: the terminal summary of ``vrs verify`` and the REPORT.md section.

Only wording lives here; the numbers come from :func:`vrs_symbolic.verify.verify` and
:func:`vrs_symbolic.verify.discrete.scenario_speed_stability`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

from vrs_symbolic.params import display_path
from vrs_symbolic.verify.checks import verify
from vrs_symbolic.verify.discrete import scenario_speed_stability
from vrs_symbolic.verify.inputs import format_point, resolve_gains

if TYPE_CHECKING:
    from vrs_symbolic.verify.results import VerificationResult

__all__ = ["summary_text", "report_section"]


def summary_text(result: VerificationResult) -> str:
    """The terminal summary of ``vrs verify``: one line per check, then violations and warnings.

    Parameters
    ----------
    result : VerificationResult

    Returns
    -------
    str
        Lines without a final newline.
    """
    d = result.to_dict()
    r = result.region
    lines = [
        f"vrs verify: gains {result.gains.source} (K_x {result.gains.module.K_x:g}, K_y {result.gains.module.K_y:g}, "
        f"K_th {result.gains.module.K_th:g}), law {result.law}, rate {result.rate_hz:g} Hz",
        f"  region: |e_x|,|e_y| <= {r.e_xy_max:g} m, |e_th| <= {r.e_th_max:.4g} rad, v_r in [{r.vr_min:g}, "
        f"{r.vr_max:g}] m/s, |omega_r| <= {r.omega_r_max:g} rad/s",
        f"  continuous: max W1dot = {d['continuous_max_w1dot']:.3g} ({d['continuous_samples']} samples + "
        f"{d['adversarial_starts']} ipopt starts) at {format_point(d['continuous_max_w1dot_at'])}",
        f"  derived W1dot vs eq (20): max abs. deviation {d['closed_form_max_abs_dev']:.2g}"
        + ("" if result.law == "paper" else " (eq (20) is for the law eq (21): a large value is expected)"),
        f"  definiteness: {d['definiteness']}"
        + (f" (W1dot = 0 along {', '.join(_format_direction(n) for n in d['null_directions'])})"
           if d["null_directions"] else ""),
        f"  at {result.rate_hz:g} Hz: stable for v_r < {d['discrete_max_stable_vr_mps']:.4g} m/s over |omega_r| <= "
        f"{r.omega_r_max:g} (limiting omega_r {d['discrete_limiting_omega_r']:+.3g}); straight: "
        f"{d['discrete_max_stable_vr_straight_mps']:.4g} m/s, analytic {d['discrete_analytic_straight_vr_bound_mps']:.4g}"
        f" m/s ({d['discrete_analytic_limiting']})",
        f"  max spectral radius in region: {d['discrete_max_spectral_radius_in_region']:.6g}; W1 per step grows on "
        f"{100 * d['discrete_w1_step']['fraction_increasing']:.2g} % of samples (max rel. "
        f"{d['discrete_w1_step']['max_relative_increase']:.3g})",
        f"  sliding mode ({result.mapping}): max s^T sdot = {result.smc['nominal_max_s_sdot']:.3g}; gamma = "
        f"{result.smc['gamma']:g} tolerates |d_v| < {result.smc['max_mismatch_per_channel'][0]:.4g} m/s^2, |d_omega| < "
        f"{result.smc['max_mismatch_per_channel'][1]:.4g} rad/s^2; configured plant: |d| up to "
        f"{result.smc['plant']['max_abs_mismatch'][0]:.3g}, {result.smc['plant']['max_abs_mismatch'][1]:.3g}",
    ]
    rob = result.smc.get("robust_adaptation")
    if rob:
        lines.append(f"  resistance adaptation ([robust]): Ldot <= {rob['max_l_dot']:.3g} on {rob['n_samples']} samples, "
                     f"outside the boundary layer <= {rob['max_l_dot_outside_layer']:.3g} (derived vs closed form "
                     f"{rob['closed_form_max_abs_dev']:.2g})")
    for name, c in (d.get("cascade") or {}).items():
        sm = c["sampled"]
        lam = ", ".join(f"lambda {p['lam']:g}: {100 * p['fraction_positive']:.3g} %" for p in sm["per_lambda"])
        gains = ", ".join(f"{g['gain_e_omega']:.3g} at {g['v_r']:g} m/s" for g in c["iss_gains"])
        lines.append(f"  cascade ({name} law): d/dt(L1 + lambda L2) > 0 on {lam} of samples; on the sliding surface "
                     f"s = 0 on {100 * sm['on_surface']['fraction_positive']:.3g} % (max {sm['on_surface']['max_Ldot']:.3g}); "
                     f"ISS-style gain e_v^2 -> W1dot {c['iss_gains'][0]['gain_e_v']:.3g}, e_omega^2 -> W1dot {gains}")
    ra = d.get("rate_aware")
    if ra:
        on = ", ".join(k for k, v in ra["options"].items() if v)
        lines.append(f"  rate-aware law ({on}; the checks at the rate below decide, not the paper law's above):")
        for il in ("ideal", "asmc_lag"):
            c = ra[f"certificate_{il}"]
            floor = ("not reached" if c["v_floor_mps"] is None else
                     f"<= rho_max {ra['gains']['rho_max']:g} from v_r = {c['v_floor_mps']:.3g} m/s up (max "
                     f"{c['max_rho_above_floor']:.5g})")
            lines.append(f"    {il} inner loop: max spectral radius {c['max_rho']:.6g} on (0, {r.vr_max:g}] m/s x "
                         f"|omega_r| <= {r.omega_r_max:g} ({'stable' if c['stable'] else 'NOT stable'}); {floor}")
        if "derived_schedule" in ra:
            ds = ra["derived_schedule"]
            lines.append(f"    schedule: schedule_vT = {ra['gains']['schedule_vT']:g} m (derived for rho_max "
                         f"{ds['rho_max']:g}, {ds['inner_loop']} inner loop: {ds['schedule_vT']}); scheduled W1dot max "
                         f"{ra['continuous_scheduled']['max_w1dot']:.3g} (frozen speed)")
        if ra.get("speed_cap"):
            sc = ra["speed_cap"]
            lines.append(f"    speed cap: v_F + l_max |omega_F| <= {sc['v_module_max']:g} m/s "
                         f"({'within' if sc['within'] else 'ABOVE'} the certified v_r <= {sc['certified_vr_max']:g} m/s)")
        if ra.get("trajectories"):
            tr = ra["trajectories"]
            lines.append(f"    sampled trajectories: {100 * tr['fraction_failing']:.3g} % failing, "
                         f"{100 * tr['fraction_not_converging']:.3g} % not converging (max W1 ratio {tr['max_w1_ratio']:.3g})")
    if result.violations:
        lines.append(f"  VIOLATIONS ({len(result.violations)}):")
        lines += [f"    - [{v.check}] {v.message}" for v in result.violations]
    else:
        lines.append("  no violations")
    lines += [f"  warning: {w}" for w in result.warnings]
    return "\n".join(lines)


def _format_direction(n) -> str:
    """``[+1 e_y]``: a direction in (e_x, e_y, e_th), its zero components left out."""
    names = ("e_x", "e_y", "e_th")
    parts = [f"{c:+.3g} {names[i]}" for i, c in enumerate(n) if abs(c) > 1e-9]
    return "[" + " ".join(parts) + "]"


def report_section(results: Mapping[str, Any], gains=None, **verify_options) -> str:
    """Markdown for REPORT.md: the verifier's answers for the paper's gains and scenarios.

    Parameters
    ----------
    results : mapping
        ``{scenario name: (SimResult, metrics)}`` as :func:`vrs_symbolic.report.run_scenarios`
        returns it.
    gains : optional
        Gain set, as :func:`vrs_symbolic.verify.inputs.resolve_gains` takes it (default the paper's).
    **verify_options
        Passed to :func:`vrs_symbolic.verify.verify` (e.g. ``n_samples``).

    Returns
    -------
    str
        The section's Markdown, without its heading and without a final newline.
    """
    gs = resolve_gains(gains)
    res = verify(gs, **verify_options)
    d = res.to_dict()
    m = gs.module
    lines = [
        f"Gains `{display_path(gs.source)}`: K_x = {m.K_x:g}, K_y = {m.K_y:g}, K_th = {m.K_th:g}; region |e_x|, |e_y| <= "
        f"{res.region.e_xy_max:g} m, |e_th| <= pi, v_r in [{res.region.vr_min:g}, {res.region.vr_max:g}] m/s, "
        f"|omega_r| <= {res.region.omega_r_max:g} rad/s (`vrs verify`).",
        "",
        f"- **Continuous time.** W1dot <= 0 on {d['continuous_samples']} samples and {d['adversarial_starts']} ipopt "
        f"starts (largest value {d['continuous_max_w1dot']:.2g}); the derived W1dot equals eq (20) to "
        f"{d['closed_form_max_abs_dev']:.1g}. It is only negative **semi**-definite (zero on e_x = e_th = 0 for any "
        "e_y): W1 bounds the errors and gives e_x -> 0, but e_y -> 0 needs a Barbalat argument with v_r bounded "
        "away from 0; the paper's 'negative definite' is not what the algebra shows.",
        f"- **At the control rate** (ZOH, ideal velocity tracking): the linearised loop about straight motion is "
        f"stable iff {d['discrete_analytic_condition']}; the tool agrees (straight: "
        f"{d['discrete_max_stable_vr_straight_mps']:.4g} m/s vs analytic {d['discrete_analytic_straight_vr_bound_mps']:.4g}"
        f" m/s at {res.rate_hz:g} Hz; {d['discrete_max_stable_vr_mps']:.4g} m/s when |omega_r| <= "
        f"{res.region.omega_r_max:g} rad/s). With the paper's gains at 10 Hz, v_r = 5 m/s is exactly the boundary.",
    ]
    traj = d.get("discrete_trajectories") or {}
    if traj.get("min_failing_vr_mps") is not None:
        lines.append(f"- **Nonlinear sampled loop.** From initial errors up to {res.region.e_xy_max:g} m, "
                     f"{100 * traj['fraction_failing']:.3g} % of sampled-data runs do not converge (bounded erratic "
                     f"motion: the yaw-rate command v_r K_y e_y is not rate-limited), the lowest reference speed among "
                     f"them {traj['min_failing_vr_mps']:.3g} m/s: at {res.rate_hz:g} Hz the region of attraction "
                     "shrinks well below the linear bound.")
    lines.append(f"- **Sliding mode.** s^T sdot < 0 outside the boundary layer on the nominal model; gamma = "
                 f"{m.gamma:g} tolerates an acceleration mismatch |d_i| < {d['smc_max_mismatch']:.3g} per channel; "
                 f"the configured plant differs by up to {res.smc['plant']['max_abs_mismatch'][0]:.3g} m/s^2 and "
                 f"{res.smc['plant']['max_abs_mismatch'][1]:.3g} rad/s^2 over the sampled set.")
    rows = []
    for name, value in results.items():
        result = value[0] if isinstance(value, (tuple, list)) else value
        info = scenario_speed_stability(result)
        if info is None:
            continue
        rows.append((name, info))
    if rows:
        lines += ["", "Module reference speeds measured in the simulations, checked at each scenario's control rate "
                  "(`verify.stable_at_speeds` on every module and control instant):", "",
                  "| scenario | rate Hz | max v_r m/s | 95 % v_r m/s | max abs omega_r rad/s | stable bound m/s | "
                  "share of instants unstable | max spectral radius (v_r > 0) | simulation diverged |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for name, i in rows:
            lines.append(f"| {name} | {i['rate_hz']:g} | {i['vr_max_mps']:.3g} | {i['vr_p95_mps']:.3g} | "
                         f"{i['omega_r_max_radps']:.3g} | {i['max_stable_vr_mps']:.3g} | {100 * i['fraction_unstable']:.3g} % | "
                         f"{i['max_spectral_radius']:.4g} | {'yes' if i['diverged'] else 'no'} |")
        answers = []
        for fig, key in (("Fig. 9", "fig9"), ("Fig. 10", "fig10")):
            info = dict(rows).get(key)
            if info is None:
                continue
            verdict = "yes" if info["all_stable"] else "no"
            answers.append(f"{fig} at {info['rate_hz']:g} Hz: **{verdict}** (module v_r up to {info['vr_max_mps']:.3g} "
                           f"m/s, stable below {info['max_stable_vr_mps']:.3g} m/s; "
                           f"{100 * info['fraction_unstable']:.3g} % of instants outside)")
        if answers:
            lines += ["", "Are the paper's gains stable at the module reference speeds? " + "; ".join(answers) + "."]
    return "\n".join(lines)


