"""The VRS follower as compiled-friendly Functions: one period on a waypoint table, and a stretch of K periods.

The simulator's VRS closed loop (:func:`vrs_symbolic.sim.vrs.simulate_vrs`) per control period:
the path geometry of :func:`~vrs_symbolic.symbolic.pathsearch.path_search_function` (projection
with monotone progress, curvature ahead, eq (5) look-ahead distance, look-ahead point, path
left) followed by :func:`~vrs_symbolic.symbolic.loop.vrs_step_function` (eqs (3)-(6), the speed
PID and the VRS ODE with the commands held). Both are called, not re-typed: this module only
wires them, so that a run of the follower is one call of compiled code per stretch of periods.

The follower state ``z`` (:data:`FOLLOWER_STATE`) is the VRS state, the speed PID state and the
previous projection ``s_prev``; the per-period log row (:data:`FOLLOWER_ROW`) holds the commands
and the path quantities of the period, as the simulator logs them.
"""

from __future__ import annotations

import functools

import casadi as ca

from vrs_symbolic._expr import integer
from vrs_symbolic.param_blocks import PursuitGains
from vrs_symbolic.symbolic.layouts import SPEED_PID_STATE, VRS_STATE
from vrs_symbolic.symbolic.loop import vrs_step_function
from vrs_symbolic.symbolic.pathsearch import PATH_INFO, PATH_WINDOW, path_search_function

__all__ = ["FOLLOWER_STATE", "FOLLOWER_ROW", "FOLLOWER_INPUTS", "follower_period_function", "follower_stretch_function",
           "stretch_function"]

#: The follower state: VRS state (x, y, th, v), speed PID state (integral, e_prev) and the previous projection.
FOLLOWER_STATE = (*VRS_STATE.entries, *SPEED_PID_STATE.entries, "s_prev")
#: One period's log: the commands of ``vrs_closed_step``, eq (5)'s inputs and output, the projection
#: (s_proj becomes the next s_prev), the path left as the step saw it, and path_search's status.
FOLLOWER_ROW = ("omega", "delta", "v_set", "accel", "L_d", "kappa", "cross_track", "s", "s_remaining",
                "window_ok", "lookahead_ok")
#: Inputs of both Functions: the state (z0 of the stretch), then the shared ones.
FOLLOWER_INPUTS = ("z", "path_xy", "path_info", "window", "pursuit", "dt", "s_remaining_max")


@functools.lru_cache(maxsize=None)
def follower_period_function(n_max: int, window_segments: int, lookahead_segments: int, substeps: int,
                             lookahead_mode: str = "dynamic", reading: str = "product") -> ca.Function:
    """``vrs_follower_period``: ``path_search`` then ``vrs_closed_step``, one control period.

    Parameters
    ----------
    n_max, window_segments, lookahead_segments, lookahead_mode, reading
        Those of :func:`~vrs_symbolic.symbolic.pathsearch.path_search_function`.
    substeps : int
        RK4 substeps of the VRS ODE per period (:func:`~vrs_symbolic.symbolic.loop.vrs_step_function`).

    Returns
    -------
    casadi.Function
        Inputs :data:`FOLLOWER_INPUTS`: ``z[7]`` (:data:`FOLLOWER_STATE`), ``path_xy[2 n_max]``,
        ``path_info[4]``, ``window[2]``, ``pursuit``, ``dt`` and ``s_remaining_max`` (the path
        left that the speed law sees is ``min(s_remaining, s_remaining_max)``: a finite stand-in
        for the infinite rest of a closed path). Outputs ``z_next[7]`` and ``row[11]``
        (:data:`FOLLOWER_ROW`).
    """
    search = path_search_function(integer(n_max, where="n_max", minimum=3),
                                  integer(window_segments, where="window_segments", minimum=2),
                                  integer(lookahead_segments, where="lookahead_segments", minimum=2),
                                  lookahead_mode, reading)
    step = vrs_step_function(integer(substeps, where="substeps", minimum=1), False)
    z = ca.MX.sym("z", len(FOLLOWER_STATE))
    xy, info = ca.MX.sym("path_xy", 2 * n_max), ca.MX.sym("path_info", len(PATH_INFO))
    window, pursuit = ca.MX.sym("window", len(PATH_WINDOW)), ca.MX.sym("pursuit", PursuitGains.size())
    dt, s_cap = ca.MX.sym("dt"), ca.MX.sym("s_remaining_max")
    n_x, n_pid = VRS_STATE.size, SPEED_PID_STATE.size
    x, pid, s_prev = z[:n_x], z[n_x:n_x + n_pid], z[n_x + n_pid]
    found = search.call({"p": x[:2], "v_F": x[3], "s_prev": s_prev, "path_xy": xy, "path_info": info,
                         "window": window, "pursuit": pursuit})
    s_rem = ca.fmin(found["s_remaining"], s_cap)
    moved = step.call({"x": x, "target": found["target"], "s_remaining": s_rem, "pid_state": pid,
                       "pursuit": pursuit, "dt": dt})
    projection = found["projection"]
    s_proj = projection[0]
    row = ca.vertcat(moved["omega_F"], moved["delta"], moved["v_set"], moved["accel"], found["L_d"], found["kappa"],
                     projection[2], s_proj, s_rem, found["status"])
    return ca.Function("vrs_follower_period", [z, xy, info, window, pursuit, dt, s_cap],
                       [ca.vertcat(moved["x_next"], moved["pid_state_next"], s_proj), row],
                       list(FOLLOWER_INPUTS), ["z_next", "row"])


def follower_stretch_function(period: ca.Function, n_periods: int) -> ca.Function:
    """``vrs_follower_stretch``: ``period`` accumulated over ``n_periods`` periods (``mapaccum``), the
    shared inputs given once.

    Inputs :data:`FOLLOWER_INPUTS` (``z`` the state at the first period); outputs ``Z[7 x K]`` (the
    state after each period: column j is z_{j+1}) and ``rows[11 x K]`` (period j's log row).
    """
    K = integer(n_periods, where="n_periods", minimum=1)
    acc = period.mapaccum("vrs_follower_acc", K)  # z accumulated, the other inputs mapped over the K periods
    args = [ca.MX.sym(period.name_in(i), period.sparsity_in(i)) for i in range(period.n_in())]
    shared = {name: ca.repmat(a, 1, K) for name, a in zip(FOLLOWER_INPUTS[1:], args[1:])}
    out = acc.call({"z": args[0], **shared})
    return ca.Function("vrs_follower_stretch", args, [out["z_next"], out["row"]], list(FOLLOWER_INPUTS), ["Z", "rows"])


def stretch_function(step: ca.Function, n_periods: int, n_accum: int, per_period, name: str) -> ca.Function:
    """``step`` accumulated over ``n_periods`` periods (``mapaccum``): the generic stretch of a loop step.

    Inputs (the names and order of ``step``'s): the first ``n_accum`` are the state at the first
    period; those named in ``per_period`` hold one block per period side by side (``size2 * K``
    columns, block j the period j's); the others are given once and shared by every period.
    Outputs (``step``'s names): each one block per period side by side (the accumulated ones:
    the state after each period).
    """
    K = integer(n_periods, where="n_periods", minimum=1)
    names = [step.name_in(i) for i in range(step.n_in())]
    unknown = set(per_period) - set(names[n_accum:])
    if unknown:
        raise ValueError(f"per_period: {sorted(unknown)} are not non-accumulated inputs of {step.name()} ({names})")
    acc = step.mapaccum(name + "_acc", K, n_accum)
    args, mapped = [], []
    for i, n in enumerate(names):
        rows, cols = step.size1_in(i), step.size2_in(i)
        a = ca.MX.sym(n, rows, cols * K if n in per_period else cols)
        args.append(a)
        mapped.append(a if i < n_accum or n in per_period else ca.repmat(a, 1, K))
    out = acc(*mapped)
    return ca.Function(name, args, list(out), names, [step.name_out(j) for j in range(step.n_out())])
