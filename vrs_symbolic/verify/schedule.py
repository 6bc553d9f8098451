"""The speed schedule of eq (21), derived from the verifier's one-period map, and its certificate.

The schedule (:func:`vrs_symbolic.symbolic.backstepping.speed_schedule`) scales K_y by
sigma^2 and K_th by sigma, sigma = min(1, schedule_vT / (v_r T)). About straight motion the
linearised one-period map depends on v_r T K_th and (v_r T)^2 K_y only, so the scheduled law
at any v_r >= schedule_vT / T has the spectral radius of the paper's law at the effective
v_r T = schedule_vT: one number, ``schedule_vT``, fixes the spectral radius at every higher
speed. It is derived here, not chosen:

1. :func:`derive_schedule` scans schedule_vT and keeps the largest value for which the
   spectral radius of the linearised one-period map of the *scheduled* law
   (:func:`~vrs_symbolic.verify.sampled_map.law_linearised_function`), maximised over a grid
   of |omega_r| <= omega_r_max at v_r = vr_max, is <= rho_max (bisection refines it);
2. :func:`certify_schedule` checks the result on a dense (v_r, omega_r) grid over
   (0, vr_max]: rho <= rho_max from ``v_floor`` up (below it the loop is slower, as the paper's
   law is: rho -> 1 as v_r -> 0) and rho < 1 everywhere.

Both use the inner-loop model of the map (``"asmc_lag"`` by default: the velocity ramps from
the previous command to this one over a period, which is what the ASMC's backward-difference
feed-forward does on the nominal model; ``"ideal"``: V = V_c held).

For straight motion with ideal tracking there is a closed form (a test checks the scan
against it): the lateral block has det = 1 - a K_th + a^2 K_y / 2, a = v_r T; on the branch of
complex roots rho^2 = det, so rho = rho_max at a* = (K_th + sqrt(K_th^2 - 2 K_y (1 - rho_max^2))) / K_y.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from vrs_symbolic.params import ModuleGains, RateAwareGains, RateAwareOptions
from vrs_symbolic.verify.discrete import RHO_TOL, _spectral_radii, _square_matrices
from vrs_symbolic.verify.evaluator import ColumnEvaluator
from vrs_symbolic.verify.inputs import _positive_finite, _positive_int, check_kinematic_gains, named_point
from vrs_symbolic.verify.sampled_map import DEFAULT_SUBSTEPS, INNER_LOOPS, _check_law_options, law_linearised_function

__all__ = ["DEFAULT_INNER_LOOP", "law_spectral_radius", "derive_schedule", "certify_schedule",
           "closed_form_schedule_vT"]

DEFAULT_INNER_LOOP = "asmc_lag"


@functools.lru_cache(maxsize=16)
def _evaluator(options: RateAwareOptions, inner_loop: str, substeps: int) -> ColumnEvaluator:
    return ColumnEvaluator(law_linearised_function(options, inner_loop, substeps))


def law_spectral_radius(module: ModuleGains, rate_aware: RateAwareGains, options: RateAwareOptions | None,
                        rate_hz: float, vr, omega_r=0.0, *, inner_loop: str = DEFAULT_INNER_LOOP,
                        substeps: int = DEFAULT_SUBSTEPS) -> np.ndarray:
    """Spectral radius of the linearised one-period map of the (rate-aware) law, per (v_r, omega_r) (broadcast).

    Parameters
    ----------
    module : ModuleGains
        K_x, K_y, K_th are used.
    rate_aware : RateAwareGains
        schedule_vT and omega_c_max are used where ``options`` switch them on.
    options : RateAwareOptions or None
        None: the paper's eq (21).
    rate_hz : float
        Control rate.
    vr, omega_r : array-like
        Reference speeds and yaw rates.
    inner_loop : {"ideal", "asmc_lag"}
        How the velocity follows the command (:data:`~vrs_symbolic.verify.sampled_map.INNER_LOOPS`).
    """
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    opts = _check_law_options(options, inner_loop)
    vr, omega_r = np.broadcast_arrays(np.atleast_1d(np.asarray(vr, float)), np.atleast_1d(np.asarray(omega_r, float)))
    ev = _evaluator(opts, inner_loop, _positive_int("substeps", substeps))
    A = ev.named(V_r=np.vstack([vr.ravel(), omega_r.ravel()]), gains=module.kinematic, rate_aware=rate_aware.to_vector(),
                 T=[T])["A_d"]
    return _spectral_radii(_square_matrices(A))


def closed_form_schedule_vT(module: ModuleGains, rho_max: float) -> float | None:
    """a* of the module doc (straight motion, ideal tracking), or None if rho_max is out of reach."""
    disc = module.K_th**2 - 2 * module.K_y * (1 - rho_max**2)
    return None if disc < 0 else (module.K_th + math.sqrt(disc)) / module.K_y


def _worst_rho(module, rate_aware, options, rate_hz, vT, vr_max, omegas, inner_loop, substeps) -> float:
    ra = rate_aware.replace(schedule_vT=vT)
    v = max(vr_max, vT * rate_hz)  # at or above the scheduled speed the map is that of vT
    return float(np.max(law_spectral_radius(module, ra, options, rate_hz, np.full(omegas.shape, v), omegas,
                                            inner_loop=inner_loop, substeps=substeps)))


def derive_schedule(module: ModuleGains, rate_hz: float, *, rho_max: float = RateAwareGains().rho_max,
                    vr_max: float = 13.3, omega_r_max: float = 1.0, rate_aware: RateAwareGains | None = None,
                    options: RateAwareOptions | None = None, inner_loop: str = DEFAULT_INNER_LOOP,
                    n_scan: int = 200, n_omega: int = 9, substeps: int = DEFAULT_SUBSTEPS) -> dict[str, Any]:
    """The largest schedule_vT with spectral radius <= rho_max at every speed from schedule_vT / T to vr_max.

    Parameters
    ----------
    module : ModuleGains
        The gains the schedule scales.
    rate_hz : float
        Control rate.
    rho_max : float
        Bound on the spectral radius, in (0, 1).
    vr_max, omega_r_max : float
        Largest module reference speed and |omega_r| the schedule must hold at.
    rate_aware, options
        The other rate-aware numbers and switches (the |omega_c| limit enters the map);
        the schedule is switched on regardless.
    inner_loop : {"ideal", "asmc_lag"}
    n_scan, n_omega, substeps
        Scan points of schedule_vT, omega_r grid, RK4 substeps of the map.

    Returns
    -------
    dict
        ``schedule_vT`` (None when no value reaches rho_max), ``rho_at_schedule``,
        ``closed_form_ideal_straight`` (a* of the module doc), and the inputs.

    Raises
    ------
    ValueError, ParamError
        Non-positive gains, rho_max outside (0, 1), bad rates or speeds.
    """
    check_kinematic_gains(module)
    rho_max = _positive_finite("rho_max", rho_max)
    if rho_max >= 1:
        raise ValueError(f"rho_max: expected a number in (0, 1), got {rho_max!r}")
    rate_hz = _positive_finite("rate_hz", rate_hz)
    vr_max = _positive_finite("vr_max", vr_max)
    omega_r_max = _positive_finite("omega_r_max", omega_r_max)
    ra = RateAwareGains() if rate_aware is None else rate_aware
    opts = RateAwareOptions(schedule=True, omega_limit=bool(options and options.omega_limit))
    omegas = np.linspace(-omega_r_max, omega_r_max, n_omega if n_omega % 2 else n_omega + 1)
    T = 1.0 / rate_hz
    # upper end of the scan: the paper's straight-line bound 2 K_th / K_y (on v_r T), with margin
    hi = 1.5 * min(2 * module.K_th / module.K_y, 2 / module.K_th)
    grid = np.linspace(hi / n_scan, hi, n_scan)
    worst = np.array([_worst_rho(module, ra, opts, rate_hz, a, vr_max, omegas, inner_loop, substeps) for a in grid])
    ok = np.nonzero(worst <= rho_max)[0]
    result = dict(rho_max=rho_max, rate_hz=rate_hz, vr_max=vr_max, omega_r_max=omega_r_max, inner_loop=inner_loop,
                  closed_form_ideal_straight=closed_form_schedule_vT(module, rho_max),
                  method=("largest schedule_vT on a scan of (0, 1.5 min(2 K_th/K_y, 2/K_th)] with the spectral radius of "
                          "the scheduled law's linearised one-period map (max over omega_r) <= rho_max, refined by bisection"))
    if ok.size == 0:
        return {**result, "schedule_vT": None, "rho_at_schedule": float(worst.min())}
    i = int(ok[-1])
    lo, up = grid[i], (grid[i + 1] if i + 1 < grid.size else grid[i])
    for _ in range(50):
        if up - lo < 1e-9:
            break
        mid = 0.5 * (lo + up)
        if _worst_rho(module, ra, opts, rate_hz, mid, vr_max, omegas, inner_loop, substeps) <= rho_max:
            lo = mid
        else:
            up = mid
    # rounded down (the file holds it), still inside the bound
    vT = math.floor(lo * 1e4) / 1e4
    return {**result, "schedule_vT": vT, "schedule_speed_mps": vT / T,
            "rho_at_schedule": _worst_rho(module, ra, opts, rate_hz, vT, vr_max, omegas, inner_loop, substeps)}


def certify_schedule(module: ModuleGains, rate_aware: RateAwareGains, options: RateAwareOptions, rate_hz: float, *,
                     vr_max: float, omega_r_max: float, inner_loops=INNER_LOOPS, n_v: int = 400, n_omega: int = 15,
                     substeps: int = DEFAULT_SUBSTEPS) -> dict[str, Any]:
    """Spectral radius of the (rate-aware) law on a dense (v_r, omega_r) grid over (0, vr_max].

    Returns, per inner loop, ``max_rho`` (over v_r > 0), ``stable`` (max_rho < 1),
    ``v_floor_mps`` (smallest grid speed from which rho <= rho_max holds up to vr_max; None if
    it does not hold at vr_max), ``max_rho_above_floor`` and ``holds_rho_max_above_floor``.
    """
    v = np.linspace(vr_max / n_v, vr_max, n_v)
    omegas = np.linspace(-omega_r_max, omega_r_max, n_omega if n_omega % 2 else n_omega + 1)
    V, W = np.meshgrid(v, omegas)
    out: dict[str, Any] = dict(rate_hz=float(rate_hz), vr_max=float(vr_max), omega_r_max=float(omega_r_max),
                               rho_max=rate_aware.rho_max, options=options.to_dict(), n_points=int(V.size))
    for il in inner_loops:
        rho = law_spectral_radius(module, rate_aware, options, rate_hz, V.ravel(), W.ravel(), inner_loop=il,
                                  substeps=substeps).reshape(V.shape)
        per_v = rho.max(axis=0)
        good = per_v <= rate_aware.rho_max
        # the floor: from the last speed that breaks the bound upwards, everything holds
        bad = np.nonzero(~good)[0]
        floor_i = 0 if bad.size == 0 else (int(bad[-1]) + 1 if bad[-1] + 1 < v.size else None)
        out[il] = dict(max_rho=float(rho.max()), stable=bool(rho.max() < 1 - RHO_TOL),
                       argmax_v_mps=float(V.ravel()[int(np.argmax(rho))]),
                       v_floor_mps=None if floor_i is None else float(v[floor_i]),
                       max_rho_above_floor=None if floor_i is None else float(per_v[floor_i:].max()),
                       holds_rho_max_above_floor=floor_i is not None,
                       grid_v=v, grid_omega=omegas, rho=rho)
    return out


@functools.lru_cache(maxsize=1)
def _scheduled_gain_evaluator() -> ColumnEvaluator:
    import casadi as ca

    from vrs_symbolic.symbolic.backstepping import scheduled_gains, speed_schedule

    v_r, T, vT, k = ca.SX.sym("v_r"), ca.SX.sym("T"), ca.SX.sym("schedule_vT"), ca.SX.sym("gains", 3)
    sigma = speed_schedule(v_r, T, vT)
    K_y, K_th = scheduled_gains(k[1], k[2], sigma)
    return ColumnEvaluator(ca.Function("scheduled_gains", [v_r, T, vT, k], [ca.vertcat(k[0], K_y, K_th), sigma]))


def scheduled_w1dot_check(module: ModuleGains, rate_aware: RateAwareGains, rate_hz: float, region, *,
                          n_samples: int = 10**6, seed: int = 0) -> dict[str, Any]:
    """Continuous-time W1dot <= 0 for the speed-scheduled law, sampled over the region.

    At a frozen reference speed the schedule only rescales positive gains (K_y sigma^2,
    K_th sigma, sigma in (0, 1]): eq (21) with those gains and eq (19) with K_y sigma^2 give
    W1dot = -K_x e_x^2 - (K_th v_r / (K_y sigma)) sin^2 e_th <= 0 (eq (20)). Checked here on
    the derived W1dot (:func:`vrs_symbolic.symbolic.derivations.w1_dot_function`) with the scheduled gains of
    every sample. Not covered: while v_r changes, W1 changes with sigma too, by
    (1 - cos e_th) d(1/(K_y sigma^2))/dt, which is > 0 while the speed rises above schedule_vT / T.
    """
    from vrs_symbolic.verify.continuous import _w1_dot_evaluator

    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    rng = np.random.default_rng(seed + 11)
    x = region.sample(rng, int(n_samples))
    k_eff, sigma = _scheduled_gain_evaluator()(x[3:4], [T], [rate_aware.schedule_vT], module.kinematic)
    w1_dot, eq20 = _w1_dot_evaluator(None)(x[:3], x[3:5], k_eff)  # derived W1dot of eq (21), cached
    i = int(np.argmax(w1_dot[0]))
    return dict(max_w1dot=float(w1_dot[0, i]), where=named_point(x[:, i]), sigma_min=float(sigma.min()),
        max_dev_eq20=float(np.max(np.abs(w1_dot - eq20))), n_samples=int(n_samples),
        note="frozen reference speed: the schedule rescales positive gains; the sigma-rate term is not covered")


def rate_aware_trajectory_check(module: ModuleGains, rate_aware: RateAwareGains, options: RateAwareOptions,
                                region, rate_hz: float, *, n_starts: int = 2000, duration_s: float = 60.0,
                                seed: int = 0, substeps: int = DEFAULT_SUBSTEPS,
                                vr_floor: float | None = None) -> dict[str, Any]:
    """Sampled-data runs of the rate-aware law (ideal velocity tracking) from random errors of the region.

    As :func:`vrs_symbolic.verify.discrete.discrete_trajectory_check`, on
    :func:`~vrs_symbolic.verify.sampled_map.law_step_function`; a run fails when W1 (eq (19)
    with the paper's K_y) is larger at the end than at the start.
    """
    from vrs_symbolic.verify.discrete import sampled_runs
    from vrs_symbolic.verify.sampled_map import law_step_function

    ev = ColumnEvaluator(law_step_function(options, "ideal", substeps))
    k, ra, zero = module.kinematic, rate_aware.to_vector(), np.zeros(2)
    return sampled_runs(lambda e, x, T: ev.named(z=e, V_r=x[3:5], gains=k, rate_aware=ra, T=[T], dV=zero)["z_next"],
                        module.K_y, region, rate_hz, n_starts=n_starts, duration_s=duration_s, seed=seed, vr_floor=vr_floor)
