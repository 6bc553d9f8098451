"""Every check together: :func:`verify` runs them for a gain set and decides what is a violation.

The checks themselves live by kind in :mod:`~vrs_symbolic.verify.continuous`,
``vrs_symbolic.verify.discrete`` and :mod:`~vrs_symbolic.verify.sliding_mode`; this module
applies the tolerances, words the violations and warnings, and gathers the answers in a
:class:`~vrs_symbolic.verify.results.VerificationResult`.
"""

from __future__ import annotations

import time

import numpy as np

from vrs_symbolic.symbolic.smc import MAPPINGS
from vrs_symbolic.verify.continuous import (
    DEV_TOL,
    W1DOT_TOL,
    adversarial_search,
    continuous_check,
    definiteness_analysis,
)
from vrs_symbolic.verify.discrete import (
    RHO_TOL,
    analytic_straight_line_condition,
    discrete_trajectory_check,
    discrete_w1_step_check,
    max_stable_reference_speed,
    spectral_radius,
)
from vrs_symbolic.verify.inputs import (
    POINT_NAMES,
    OperatingRegion,
    _positive_finite,
    _positive_int,
    check_kinematic_gains,
    format_point,
    resolve_gains,
    resolve_law,
)
from vrs_symbolic.verify.results import VerificationResult, Violation
from vrs_symbolic.verify.sampled_map import DEFAULT_SUBSTEPS
from vrs_symbolic.verify.sliding_mode import robust_adaptation_check, smc_check

__all__ = ["verify"]


#: fastest control rate verified (10 kHz; a module microcontroller runs at 10-1000 Hz)
MAX_RATE_HZ = 10_000.0

def verify(gains=None, *, rate_hz: float = 10.0, region: OperatingRegion | None = None, law=None,
           mapping: str = "model", n_samples: int = 10**6, n_starts: int = 64, seed: int = 0,
           substeps: int = DEFAULT_SUBSTEPS, n_omega: int = 9, trajectories: bool = True,
           figure_bins: int = 60) -> VerificationResult:
    """Check the paper's stability claims for a gain set over an operating region.

    Parameters
    ----------
    gains : GainSet, ModuleGains, gain-file name/path or None
        Default the paper's gains (``gains/paper.toml``).
    rate_hz : float
        Control rate for the sampled-data checks (> 0).
    region : OperatingRegion, optional
        Default ``OperatingRegion(vr_max=gains.pursuit.v_max)``.
    law : str or callable, optional
        Kinematic law hook ``law(e, V_r, K_x, K_y, K_th) -> V_c`` or a name of
        :data:`~vrs_symbolic.verify.inputs.LAWS`; default eq (21).
    mapping : str
        Switching-term mapping of eq (26) (``smc.MAPPINGS``).
    n_samples : int
        Continuous-time samples (>= 10^6 for the published check).
    n_starts : int
        Random ipopt starts (the best sampled point is added as one more start).
    seed, substeps, n_omega, trajectories, figure_bins
        Sampling seed; RK4 substeps per period; omega_r grid size of the discrete scan;
        whether to iterate sampled trajectories; resolution of the figure's binned maps.

    Returns
    -------
    VerificationResult

    Raises
    ------
    ParamError, ValueError
        Non-positive K_x, K_y or K_th; bad ``rate_hz``, ``region``, ``mapping``, ``n_samples``
        or ``substeps`` (named in the message).
    """
    gs = resolve_gains(gains)
    check_kinematic_gains(gs.module)
    rate_hz = _positive_finite("rate_hz", rate_hz)
    if rate_hz > MAX_RATE_HZ:
        raise ValueError(f"rate_hz: expected a control rate of at most {MAX_RATE_HZ:g} Hz, got {rate_hz!r}")
    if mapping not in MAPPINGS:
        raise ValueError(f"mapping: expected one of {MAPPINGS}, got {mapping!r}")
    from vrs_symbolic.limits import check_count

    n_samples = check_count("n_samples", _positive_int("n_samples", n_samples), "verify.n_samples")  # then its bound
    substeps = check_count("substeps", _positive_int("substeps", substeps), "verify.substeps")
    n_starts = check_count("n_starts", n_starts, "verify.n_starts")
    if region is not None and not isinstance(region, OperatingRegion):
        raise TypeError(f"region: expected an OperatingRegion or None, got {type(region).__name__}: {region!r:.60}")
    if not isinstance(trajectories, bool):
        raise TypeError(f"trajectories: expected True or False, got {type(trajectories).__name__}: {trajectories!r:.60}")
    region = OperatingRegion(vr_max=gs.pursuit.v_max) if region is None else region
    fn, law_name = resolve_law(law)
    g = gs.module
    timings: dict[str, float] = {}
    violations: list[Violation] = []
    warnings: list[str] = []

    t = time.perf_counter()
    cont = continuous_check(g, region, fn, n_samples=n_samples, seed=seed, bins=figure_bins)
    timings["continuous_samples"] = time.perf_counter() - t
    t = time.perf_counter()
    extra = [[cont["where"][k] for k in POINT_NAMES]]
    adv = adversarial_search(g, region, fn, n_starts=n_starts, seed=seed, extra_starts=extra)
    timings["adversarial"] = time.perf_counter() - t
    best = max(cont["max_w1dot"], adv["max_w1dot"])
    t = time.perf_counter()
    definite = definiteness_analysis(g, region, fn, sampled_max=best, seed=seed)
    timings["definiteness"] = time.perf_counter() - t
    if best > W1DOT_TOL:
        where = adv["where"] if adv["max_w1dot"] >= cont["max_w1dot"] else cont["where"]
        violations.append(Violation(check="continuous_w1dot", value=best, where=where,
                               message=f"W1dot reaches {best:.4g} > 0 at {format_point(where)} "
                                       f"({100 * cont['fraction_positive']:.3g} % of samples positive)"))
    if law_name == "paper" and cont["closed_form_max_rel_dev"] > DEV_TOL:
        violations.append(Violation(check="closed_form", value=cont["closed_form_max_abs_dev"],
                               message=f"derived W1dot differs from eq (20) by {cont['closed_form_max_abs_dev']:.3g}"))

    t = time.perf_counter()
    analytic = analytic_straight_line_condition(g, rate_hz)
    omegas = np.linspace(-region.omega_r_max, region.omega_r_max, n_omega if n_omega % 2 else n_omega + 1)
    v_upper = max(2.0 * region.vr_max, 1.5 * analytic["vr_bound_mps"], 1.0)
    max_stable = max_stable_reference_speed(g, rate_hz, omegas, fn, v_upper=v_upper, substeps=substeps)
    straight = max_stable_reference_speed(g, rate_hz, [0.0], fn, v_upper=v_upper, substeps=substeps)
    vr_grid = np.linspace(max(region.vr_min, 0.0), v_upper, 161)
    vr_grid = vr_grid[vr_grid > 0]
    rho_map = np.vstack([spectral_radius(g, rate_hz, vr_grid, w, fn, substeps) for w in omegas])
    in_region = (vr_grid <= region.vr_max) & (vr_grid >= region.vr_min)
    region_rho = rho_map[:, in_region]
    # the region's own end points matter (the boundary may sit exactly at vr_max)
    rho_end = spectral_radius(g, rate_hz, np.full(omegas.shape, region.vr_max), omegas, fn, substeps)
    i_w, i_v = np.unravel_index(int(np.argmax(region_rho)), region_rho.shape) if region_rho.size else (0, 0)
    region_max_rho = float(region_rho[i_w, i_v]) if region_rho.size else 0.0
    region_max_at = dict(v_r=float(vr_grid[in_region][i_v]) if region_rho.size else None, omega_r=float(omegas[i_w]))
    if float(rho_end.max()) >= region_max_rho:
        region_max_rho = float(rho_end.max())
        region_max_at = dict(v_r=region.vr_max, omega_r=float(omegas[int(np.argmax(rho_end))]))
    w1_step = discrete_w1_step_check(g, region, rate_hz, fn, n_samples=200_000, seed=seed, substeps=substeps,
                                     bins=figure_bins)
    traj = (discrete_trajectory_check(g, region, rate_hz, fn, seed=seed, substeps=substeps) if trajectories else None)
    timings["discrete"] = time.perf_counter() - t
    curve_rows = [0, len(omegas) // 2, len(omegas) - 1]
    discrete = dict(
        analytic=analytic, max_stable=max_stable, straight=straight, region_max_rho=region_max_rho,
        region_max_rho_at=region_max_at, substeps=int(substeps),
        curve=dict(vr_mps=vr_grid[::4].tolist(), omega_r_radps=[float(omegas[i]) for i in curve_rows],
                   spectral_radius=[rho_map[i, ::4].tolist() for i in curve_rows]),
        w1_step={k: v for k, v in w1_step.items() if k != "binned_relative"}, trajectories=traj,
    )
    if region_max_rho >= 1.0 - RHO_TOL:
        violations.append(Violation(
            check="discrete_stability", value=region_max_rho, where=region_max_at,
            message=(f"at {rate_hz:g} Hz the linearised sampled loop is not asymptotically stable in the region: "
                     f"spectral radius {region_max_rho:.6g} at v_r {region_max_at['v_r']:.4g} m/s, omega_r "
                     f"{region_max_at['omega_r']:+.3g} rad/s; stable only for v_r < "
                     f"{max_stable['max_stable_vr_mps']:.4g} m/s (region up to {region.vr_max:g})")))
    if traj is not None and traj["fraction_failing"] > 0:
        violations.append(Violation(
            check="discrete_trajectories", value=traj["fraction_failing"], where=traj["where"],
            message=(f"at {rate_hz:g} Hz {100 * traj['fraction_failing']:.3g} % of sampled-data runs from the region end "
                     f"with W1 larger than at the start after {traj['duration_s']:g} s (worst W1 ratio "
                     f"{traj['max_w1_ratio']:.3g} from {format_point(traj['where'])}); failing runs from v_r = "
                     f"{traj['min_failing_vr_mps']:.3g} m/s up")))
    elif traj is not None and traj["fraction_not_converging"] > 0:
        warnings.append(f"sampled-data trajectories: {100 * traj['fraction_not_converging']:.3g} % of runs from the region "
                        f"did not shrink W1 by 10x in {traj['duration_s']:g} s (max W1 ratio {traj['max_w1_ratio']:.3g})")
    if w1_step["fraction_increasing"] > 0:
        warnings.append("W1 is not a Lyapunov function of the sampled loop: it grows over one period on "
                        f"{100 * w1_step['fraction_increasing']:.3g} % of samples (largest relative growth "
                        f"{w1_step['max_relative_increase']:.3g} at {format_point(w1_step['where_relative'])}); stability at "
                        "the rate is decided by the spectral radius of the linearised one-period map")
    if gs.admittance_on:  # eq (9) is stepped by explicit Euler once per control period (where modules are linked)
        from vrs_symbolic.verify.links import admittance_discrete_stability

        adm = admittance_discrete_stability(gs.admittance, 1.0 / rate_hz)
        if not adm.stable:
            violations.append(Violation(
                check="admittance_discrete_stability", value=adm.ratio,
                message=(f"at {rate_hz:g} Hz the Euler step of the admittance eq (9) is unstable: dt B_a / M_a = "
                         f"{adm.ratio:.4g} >= 2 (pole {adm.euler_pole:.4g}; M_a = {gs.admittance.M_a:g} kg, B_a = "
                         f"{gs.admittance.B_a:g} N s/m): linked modules will not track")))

    t = time.perf_counter()
    smc = smc_check(gs, region, mapping, seed=seed)
    timings["smc"] = time.perf_counter() - t
    for i, ch in enumerate(("v", "omega")):
        value = smc["nominal_max_channel_outside_layer"][i]
        if value is not None and value >= 0:
            violations.append(Violation(check="smc_reaching", value=value,
                                   message=f"s_{ch} sdot_{ch} reaches {value:.4g} >= 0 outside the boundary layer on the "
                                           f"nominal model (mapping {mapping!r})"))
    if smc["nominal_max_s_sdot"] > 1e-9:
        violations.append(Violation(check="smc_l2dot", value=smc["nominal_max_s_sdot"],
                               message=f"s^T sdot reaches {smc['nominal_max_s_sdot']:.4g} > 0 on the nominal model "
                                       f"(mapping {mapping!r})"))
    for i, ch in enumerate(("d_v [m/s^2]", "d_omega [rad/s^2]")):
        if not smc["plant"]["within_tolerance"][i]:
            warnings.append(f"configured plant mismatch {ch} up to {smc['plant']['max_abs_mismatch'][i]:.3g} exceeds what "
                            f"gamma tolerates ({smc['max_mismatch_per_channel'][i]:.3g}): reaching fails on "
                            f"{100 * smc['plant']['fraction_reaching_fails'][i]:.3g} % of samples outside the layer")
    if smc["torque_saturated_fraction"] > 0:
        warnings.append(f"{100 * smc['torque_saturated_fraction']:.3g} % of the sliding-mode samples need |tau| > tau_max "
                        "(the reaching analysis assumes unsaturated torques)")
    if gs.robust_options.per_channel:
        warnings.append(f"[robust] per_channel: the sliding-mode analysis above uses the module's gamma = "
                        f"{g.gamma:g}, not gamma_v = {gs.robust.gamma_v:g}, gamma_w = {gs.robust.gamma_w:g}")
    if gs.robust_options.estimate_resistance:  # [robust]: Ldot of the adaptation law on sampled points
        t = time.perf_counter()
        smc["robust_adaptation"] = rob = robust_adaptation_check(gs, region, seed=seed)
        timings["robust_adaptation"] = time.perf_counter() - t
        worst = rob["max_l_dot_outside_layer"]
        inside_ok = rob["max_l_dot"] <= 1e-9 or rob["reference"]  # the reference law: outside the layer only
        if rob["reference"] and rob["max_l_dot"] > 1e-9:
            warnings.append(f"[robust] reference_regressor: Ldot of the adaptation reaches {rob['max_l_dot']:.3g} "
                            "inside the boundary layer (s_i e_i < 0); outside it the maximum is "
                            f"{worst if worst is None else format(worst, '.3g')}")
        if (worst is not None and worst >= 0) or not inside_ok:
            violations.append(Violation(check="robust_adaptation_ldot", value=max(worst or 0.0, rob["max_l_dot"]),
                                        where=rob["where"],
                                        message=f"Ldot of the resistance adaptation reaches {rob['max_l_dot']:.4g} "
                                                f"(outside the boundary layer {worst}) on the sampled set"))
        if rob["closed_form_max_abs_dev"] > 1e-6:
            violations.append(Violation(check="robust_adaptation_closed_form", value=rob["closed_form_max_abs_dev"],
                                        message="derived Ldot of the resistance adaptation differs from "
                                                f"-sum gamma_i D_i s_i sat(s_i) by {rob['closed_form_max_abs_dev']:.3g}"))
    t = time.perf_counter()
    discrete["cascade"] = _cascade(gs, region, rate_hz, seed)
    timings["cascade"] = time.perf_counter() - t
    if gs.rate_aware_options.kinematic:
        t = time.perf_counter()
        discrete["rate_aware"] = _rate_aware_checks(gs, region, rate_hz, n_samples, seed, substeps, trajectories,
                                                    violations, warnings)
        timings["rate_aware"] = time.perf_counter() - t
    timings["total"] = sum(timings.values())
    figure_data = dict(w1dot_binned=cont.get("binned"), w1_step_binned=w1_step.get("binned_relative"),
                       vr_grid=vr_grid, omegas=omegas, rho_map=rho_map)
    return VerificationResult(gains=gs, law=law_name, mapping=mapping, rate_hz=rate_hz, region=region,
                              continuous={k: v for k, v in cont.items() if k != "binned"}, adversarial=adv,
                              definiteness=definite, discrete=discrete, smc=smc, violations=violations,
                              warnings=warnings, timings_s=timings, figure_data=figure_data)




def _rate_aware_checks(gs, region, rate_hz, n_samples, seed, substeps, trajectories, violations, warnings) -> dict:
    """The rate-aware law of the gain set: it replaces the paper's law in the checks at the control rate.

    The paper-law results stay in the result (for comparison); its discrete violations become
    warnings, and the rate-aware law's certificate decides: spectral radius < 1 on a dense
    (v_r, omega_r) grid of the region for both inner-loop models, <= rho_max above v_floor
    (a warning otherwise), the continuous W1dot of the scheduled law, and sampled trajectories.
    """
    from vrs_symbolic.verify.schedule import (certify_schedule, derive_schedule, rate_aware_trajectory_check,
                                              scheduled_w1dot_check)

    opts, ra, g = gs.rate_aware_options, gs.rate_aware, gs.module
    for v in [v for v in violations if v.check in ("discrete_stability", "discrete_trajectories")]:
        violations.remove(v)
        warnings.append(f"paper's law (eq (21) as printed, not what this gain set runs): {v.message}")
    cert = certify_schedule(g, ra, opts, rate_hz, vr_max=region.vr_max, omega_r_max=region.omega_r_max,
                            substeps=substeps)
    out: dict = {"options": opts.to_dict(), "gains": ra.to_dict()}
    for il in ("ideal", "asmc_lag"):
        c = {k: v for k, v in cert[il].items() if k not in ("grid_v", "grid_omega", "rho")}
        out[f"certificate_{il}"] = c
        if not c["stable"]:
            violations.append(Violation(check=f"rate_aware_stability_{il}", value=c["max_rho"],
                                   message=(f"rate-aware law at {rate_hz:g} Hz ({il} inner loop): spectral radius "
                                            f"{c['max_rho']:.6g} >= 1 at v_r {c['argmax_v_mps']:.4g} m/s (region up to "
                                            f"{region.vr_max:g} m/s, |omega_r| <= {region.omega_r_max:g} rad/s)")))
        elif not c["holds_rho_max_above_floor"]:
            warnings.append(f"rate-aware law ({il} inner loop): spectral radius above rho_max = {ra.rho_max:g} at "
                            f"v_r = {region.vr_max:g} m/s")
    if opts.speed_cap:
        out["speed_cap"] = dict(v_module_max=ra.v_module_max, certified_vr_max=region.vr_max,
                                within=bool(ra.v_module_max <= region.vr_max))
        if ra.v_module_max > region.vr_max:
            message = (f"the VRS speed cap lets module reference speeds reach v_module_max = {ra.v_module_max:g} m/s, "
                       f"above the certified range (v_r <= {region.vr_max:g} m/s)")
            if region.speeds_from is None:
                violations.append(Violation(check="rate_aware_speed_cap", value=ra.v_module_max, message=message))
            else:  # the region is what the scenario's run reaches: its own speed, not the cap, keeps it there
                warnings.append(f"{message}; the region is the speeds scenario {region.speeds_from!r} reaches, so "
                                f"the cap does not act in it (--vr-max {ra.v_module_max:g} certifies the cap itself)")
    if opts.omega_rate_limit:
        warnings.append("rate-aware law: the omega_c rate limit needs the previous command and is not part of the "
                        "one-period map; it is inactive at the linearisation point (a constant command)")
    if opts.schedule:
        derived = derive_schedule(g, rate_hz, rho_max=ra.rho_max, vr_max=region.vr_max,
                                  omega_r_max=region.omega_r_max, rate_aware=ra, options=opts, substeps=substeps)
        out["derived_schedule"] = derived
        if derived["schedule_vT"] is None or ra.schedule_vT > derived["schedule_vT"] + 1e-9:
            warnings.append(f"schedule_vT = {ra.schedule_vT:g} m of the gain file is above the one derived for rho_max = "
                            f"{ra.rho_max:g} at {rate_hz:g} Hz ({derived['schedule_vT']})")
        w1 = scheduled_w1dot_check(g, ra, rate_hz, region, n_samples=min(int(n_samples), 10**6), seed=seed)
        out["continuous_scheduled"] = w1
        if w1["max_w1dot"] > W1DOT_TOL:
            violations.append(Violation(check="rate_aware_w1dot", value=w1["max_w1dot"], where=w1["where"],
                                   message=f"scheduled law: W1dot reaches {w1['max_w1dot']:.4g} > 0 at "
                                           f"{format_point(w1['where'])}"))
    if trajectories:
        traj = rate_aware_trajectory_check(g, ra, opts, region, rate_hz, seed=seed, substeps=substeps)
        out["trajectories"] = traj
        if traj["fraction_failing"] > 0:
            violations.append(Violation(check="rate_aware_trajectories", value=traj["fraction_failing"], where=traj["where"],
                                   message=(f"rate-aware law at {rate_hz:g} Hz: {100 * traj['fraction_failing']:.3g} % of "
                                            f"sampled-data runs end with W1 larger than at the start after "
                                            f"{traj['duration_s']:g} s (worst W1 ratio {traj['max_w1_ratio']:.3g} from "
                                            f"{format_point(traj['where'])})")))
        elif traj["fraction_not_converging"] > 0:
            warnings.append(f"rate-aware law: {100 * traj['fraction_not_converging']:.3g} % of sampled-data runs did not "
                            f"shrink W1 by 10x in {traj['duration_s']:g} s")
    return out


def _cascade(gs, region, rate_hz, seed) -> dict:
    """L1 + lambda L2 and the ISS-style gains (:mod:`~vrs_symbolic.verify.cascade`): reported, not a violation."""
    from vrs_symbolic.verify.cascade import cascade_sampled_check, iss_gains

    speeds = sorted({min(1.0, region.vr_max), region.vr_max / 2, region.vr_max})
    laws = {"paper": False} | ({"rate_aware": True} if gs.rate_aware_options.schedule else {})
    return {name: dict(sampled=cascade_sampled_check(gs, region, rate_hz, rate_aware=ra, seed=seed),
                       iss_gains=iss_gains(gs, rate_hz, speeds, rate_aware=ra)) for name, ra in laws.items()}
