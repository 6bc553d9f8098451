"""Checks at the control rate: the sampled-data kinematic loop (zero-order hold, ideal velocity tracking).

The loop is the one-period error map of ``sampled_map``. Checked: the
spectral radius of its exact linearisation about e = 0 as a function of (v_r, omega_r)
(:func:`spectral_radius`), the largest stable reference speed
(:func:`max_stable_reference_speed`) against the analytic condition for straight motion
(:func:`analytic_straight_line_condition`), stability at given speeds, e.g. the ones logged by
a simulation (:func:`stable_at_speeds`, :func:`scenario_speed_stability`), the change of W1
over one period (a diagnostic, :func:`discrete_w1_step_check`) and iterated closed-loop
trajectories from large initial errors (:func:`discrete_trajectory_check`).

Analytic condition at the control rate (derived in :func:`analytic_straight_line_condition`)
------------------------------------------------------------------------------------------
About straight motion (omega_r = 0), with a = v_r T, the linearised one-period map is block
diagonal: e_x -> (1 - K_x T) e_x and, for (e_y, e_th),
``M = [[1 - a^2 K_y / 2, a - a^2 K_th / 2], [-a K_y, 1 - a K_th]]`` with
``tr M = 2 - a K_th - a^2 K_y / 2`` and ``det M = 1 - a K_th + a^2 K_y / 2``. Jury's conditions
give ``1 - tr + det = a^2 K_y > 0``, ``1 + tr + det = 4 - 2 a K_th > 0`` and ``det < 1``, so
the loop is asymptotically stable iff ``0 < K_x T < 2`` and
``0 < v_r T < min(2 K_th / K_y, 2 / K_th)`` (``det > -1`` never binds first). v_r = 0 is
marginal (double eigenvalue 1), as in continuous time.
"""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import numpy as np

from vrs_symbolic.symbolic import derivations
from vrs_symbolic.params import ModuleGains
from vrs_symbolic.sampled_bound import analytic_straight_line_condition  # the closed form, re-exported
from vrs_symbolic.symbolic.backstepping import lyapunov_W1
from vrs_symbolic.symbolic.layouts import VELOCITY
from vrs_symbolic.verify.evaluator import ColumnEvaluator
from vrs_symbolic.verify.inputs import (
    OperatingRegion,
    _positive_finite,
    _positive_int,
    check_kinematic_gains,
    named_point,
    resolve_gains,
    resolve_law,
)
from vrs_symbolic.verify.sampled_map import DEFAULT_SUBSTEPS, linearised_step_function, sampled_step_function

__all__ = [
    "RHO_TOL",
    "discrete_transition_matrices",
    "spectral_radius",
    "analytic_straight_line_condition",
    "analytic_spectral_radius_straight",
    "max_stable_reference_speed",
    "stable_at_speeds",
    "scenario_speed_stability",
    "discrete_w1_step_check",
    "discrete_trajectory_check",
]

RHO_TOL = 1e-9  # spectral radius >= 1 - RHO_TOL counts as not asymptotically stable


#: periods iterated by :func:`discrete_trajectory_check` at most (60 s up to 100 Hz; faster
#: rates iterate fewer seconds, and report them as ``duration_s``)
MAX_TRAJECTORY_STEPS = 6_000

def discrete_transition_matrices(module: ModuleGains, rate_hz: float, vr, omega_r=0.0, law=None,
                                 substeps: int = DEFAULT_SUBSTEPS) -> np.ndarray:
    """A_d for each (v_r, omega_r) pair (broadcast), shape (N, 3, 3)."""
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    vr, omega_r = np.broadcast_arrays(np.atleast_1d(np.asarray(vr, float)), np.atleast_1d(np.asarray(omega_r, float)))
    fn, _ = resolve_law(law)
    ev = _lin_evaluator(derivations.law_key(fn), _positive_int("substeps", substeps))
    A = ev.named(V_r=np.vstack([vr.ravel(), omega_r.ravel()]), gains=module.kinematic, T=[T])["A_d"]
    return _square_matrices(A)


def _square_matrices(columns: np.ndarray) -> np.ndarray:
    """(n^2, N) evaluator columns of an n x n CasADi matrix output as N matrices, shape (N, n, n)."""
    n = int(round(np.sqrt(columns.shape[0])))
    return columns.T.reshape(-1, n, n).transpose(0, 2, 1)  # CasADi is column-major


def _spectral_radii(matrices: np.ndarray) -> np.ndarray:
    """Largest eigenvalue modulus of each of (N, n, n) matrices."""
    return np.max(np.abs(np.linalg.eigvals(matrices)), axis=1)


@functools.lru_cache(maxsize=32)
def _lin_evaluator(law, substeps) -> ColumnEvaluator:
    return ColumnEvaluator(linearised_step_function(law, substeps))


@functools.lru_cache(maxsize=32)
def _step_evaluator(law, substeps) -> ColumnEvaluator:
    return ColumnEvaluator(sampled_step_function(law, substeps))


def spectral_radius(module: ModuleGains, rate_hz: float, vr, omega_r=0.0, law=None,
                    substeps: int = DEFAULT_SUBSTEPS) -> np.ndarray:
    """Spectral radius of the linearised one-period map for each (v_r, omega_r) (broadcast)."""
    return _spectral_radii(discrete_transition_matrices(module, rate_hz, vr, omega_r, law, substeps))


def analytic_spectral_radius_straight(module: ModuleGains, rate_hz: float, vr) -> np.ndarray:
    """Spectral radius from the analytic characteristic polynomial (omega_r = 0), for tests."""
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    out = []
    for v in np.atleast_1d(np.asarray(vr, float)):
        a = v * T
        roots = np.roots([1.0, -(2 - a * module.K_th - a**2 * module.K_y / 2), 1 - a * module.K_th + a**2 * module.K_y / 2])
        out.append(max(abs(1 - module.K_x * T), float(np.max(np.abs(roots)))))
    return np.array(out)


def max_stable_reference_speed(module: ModuleGains, rate_hz: float, omega_r_values=(0.0,), law=None, *,
                               v_upper: float | None = None, n_grid: int = 400,
                               substeps: int = DEFAULT_SUBSTEPS) -> dict[str, Any]:
    """Largest v_r such that the linearised sampled loop is asymptotically stable on (0, v_r].

    For each omega_r, a grid on (0, v_upper] finds the first v_r with spectral radius >= 1, and
    bisection refines it. The answer is the minimum over ``omega_r_values``.

    Parameters
    ----------
    module : ModuleGains
        The module gains (K_x, K_y, K_th are used).
    rate_hz : float
        Control rate, Hz.
    omega_r_values : sequence of float, default (0.0,)
        Reference turn rates to scan, rad/s.
    law : str or callable, optional
        Kinematic law (a name of :data:`~vrs_symbolic.verify.inputs.LAWS` or a callable); default eq (21).
    v_upper : float, optional
        End of the scan, m/s; default twice the analytic straight-line bound (at least 1).
    n_grid : int, default 400
        Grid points of the scan.
    substeps : int
        RK4 substeps per control period of the sampled map.

    Returns
    -------
    dict
        ``max_stable_vr_mps``, ``is_lower_bound`` (stable on the whole scan),
        ``limiting_omega_r``, ``per_omega`` (list of dicts), ``v_upper``.
    """
    fn, _ = resolve_law(law)
    if v_upper is None:
        v_upper = max(2.0 * analytic_straight_line_condition(module, rate_hz)["vr_bound_mps"], 1.0)
    v_upper = _positive_finite("v_upper", v_upper)
    omegas = np.atleast_1d(np.asarray(omega_r_values, float))
    grid = np.linspace(v_upper / n_grid, v_upper, n_grid)
    per = []
    for w in omegas:
        rho = spectral_radius(module, rate_hz, grid, w, fn, substeps)
        bad = np.nonzero(rho >= 1.0 - RHO_TOL)[0]
        if bad.size == 0:
            per.append(dict(omega_r=float(w), max_stable_vr_mps=float(v_upper), is_lower_bound=True))
            continue
        i = int(bad[0])
        lo, hi = (0.0, grid[0]) if i == 0 else (grid[i - 1], grid[i])
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if spectral_radius(module, rate_hz, [mid], w, fn, substeps)[0] >= 1.0 - RHO_TOL:
                hi = mid
            else:
                lo = mid
            if hi - lo < 1e-10 * max(1.0, hi):
                break
        per.append(dict(omega_r=float(w), max_stable_vr_mps=float(lo), is_lower_bound=False))
    worst = min(per, key=lambda d: d["max_stable_vr_mps"])
    return dict(max_stable_vr_mps=worst["max_stable_vr_mps"], is_lower_bound=worst["is_lower_bound"],
                limiting_omega_r=worst["omega_r"], per_omega=per, v_upper=float(v_upper))


def stable_at_speeds(gains, rate_hz: float, vr_values, omega_r_values=0.0, law=None, *,
                     substeps: int = DEFAULT_SUBSTEPS) -> dict[str, Any]:
    """Is the sampled kinematic loop stable at the given module reference speeds?

    Parameters
    ----------
    gains : GainSet, ModuleGains, gain-file name/path or None (the paper's)
    rate_hz : float
        Control rate.
    vr_values : array-like
        Module reference speeds v_r (m/s), e.g. measured in a simulation.
    omega_r_values : float or array-like
        Matching reference yaw rates (broadcast against ``vr_values``), default 0 (straight).
    law : optional kinematic law (default eq (21)).

    Returns
    -------
    dict
        ``vr_mps``, ``omega_r_radps``, ``spectral_radius``, ``stable`` (per point),
        ``all_stable``, ``max_spectral_radius``, ``first_unstable_vr_mps`` (smallest unstable
        v_r given, or None), ``analytic_straight_bound_mps`` and the condition text.
    """
    gs = resolve_gains(gains)
    check_kinematic_gains(gs.module)
    vr, w = np.broadcast_arrays(np.atleast_1d(np.asarray(vr_values, float)), np.atleast_1d(np.asarray(omega_r_values, float)))
    if vr.size == 0 or not np.all(np.isfinite(vr)) or not np.all(np.isfinite(w)):
        raise ValueError("vr_values / omega_r_values: expected a non-empty array of finite numbers, got "
                         f"{vr.size} point(s), {int(np.count_nonzero(~np.isfinite(vr) | ~np.isfinite(w)))} not finite")
    rho = spectral_radius(gs.module, rate_hz, vr.ravel(), w.ravel(), law, substeps)
    stable = (rho < 1.0 - RHO_TOL) & (vr.ravel() > 0)
    unstable_v = vr.ravel()[~stable & (vr.ravel() > 0)]
    analytic = analytic_straight_line_condition(gs.module, rate_hz)
    return dict(rate_hz=float(rate_hz), vr_mps=vr.ravel().tolist(), omega_r_radps=w.ravel().tolist(),
                spectral_radius=rho.tolist(), stable=stable.tolist(), all_stable=bool(np.all(stable[vr.ravel() > 0])),
                max_spectral_radius=float(rho.max()),
                first_unstable_vr_mps=None if unstable_v.size == 0 else float(unstable_v.min()),
                analytic_straight_bound_mps=analytic["vr_bound_mps"], condition=analytic["condition"],
                note="v_r = 0 is marginal (eigenvalue 1) and is not counted as unstable")


def scenario_speed_stability(result, *, max_points: int = 50_000) -> dict[str, Any] | None:
    """:func:`stable_at_speeds` on the module references (v_r, omega_r) logged by a simulation.

    ``result`` is a :class:`vrs_symbolic.sim.SimResult`; every control instant of every module
    is one point (subsampled evenly to at most ``max_points``). Returns None without modules.
    """
    modules = getattr(result, "modules", None)
    if modules is None or "V_r" not in modules.logs:
        return None
    V_r = np.asarray(modules.logs["V_r"])[: modules.k_end]
    v, w = V_r[:, :, VELOCITY.index("v")].ravel(), V_r[:, :, VELOCITY.index("omega")].ravel()
    keep = np.isfinite(v) & np.isfinite(w)
    v, w = v[keep], w[keep]
    if v.size == 0:
        return None
    if v.size > max_points:
        idx = np.linspace(0, v.size - 1, max_points).astype(int)
        v, w = v[idx], w[idx]
    rate = float(result.scenario.control_rate_hz)
    s = stable_at_speeds(result.gains, rate, v, w)
    stable = np.asarray(s["stable"])
    moving = v > 0
    bound = max_stable_reference_speed(result.gains.module, rate, [0.0, float(np.max(np.abs(w)))])
    rho = np.asarray(s["spectral_radius"])
    return dict(rate_hz=rate, vr_max_mps=float(v.max()), vr_p95_mps=float(np.percentile(v, 95)),
                omega_r_max_radps=float(np.max(np.abs(w))), fraction_unstable=float(np.mean(~stable[moving]))
                if moving.any() else 0.0,
                max_spectral_radius=float(rho[moving].max()) if moving.any() else float(rho.max()),
                all_stable=s["all_stable"], analytic_straight_bound_mps=s["analytic_straight_bound_mps"],
                max_stable_vr_mps=bound["max_stable_vr_mps"], n_points=int(v.size),
                diverged=bool(getattr(result, "diverged", False)))


@functools.lru_cache(maxsize=32)
def _w1_step(law, substeps) -> ca.Function:
    step = sampled_step_function(law, substeps)
    e, V_r, k, T = ca.SX.sym("e", 3), ca.SX.sym("V_r", 2), ca.SX.sym("gains", 3), ca.SX.sym("T")
    e_next = step(e=e, V_r=V_r, gains=k, T=T, dV=ca.DM.zeros(2))["e_next"]
    return ca.Function("w1_step", [e, V_r, k, T], [lyapunov_W1(e, k[1]), lyapunov_W1(e_next, k[1])],  # eq (19)
                       ["e", "V_r", "gains", "T"], ["W1", "W1_next"])


def discrete_w1_step_check(module: ModuleGains, region: OperatingRegion, rate_hz: float, law=None, *,
                           n_samples: int = 200_000, seed: int = 0, substeps: int = DEFAULT_SUBSTEPS,
                           bins: int = 0) -> dict[str, Any]:
    """W1 change over one control period, sampled over the region (a diagnostic).

    At the control rate W1 is not a Lyapunov function of the sampled loop: on the e_y axis
    (where W1dot = 0) the held command turns the module and W1 grows by about
    W1 (v_r T)^4 K_y^2 / 4 per step. The check reports the largest increase, where, the
    largest relative increase and the fraction of samples where W1 grows.
    """
    fn, _ = resolve_law(law)
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    ev = ColumnEvaluator(_w1_step(derivations.law_key(fn), _positive_int("substeps", substeps)))
    rng = np.random.default_rng(seed + 3)
    x = region.sample(rng, int(n_samples))
    w = ev.named(e=x[:3], V_r=x[3:5], gains=module.kinematic, T=[T])
    w0, w1 = w["W1"], w["W1_next"]
    dW = (w1 - w0)[0]
    rel = dW / np.maximum(w0[0], 1e-12)
    i, j = int(np.argmax(dW)), int(np.argmax(rel))
    out = dict(max_increase=float(dW[i]), where=named_point(x[:, i]), max_relative_increase=float(rel[j]),
               where_relative=named_point(x[:, j]), fraction_increasing=float(np.mean(dW > 1e-12)),
               n_samples=int(n_samples))
    if bins:
        binned = np.full((bins, bins), -np.inf)
        iy = np.clip(((x[1] + region.e_xy_max) / (2 * region.e_xy_max) * bins).astype(int), 0, bins - 1)
        it = np.clip(((x[2] + region.e_th_max) / (2 * region.e_th_max) * bins).astype(int), 0, bins - 1)
        np.maximum.at(binned, (it, iy), rel)
        out["binned_relative"] = binned
    return out


@functools.lru_cache(maxsize=1)
def _w1_evaluator() -> ColumnEvaluator:
    e, K_y = ca.SX.sym("e", 3), ca.SX.sym("K_y")
    return ColumnEvaluator(ca.Function("W1", [e, K_y], [lyapunov_W1(e, K_y)]))  # eq (19)


def discrete_trajectory_check(module: ModuleGains, region: OperatingRegion, rate_hz: float, law=None, *,
                              n_starts: int = 2000, duration_s: float = 60.0, seed: int = 0,
                              substeps: int = DEFAULT_SUBSTEPS, vr_floor: float | None = None) -> dict[str, Any]:
    """Iterate the sampled-data loop from random initial errors of the region.

    Reference speeds are drawn from [max(vr_min, vr_floor), vr_max] (default floor 10 % of
    vr_max: with v_r near 0 nothing converges, as in continuous time), e and omega_r from the
    region; the loop is the one of ``sampled_step_function`` (no velocity error). A run
    *fails* when W1 at the end exceeds W1 at the start (the continuous-time loop never does
    that: W1 is non-increasing there); it is *slow* when W1 did not shrink 10x.

    Returns
    -------
    dict
        ``fraction_failing``, ``min_failing_vr_mps`` (smallest v_r of a failing run, None if
        none), ``fraction_not_converging`` (W1 not shrunk 10x), ``max_w1_ratio`` and ``where``,
        ``max_final_error``, ``n_starts``, ``duration_s``, ``vr_range``.
    """
    fn, _ = resolve_law(law)
    ev = _step_evaluator(derivations.law_key(fn), _positive_int("substeps", substeps))
    k, zero = module.kinematic, np.zeros(2)
    return sampled_runs(lambda e, x, T: ev.named(e=e, V_r=x[3:5], gains=k, T=[T], dV=zero)["e_next"], module.K_y, region,
                        rate_hz,
                        n_starts=n_starts, duration_s=duration_s, seed=seed, vr_floor=vr_floor)


def sampled_runs(step, K_y: float, region: OperatingRegion, rate_hz: float, *, n_starts: int, duration_s: float,
                 seed: int, vr_floor: float | None) -> dict[str, Any]:
    """Iterate ``step(e[3xM], x[5xM], T) -> e_next`` from random errors of ``region``; W1 (eq (19)
    with ``K_y``) at the end against the start. The draws, the v_r floor, the bound of
    MAX_TRAJECTORY_STEPS periods and the returned dict are those of
    :func:`discrete_trajectory_check`, for any sampled law."""
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    rng = np.random.default_rng(seed + 4)
    x = region.sample(rng, int(n_starts))
    floor = 0.1 * region.vr_max if vr_floor is None else float(vr_floor)
    v_lo = min(max(region.vr_min, floor), region.vr_max)
    x[3] = rng.uniform(v_lo, region.vr_max, int(n_starts))
    e = x[:3].copy()
    w_fn = _w1_evaluator()
    (w_start,) = w_fn(e, [K_y])  # eq (19)
    n_steps = int(round(duration_s / T))
    if n_steps > MAX_TRAJECTORY_STEPS:  # fast rates: the first MAX_TRAJECTORY_STEPS periods (reported)
        n_steps = MAX_TRAJECTORY_STEPS
        duration_s = n_steps * T
    for _ in range(n_steps):
        e = step(e, x, T)
        e[~np.isfinite(e)] = 1e6
        np.clip(e, -1e6, 1e6, out=e)
    (w_end,) = w_fn(e, [K_y])
    ratio = (w_end / np.maximum(w_start, 1e-300))[0]
    failing = ratio > 1.0
    i = int(np.argmax(ratio))
    return dict(fraction_failing=float(np.mean(failing)),
                min_failing_vr_mps=float(x[3][failing].min()) if failing.any() else None,
                fraction_not_converging=float(np.mean(ratio > 0.1)), max_w1_ratio=float(ratio[i]), where=named_point(x[:, i]),
                max_final_error=float(np.max(np.abs(e[:2]))), n_starts=int(n_starts), duration_s=float(duration_s),
                vr_range=[float(v_lo), region.vr_max])


