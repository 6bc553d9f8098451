"""The VRS closed loop: path geometry + ``vrs_lookahead`` + ``ppc_pid_step`` + VRS ODE.

Compiled in stretches of periods (:mod:`vrs_symbolic.sim.follower`) by default; the numpy path
geometry of :class:`~vrs_symbolic.paths.Path` one period per call otherwise (see ``search``).
Per control period: project the VRS on the path (monotone progress), Menger curvature of the
three points ahead, look-ahead distance eq (5), look-ahead point on the path, pure pursuit and
speed PID, then the VRS unicycle integrated over the period with the commands held (RK4
substeps). The symbolic pieces are the Functions of :mod:`vrs_symbolic.symbolic.pursuit`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from vrs_symbolic.params import PursuitGains
from vrs_symbolic.sim.compiled import FastFunction
from vrs_symbolic.sim.follower import ROW, CompiledFollower
from vrs_symbolic.symbolic import pursuit
from vrs_symbolic.symbolic.loop import vrs_step_function

_S_REMAINING_CLOSED = 1e9  # "infinite" path left on closed paths (finite for the C side)
END_TOLERANCE_M = 0.3  # an open path is done when the VRS rests this close to its end
MAX_STEPS = 1_000_000  # control steps of one VRS run (the log is allocated up front)
MAX_SUBSTEPS = 1_000  # RK4 substeps per period
MAX_CUTS = 8  # searches cut by the compiled follower's windows before the rest of a run goes to the Python one
SEARCHES = ("compiled", "python")
#: The follower simulate_vrs runs by default (``search``): the compiled one agrees with the Python one to
#: rounding (1e-15 m on the VRS), which a sensitive closed loop can grow (fig11's modules: 2.3e-7 m).
DEFAULT_SEARCH = "compiled"
VRS_COLUMNS = ("t", "x", "y", "th", "v", "omega", "delta", "v_set", "accel", "L_d", "kappa", "cross_track", "s")


@lru_cache(maxsize=None)
def _lookahead(mode: str, reading: str) -> ca.Function:
    return pursuit.lookahead_function(mode, reading)


@dataclass
class VrsTrajectory:
    """VRS log at the control instants t_k (arrays of equal length K+1; commands of step k)."""

    data: dict[str, np.ndarray]
    reached_end: bool
    diverged: bool
    lost_path: bool = False  # see lost_path()

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def __len__(self) -> int:
        return len(self.data["t"])

    @property
    def pose(self) -> np.ndarray:
        return np.column_stack([self.data["x"], self.data["y"], self.data["th"]])


def simulate_vrs(path, pursuit_gains: PursuitGains, *, initial_pose, initial_speed: float = 0.0, dt: float = 0.1,
                 duration: float = 100.0, substeps: int = 10, lookahead: str = "dynamic", reading: str = "product",
                 divergence_bound_m: float = 1e3, stop_at_s: float | None = None, speed_cap=None,
                 v_max_at=None, search: str = DEFAULT_SEARCH) -> VrsTrajectory:
    """Simulate the VRS path follower.

    Parameters
    ----------
    path : vrs_symbolic.paths.Path
    pursuit_gains : PursuitGains
    initial_pose : (x, y, th) of the VRS, m and rad
    initial_speed : m/s
    dt : control period, s
    duration : upper bound on the simulated time, s; an open path ends earlier when the VRS
        has stopped at its end.
    substeps : RK4 steps per control period for the VRS ODE.
    lookahead : "dynamic" (eq (5)) or "static" (ref. [19], ``pursuit_gains.L_static``)
    reading : reading of eq (5), "product" (default) or "reduction"
    divergence_bound_m : cross-track distance beyond which the run stops as diverged.
    stop_at_s : optional arc length (unwrapped on closed paths) at which the run stops with
        ``reached_end`` set: ``path.length`` ends a closed path after one lap. Default: no
        such stop (an open path still ends at its end).
    speed_cap : None or (v_module_max, l_max)
        The formation-aware cap of eq (6) (rate-aware option): v_F + l_max |omega_F| <= v_module_max,
        with the curvature of ``pursuit.N_PREVIEW`` path points up to the braking distance
        v_max^2 / (2 a_stop) ahead previewed.
    v_max_at : callable or None
        ``v_max_at(s)``: a lower speed limit (m/s) at arc length s, or None; eq (6)'s v_max (and
        v_min, if above) become it there (a slot schedule that slows the VRS through a passage).
    search : "compiled" (default) or "python"
        Where the periods after the first run. "compiled": in stretches of
        :data:`~vrs_symbolic.sim.follower.STRETCH` periods, one call of the compiled follower
        (:mod:`vrs_symbolic.symbolic.follower`: ``path_search`` then ``vrs_closed_step``) each,
        the checks below between (and within) the calls. The first period (the global
        projection: no previous one yet), runs with ``speed_cap`` or ``v_max_at``, paths that do
        not fit a waypoint table (stations other than ``k ds``) and a period whose search is
        cut by its window (``path_search``'s status: a look-ahead longer than the window was
        sized for; the rest of the run after :data:`MAX_CUTS` of them, or a cut on the first
        period of a stretch) take "python": the numpy path code of
        :class:`~vrs_symbolic.paths.Path` and one VRS step per call. The two agree to
        rounding (the path arithmetic differs in the last bits, e.g. ``math.hypot``).
    """
    if search not in SEARCHES:
        raise ValueError(f"search: expected one of {SEARCHES}, got {search!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a positive control period, got {dt!r}")
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration: expected a positive time, got {duration!r}")
    if stop_at_s is not None and not (np.isfinite(stop_at_s) and stop_at_s > 0):
        raise ValueError(f"stop_at_s: expected a positive arc length in m, got {stop_at_s!r}")
    q0 = np.asarray(initial_pose, dtype=float)
    if q0.shape != (3,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"initial_pose: expected 3 finite numbers (x, y, th), got {initial_pose!r}")
    if isinstance(substeps, bool) or int(substeps) != substeps or not 1 <= substeps <= MAX_SUBSTEPS:
        raise ValueError(f"substeps: expected an integer in [1, {MAX_SUBSTEPS}], got {substeps!r}")
    look = FastFunction(_lookahead(lookahead, reading))
    step = FastFunction(vrs_step_function(int(substeps), speed_cap is not None))  # the VRS period of the closed loop
    p_vec = pursuit_gains.to_vector()
    look.set("pursuit", p_vec)
    step.set("pursuit", p_vec)
    if v_max_at is not None and not callable(v_max_at):
        raise TypeError(f"v_max_at: expected a callable s -> speed or None, got {v_max_at!r}")
    i_vmax, i_vmin = type(pursuit_gains).layout().index("v_max"), type(pursuit_gains).layout().index("v_min")
    limit_now = None
    if speed_cap is not None:
        cap = np.asarray(speed_cap, float)
        if cap.shape != (2,) or not np.all(np.isfinite(cap)) or cap[0] <= 0 or cap[1] < 0:
            raise ValueError(f"speed_cap: expected (v_module_max > 0, l_max >= 0), got {speed_cap!r}")
        # preview points: evenly up to the distance in which the VRS brakes from v_max at a_stop
        horizon = pursuit_gains.v_max**2 / (2 * pursuit_gains.a_stop) + pursuit_gains.L_max / 4
        d_ahead = horizon * np.arange(1, pursuit.N_PREVIEW + 1) / pursuit.N_PREVIEW
    step.set("dt", dt)
    if duration / dt > MAX_STEPS:
        raise ValueError(f"duration: {duration!r} s at dt = {dt!r} s is {duration / dt:.3g} control steps, more than "
                         f"the limit {MAX_STEPS} (duration / dt)")
    n_steps = int(round(duration / dt))
    log = np.full((n_steps + 1, len(VRS_COLUMNS)), np.nan)
    x = np.array([*q0, float(initial_speed)])
    pid = np.zeros(2)
    s_prev = None
    reached_end = diverged = False
    k_last = n_steps
    follower = None
    if search == "compiled" and speed_cap is None and v_max_at is None:
        follower = CompiledFollower.for_path(path, pursuit_gains, substeps=int(substeps), lookahead=lookahead,
                                             reading=reading, dt=dt, s_remaining_max=_S_REMAINING_CLOSED)
    k, cuts, python_next = 0, 0, False
    while k <= n_steps:
        if follower is not None and s_prev is not None and not python_next:
            # a stretch of periods in one compiled call; the checks below are the Python loop's, in its order
            m = min(follower.n_periods, n_steps + 1 - k)
            Z, rows = follower.stretch(np.concatenate([x, pid, [s_prev]]), p_vec)
            Z, rows = Z[:m], rows[:m]
            cut = np.flatnonzero((rows[:, ROW["window_ok"]] == 0) | (rows[:, ROW["lookahead_ok"]] == 0))
            n_ok = int(cut[0]) if cut.size else m  # a search cut by its window: the Python follower from there
            x_before = np.vstack([x, Z[:max(n_ok - 1, 0), :4]])[:n_ok]
            cross, s_proj = rows[:n_ok, ROW["cross_track"]], rows[:n_ok, ROW["s"]]
            div = ~np.all(np.isfinite(Z[:n_ok, :4]), axis=1) | (np.abs(cross) > divergence_bound_m)
            end = ((rows[:n_ok, ROW["s_remaining"]] < END_TOLERANCE_M) & (np.abs(x_before[:, 3]) < 0.02)
                   if not path.closed else np.zeros(n_ok, bool))
            stop = s_proj >= stop_at_s if stop_at_s is not None else np.zeros(n_ok, bool)
            hit = np.flatnonzero(div | end | stop)
            n_log = int(hit[0]) + 1 if hit.size else n_ok
            t = (k + np.arange(n_log)) * dt
            log[k:k + n_log] = np.column_stack([t, x_before[:n_log], rows[:n_log, [ROW[c] for c in VRS_COLUMNS[5:]]]])
            if hit.size:
                j = int(hit[0])
                diverged, reached_end = bool(div[j]), not bool(div[j])
                k_last = k + j
                break
            if n_ok:
                x, pid, s_prev = Z[n_ok - 1, :4].copy(), Z[n_ok - 1, 4:6].copy(), float(Z[n_ok - 1, 6])
            k += n_ok
            if n_ok < m:  # the cut period on the Python follower, then compiled again (unless it keeps cutting)
                cuts += 1
                python_next = True
                if n_ok == 0 or cuts > MAX_CUTS:
                    follower = None
            continue
        s_proj, _, cross = path.project(x[:2], s_prev)
        s_prev = s_proj
        kappa = path.curvature_ahead(s_proj)
        L_d = float(look(x[3], kappa)[0][0])
        target, _ = path.lookahead_point(x[:2], s_proj, L_d)
        s_rem = path.remaining(s_proj)
        s_rem = _S_REMAINING_CLOSED if not np.isfinite(s_rem) else s_rem
        if v_max_at is not None:
            limit = v_max_at(s_proj)
            limit = None if limit is None or limit >= pursuit_gains.v_max else float(limit)
            if limit != limit_now:
                p_k = p_vec.copy()
                if limit is not None:
                    p_k[i_vmax], p_k[i_vmin] = limit, min(p_k[i_vmin], limit)
                step.set("pursuit", p_k)
                limit_now = limit
        if speed_cap is not None:
            ahead = [min(s_proj + d, path.length) if not path.closed else s_proj + d for d in d_ahead]
            kappas = [path.curvature_ahead(a) for a in ahead]
            step.set("speed_cap", np.concatenate([cap, kappas, np.asarray(ahead) - s_proj]))
        x_next, pid_next, accel, delta, omega, v_set = step(x, target, s_rem, pid)
        log[k] = (k * dt, x[0], x[1], x[2], x[3], omega[0], delta[0], v_set[0], accel[0], L_d, kappa, cross, s_proj)
        if not np.all(np.isfinite(x_next)) or abs(cross) > divergence_bound_m:
            diverged, k_last = True, k
            break
        if not path.closed and s_rem < END_TOLERANCE_M and abs(x[3]) < 0.02:
            reached_end, k_last = True, k
            break
        if stop_at_s is not None and s_proj >= stop_at_s:
            reached_end, k_last = True, k
            break
        x = x_next.copy()
        pid = pid_next.copy()
        k += 1
        python_next = False
    log = log[: k_last + 1]
    lost = lost_path(log[:, VRS_COLUMNS.index("cross_track")], pursuit_gains.L_max)
    return VrsTrajectory({c: log[:, i].copy() for i, c in enumerate(VRS_COLUMNS)}, reached_end, diverged, lost)


def lost_path(cross_track, L_max: float) -> bool:
    """Whether the VRS lost its path: farther from it than ``L_max`` and than at the start.

    Beyond the largest look-ahead distance ``L_max`` the look-ahead circle no longer meets the
    path and the follower steers at a fallback point; a run that starts that far off is
    flagged only once it gets farther away than it started. (The divergence bound of
    ``simulate_vrs``, 1 km by default, only catches a run that has gone far astray.)
    """
    cross = np.abs(np.asarray(cross_track, dtype=float))
    cross = cross[np.isfinite(cross)]
    if cross.size == 0:
        return False
    return bool(np.any(cross > max(float(L_max), float(cross[0]))))
