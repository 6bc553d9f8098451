"""REPORT.md section: the verifier's answers (``vrs verify``) for the paper's gains and the
report's scenarios (moved here from ``vrs_symbolic.verify.markdown``; the terminal summary is
``vrs_symbolic.verify.summary.summary_text``).

:func:`verification_results` computes (:func:`vrs_symbolic.verify.verify` and
:func:`vrs_symbolic.verify.discrete.scenario_speed_stability`); :func:`verification_markdown`
words them.
"""

from __future__ import annotations

from typing import Any, Mapping

from vrs_symbolic.params import display_path
from vrs_symbolic.verify.checks import verify
from vrs_symbolic.verify.discrete import scenario_speed_stability
from vrs_symbolic.verify.inputs import resolve_gains

__all__ = ["verification_results", "verification_markdown", "report_section", "section_verification"]


def verification_results(results: Mapping[str, Any], gains=None, **verify_options) -> dict:
    """The verifier's results for the section: ``{"gains": GainSet, "verification":
    VerificationResult, "speeds": [(scenario name, scenario_speed_stability), ...]}`` (the scenarios
    with module reference speeds logged).

    ``results``: ``{scenario name: (SimResult, metrics)}`` as :func:`vrs_symbolic.report.run_scenarios`
    returns it (or bare SimResults); ``gains`` as :func:`vrs_symbolic.verify.inputs.resolve_gains`
    takes it (default the paper's); ``verify_options`` go to :func:`vrs_symbolic.verify.verify`
    (e.g. ``n_samples``).
    """
    gs = resolve_gains(gains)
    rows = []
    for name, value in results.items():
        result = value[0] if isinstance(value, (tuple, list)) else value
        info = scenario_speed_stability(result)
        if info is None:
            continue
        rows.append((name, info))
    return {"gains": gs, "verification": verify(gs, **verify_options), "speeds": rows}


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
    return verification_markdown(verification_results(results, gains, **verify_options))


def section_verification(results, gains) -> str:
    """REPORT.md section from the verifier (continuous and sampled-data checks)."""
    return report_section(results, gains)


def verification_markdown(computed: dict) -> str:
    """The section's Markdown from :func:`verification_results`."""
    gs, res, rows = computed["gains"], computed["verification"], computed["speeds"]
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


