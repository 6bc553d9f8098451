"""The terminal summary of ``vrs verify`` (``VerificationResult.summary``): text from a result only.

Apart from ``vrs_symbolic.report.verification`` (the REPORT.md section, which runs the verifier), so
that the result type can print itself without importing the verifier.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vrs_symbolic.verify.inputs import format_point

if TYPE_CHECKING:
    from vrs_symbolic.verify.results import VerificationResult

__all__ = ["summary_text"]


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
