"""Path projection, curvature ahead and look-ahead point on a waypoint table, as one CasADi Function.

The VRS follower's path geometry (:class:`vrs_symbolic.paths.Path`: :meth:`~Path.project` with
monotone progress, :meth:`~Path.curvature_ahead`, :meth:`~Path.lookahead_point`) written as a
symbolic graph with bounded work, for the module microcontrollers (``vrs codegen`` exports it
as ``path_search``) and for a simulator that wants the follower in one compiled call:

* the path is a **table** of ``n_max`` points (``path_xy``, x0, y0, x1, y1, ...: a
  ``real path[N][2]`` in flash) of which the first ``n`` are used, sampled at the uniform
  arc-length spacing ``ds`` of :func:`vrs_symbolic.paths.geometry.uniform_stations` (station k
  at ``k ds``; an open path's last point at ``length``, a closed path's closing segment from
  the last point back to the first);
* the projection searches a **window** of at most ``window_segments`` segments starting at
  the segment of ``s_prev - window_back`` (Path.project's window), the look-ahead at most
  ``lookahead_segments`` segments from the projection. Each search is a gather of the window's
  points by index (one loop) followed by elementwise operations on the window (one loop per
  operation): no data-dependent loop, no allocation, the work size fixed at build time;
* the look-ahead distance between the two is eq (5), the symbolic layer's
  :func:`~vrs_symbolic.symbolic.pursuit.lookahead_function` (not re-typed).

Within its windows the Function takes the branches of the numpy code in the same order (ties,
the last exit of the look-ahead circle, the fallback points), so it agrees with it to
rounding. Where a search would need more segments than its window (a finer ``ds`` or a
longer look-ahead than the window was built for) the ``status`` output says so; the numpy
code's unbounded last-resort search (the first path point outside the look-ahead circle
anywhere ahead) is bounded by the look-ahead window here.
"""

from __future__ import annotations

import functools

import casadi as ca

from vrs_symbolic._expr import integer
from vrs_symbolic.param_blocks import PursuitGains
from vrs_symbolic.symbolic.pursuit import lookahead_function

__all__ = ["PATH_INFO", "PATH_WINDOW", "PATH_PROJECTION", "PATH_STATUS", "path_search_function"]

#: Entries of the ``path_info`` input: points used, spacing (m), length (m), 1 if closed else 0.
PATH_INFO = ("n", "ds", "length", "closed")
#: Entries of the ``window`` input: how far the projection may move back and ahead (m); Path.project's
#: defaults are 2 and max(10, 40 ds).
PATH_WINDOW = ("window_back", "window_ahead")
#: Entries of the ``projection`` output.
PATH_PROJECTION = ("s_proj", "distance", "cross_track", "segment")
#: Entries of the ``status`` output (1: the search fitted its window, 0: it was cut).
PATH_STATUS = ("window_ok", "lookahead_ok")

_TIE_REL = 1e-9  # Path.project: a tie within this relative distance goes to the later leg
_ROOT_TOL = 1e-12  # Path._root: a root this far outside [u_min, 1] still counts (then clamped)
_COLLINEAR = 1e-14  # menger: cross-product round-off below this fraction of its terms is no curvature


class _Table:
    """The waypoint table and the segment arrays of Path._build_segments, evaluated by index.

    Everything is inline in one graph: a sub-Function that indexes the table would make CasADi
    reserve work for a copy of the whole table (2 n_max reals) at every call site.
    """

    def __init__(self, xy, info, n_max):
        self.xy, self.info, self.n_max = xy, info, n_max
        self.n, self.ds, self.L, self.closed = info[0], info[1], info[2], info[3]
        self.m = self.n - 1 + self.closed  # segments per lap
        # closed paths: two laps of segments (Path stores its arrays twice), open: one
        self.total = self.m * (1 + self.closed)

    def station(self, k):
        """Arc length of station k = 0 .. n (open: the last point at length; closed: k = n closes)."""
        return ca.if_else(k >= self.n - 1 + self.closed, self.L, k * self.ds)

    def point(self, k):
        """(x, y) of table point k (k = n wraps to 0), indices clamped to the table."""
        k = ca.if_else(k >= self.n, k - self.n, k)
        k = ca.fmin(ca.fmax(k, 0), self.n_max - 1)
        return self.xy[2 * k], self.xy[2 * k + 1]

    def segment(self, g):
        """Start point, chord and arc lengths of (two-lap) segment g, as Path._build_segments has them."""
        g = ca.fmin(ca.fmax(g, 0), self.total - 1)
        second = g >= self.m
        local = ca.if_else(second, g - self.m, g)
        ax, ay = self.point(local)
        bx, by = self.point(local + 1)
        dx, dy = bx - ax, by - ay
        l2 = dx * dx + dy * dy
        il2 = ca.if_else(l2 > 0, 1 / l2, 0)
        s_start = self.station(local)
        dS = self.station(local + 1) - s_start
        s0 = ca.if_else(second, s_start + self.L, s_start)
        return {"ax": ax, "ay": ay, "dx": dx, "dy": dy, "l2": l2, "il2": il2, "s0": s0, "dS": dS}

    def s0(self, g):
        second = g >= self.m
        return ca.if_else(second, self.station(g - self.m) + self.L, self.station(g))

    def last_segment_starting_by(self, s, first_lap_only=False):
        """bisect_right(s0, s) - 1 over the segment starts (clamped to >= 0), exactly: a guess from
        s / ds corrected by comparing with the very station values."""
        upper = self.m if first_lap_only else self.total
        guess = ca.if_else(ca.logic_and(self.closed > 0, s >= self.L),
                           self.m + ca.floor((s - self.L) / self.ds), ca.floor(s / self.ds))
        g = ca.fmin(ca.fmax(guess, 0), upper - 1)
        # a rounded quotient is off by at most one station
        g = ca.if_else(ca.logic_and(g > 0, self.s0(g) > s), g - 1, g)
        g = ca.if_else(ca.logic_and(g + 1 <= upper - 1, self.s0(g + 1) <= s), g + 1, g)
        return g

    def wrap(self, s):
        """Path._wrap: (local arc length, lap offset)."""
        off = ca.floor(s / self.L) * self.L
        loc = s - off
        loc_hi = loc >= self.L
        loc_lo = loc < 0
        loc_c = ca.if_else(loc_hi, loc - self.L, ca.if_else(loc_lo, loc + self.L, loc))
        off_c = ca.if_else(loc_hi, off + self.L, ca.if_else(loc_lo, off - self.L, off))
        closed = self.closed > 0
        return ca.if_else(closed, loc_c, ca.fmin(ca.fmax(s, 0), self.L)), ca.if_else(closed, off_c, 0)

    def xy_at(self, s):
        """Path._xy: the point at arc length s (linear between the stations)."""
        loc, _ = self.wrap(s)
        # bisect_right(S, loc) - 1 over the stations 0 .. n - 1 + closed, clamped to [0, len(S) - 2]
        last = self.n - 2 + self.closed
        i = ca.fmin(ca.fmax(ca.floor(loc / self.ds), 0), last)
        i = ca.if_else(ca.logic_and(i > 0, self.station(i) > loc), i - 1, i)  # as above
        i = ca.if_else(ca.logic_and(i + 1 <= last, self.station(i + 1) <= loc), i + 1, i)
        S0, S1 = self.station(i), self.station(i + 1)
        u = (loc - S0) / (S1 - S0)
        x0, y0 = self.point(i)
        x1, y1 = self.point(i + 1)
        return x0 + u * (x1 - x0), y0 + u * (y1 - y0)


def _pick(vector, index):
    """vector[index] for a 1 x W window row and a symbolic index in [0, W)."""
    return vector[index]


def _menger(ax, ay, bx, by, cx, cy):
    """Menger curvature of three points (paths.geometry._menger), 0 for coincident or collinear ones."""
    abx, aby = bx - ax, by - ay
    acx, acy = cx - ax, cy - ay
    bcx, bcy = cx - bx, cy - by
    denom = ca.hypot(abx, aby) * ca.hypot(bcx, bcy) * ca.hypot(acx, acy)
    cross = abx * acy - aby * acx
    kappa = 2.0 * ca.fabs(cross) / ca.if_else(denom == 0, 1, denom)
    scale = ca.fmax(ca.fabs(abx * acy), ca.fabs(aby * acx))
    return ca.if_else(ca.logic_or(denom == 0, ca.fabs(cross) <= _COLLINEAR * scale), 0, kappa)


def _root(seg, px, py, L2, u_min, larger):
    """Path._root: the root u in [u_min, 1] of |a + u d - p|^2 = L2; (u, found), through one sub-Function."""
    u, found = _root_function()(seg["ax"], seg["ay"], seg["dx"], seg["dy"], seg["l2"], px, py, L2, u_min,
                                ca.if_else(larger, 1, 0) if isinstance(larger, ca.MX) else float(bool(larger)))
    return u, found


@functools.lru_cache(maxsize=None)
def _root_function() -> ca.Function:
    names = ["ax", "ay", "dx", "dy", "l2", "px", "py", "L2", "u_min", "larger"]
    args = [ca.MX.sym(n) for n in names]
    seg = dict(zip(names[:5], args[:5]))
    u, found = _root_expression(seg, *args[5:9], args[9] > 0)
    return ca.Function("path_root", args, [u, found], names, ["u", "found"])


def _root_expression(seg, px, py, L2, u_min, larger):
    wx, wy = seg["ax"] - px, seg["ay"] - py
    B = wx * seg["dx"] + wy * seg["dy"]
    C = wx * wx + wy * wy - L2
    disc = ca.fmax(B * B - seg["l2"] * C, 0)  # tangency lost to round-off
    sq = ca.sqrt(disc)
    q = -(B + ca.if_else(B >= 0, sq, -sq))
    l2_safe = ca.if_else(seg["l2"] == 0, 1, seg["l2"])
    r1 = q / l2_safe
    r2 = ca.if_else(q != 0, C / ca.if_else(q == 0, 1, q), r1)
    small, large = ca.fmin(r1, r2), ca.fmax(r1, r2)

    def inside(u):
        return ca.logic_and(u >= u_min - _ROOT_TOL, u <= 1.0 + _ROOT_TOL)

    clamp = lambda u: ca.fmin(ca.fmax(u, u_min), 1.0)  # noqa: E731
    nonzero = seg["l2"] != 0
    large_ok = ca.logic_and(nonzero, inside(large))
    small_ok = ca.logic_and(nonzero, inside(small))
    # larger: the larger root only; otherwise the smaller one first
    use_small = ca.logic_and(ca.logic_not(larger), small_ok)
    u = ca.if_else(use_small, clamp(small), clamp(large))
    return u, ca.logic_or(use_small, large_ok)


def _at_segment(table, seg, u, off):
    """Path._at_segment: the point at u of a segment and its (unwrapped, open: clamped) arc length."""
    s_t = seg["s0"] + u * seg["dS"] + off
    s_t = ca.if_else(table.closed > 0, s_t, ca.fmin(s_t, table.L))
    return seg["ax"] + u * seg["dx"], seg["ay"] + u * seg["dy"], s_t


def _window(table, g_first, W):
    """The segment arrays of segments g_first .. g_first + W - 1 as 1 x W rows, and those indices."""
    offsets = ca.DM(list(range(W))).T
    return table.segment(g_first + offsets), g_first + offsets, offsets


def _window_segment(rows, k):
    """One segment of a window, by its (clamped) index in the window: read from the gathered rows,
    not from the table again."""
    if isinstance(k, int):
        return {name: row[k] for name, row in rows.items()}
    return {name: _pick(row, k) for name, row in rows.items()}


def _project(table, px, py, s_prev, back, ahead, W):
    """Path.project with s_prev (the windowed search): s_proj, distance, signed cross-track, segment, fitted."""
    L, closed = table.L, table.closed > 0
    # the window [lo, hi] in arc length, lo on the first lap, off its lap offset
    s_lo = s_prev - back
    s_hi = ca.fmin(s_prev + ahead, s_lo + L)
    lo_c, off_c = table.wrap(s_lo)
    sp_open = ca.fmin(ca.fmax(s_prev, 0), L)
    lo = ca.if_else(closed, lo_c, ca.fmax(sp_open - back, 0))
    off = ca.if_else(closed, off_c, 0)
    hi = ca.if_else(closed, s_hi - off_c, ca.fmin(sp_open + ahead, L))
    j_lo = table.last_segment_starting_by(lo, first_lap_only=True)
    j_hi = ca.fmax(table.last_segment_starting_by(hi), j_lo)
    seg, g, w = _window(table, j_lo, W)
    fitted = j_hi - j_lo <= W - 1
    in_window = g <= j_hi
    wx, wy = px - seg["ax"], py - seg["ay"]
    u = ca.fmin(ca.fmax((wx * seg["dx"] + wy * seg["dy"]) * seg["il2"], 0.0), 1.0)
    first, last = _window_segment(seg, 0), _window_segment(seg, ca.fmin(j_hi - j_lo, W - 1))
    u_lo = (lo - first["s0"]) / first["dS"]
    u_hi = (hi - last["s0"]) / last["dS"]
    u = ca.if_else(ca.logic_and(w == 0, u < u_lo), u_lo, u)  # the end segments restricted to [lo, hi]
    u = ca.if_else(ca.logic_and(w == j_hi - j_lo, u > u_hi), u_hi, u)
    ex, ey = wx - u * seg["dx"], wy - u * seg["dy"]
    d2 = ca.if_else(in_window, ex * ex + ey * ey, ca.inf)
    d2_min = ca.mmin(d2)
    k = ca.mmin(ca.if_else(d2 == d2_min, w, W))  # the first minimum (numpy argmin)
    # a tie (within rounding) with a point of a later leg goes to that leg (Path.project)
    d_tie = ca.sqrt(d2_min) * (1 + _TIE_REL) + _TIE_REL * table.ds
    k_far = ca.mmax(ca.if_else(ca.logic_and(in_window, d2 <= d_tie * d_tie), w, -1))
    s_w = seg["s0"] + u * seg["dS"]
    later = ca.logic_and(k_far != k, _pick(s_w, k_far) - _pick(s_w, k) > 2 * table.ds)
    k = ca.if_else(later, k_far, k)
    s_proj = _pick(s_w, k) + off
    dist = ca.sqrt(_pick(d2, k))
    cross = _pick(seg["dx"], k) * _pick(wy, k) - _pick(seg["dy"], k) * _pick(wx, k)
    signed = ca.if_else(ca.logic_or(dist == 0, cross == 0), 0, ca.sign(cross) * dist)
    return s_proj, dist, signed, j_lo + k, fitted


def _curvature_ahead(table, s):
    """Path.curvature_ahead(s) with the default spacing h = max(ds, 0.5)."""
    h = ca.fmax(table.ds, 0.5)
    open_ = table.closed <= 0
    h = ca.if_else(ca.logic_and(open_, 2.0 * h > table.L), 0.5 * table.L, h)
    s = ca.if_else(open_, ca.fmin(ca.fmax(s, 0.0), table.L - 2.0 * h), s)
    ax, ay = table.xy_at(s)
    bx, by = table.xy_at(s + h)
    cx, cy = table.xy_at(s + 2.0 * h)
    return _menger(ax, ay, bx, by, cx, cy)


def _lookahead_point(table, px, py, s_proj, L_d, W):
    """Path.lookahead_point: (x_t, y_t, s_target, fitted)."""
    L, ds, closed = table.L, table.ds, table.closed > 0
    L2 = L_d * L_d
    lo, off = table.wrap(s_proj)
    s_proj = ca.if_else(closed, s_proj, lo)
    qx, qy = table.xy_at(lo)
    f0 = (qx - px) ** 2 + (qy - py) ** 2 - L2
    j_lo = table.last_segment_starting_by(lo, first_lap_only=True)
    j_max = ca.fmin(ca.if_else(closed, j_lo + table.m, table.m - 1), table.total - 1)
    seg, g, w = _window(table, j_lo, W)
    first = _window_segment(seg, 0)
    u_lo = (lo - first["s0"]) / first["dS"]
    ulo = ca.if_else(w == 0, u_lo, 0.0)
    wx, wy = seg["ax"] - px, seg["ay"] - py
    B = wx * seg["dx"] + wy * seg["dy"]

    def horizon(s):
        return ca.fmin(ca.fmax(table.last_segment_starting_by(s), j_lo), j_max)

    def fallback(s_t):
        x, y = table.xy_at(s_t)
        return x, y, s_t

    def choose(cond, a, b):
        return tuple(ca.if_else(cond, x, y) for x, y in zip(a, b))

    # inside the circle: the LAST exit within lo + 3 L_d + 2 ds
    j_hor = horizon(lo + 3.0 * L_d + 2.0 * ds)
    disc = B * B - seg["l2"] * (wx * wx + wy * wy - L2)
    ok = disc >= 0.0
    u_exit = (-B + ca.sqrt(ca.if_else(ok, disc, 0.0))) * seg["il2"]
    valid = ca.logic_and(ca.logic_and(g <= j_hor, ok), ca.logic_and(u_exit >= ulo, u_exit <= 1.0))
    k_exit = ca.mmax(ca.if_else(valid, w, -1))
    exit_seg = _window_segment(seg, ca.fmax(k_exit, 0))
    u_e, found_e = _root(exit_seg, px, py, L2, _pick(ulo, ca.fmax(k_exit, 0)), True)
    found_e = ca.logic_and(k_exit >= 0, found_e)
    # else the first segment whose end point is outside the circle (Path._first_outside, up to j_max)
    bx, by = seg["ax"] + seg["dx"], seg["ay"] + seg["dy"]
    ebx, eby = bx - px, by - py
    outside = ca.logic_and(g <= j_max, ebx * ebx + eby * eby >= L2)
    k_out = ca.mmin(ca.if_else(outside, w, W))
    out_seg = _window_segment(seg, ca.fmin(k_out, W - 1))
    u_o, found_o = _root(out_seg, px, py, L2, ca.if_else(k_out == 0, u_lo, 0.0), True)
    found_o = ca.logic_and(k_out < W, found_o)
    end_point = (*table.point(table.n - 1), L)
    inside_result = choose(found_e, _at_segment(table, exit_seg, u_e, off),
                           choose(found_o, _at_segment(table, out_seg, u_o, off),
                                  choose(closed, fallback(s_proj + L_d), end_point)))
    # the exit search must see its whole horizon; the search for an end point outside only matters without an exit
    inside_fitted = ca.logic_and(j_hor - j_lo <= W - 1,
                                 ca.logic_or(found_e, ca.logic_or(k_out < W, j_max - j_lo <= W - 1)))
    # outside the circle: the FIRST entry within lo + min(2 L_d + 5 ds, length)
    j_hi2 = horizon(lo + ca.fmin(2.0 * L_d + 5.0 * ds, L))
    C = wx * wx + wy * wy - L2
    disc2 = B * B - seg["l2"] * C
    ok2 = disc2 >= 0.0
    sq = ca.sqrt(ca.if_else(ok2, disc2, 0.0))
    u1, u2 = (-B - sq) * seg["il2"], (-B + sq) * seg["il2"]
    v1 = ca.logic_and(ca.logic_and(ok2, g <= j_hi2), ca.logic_and(u1 >= ulo, u1 <= 1.0))
    v2 = ca.logic_and(ca.logic_and(ok2, g <= j_hi2), ca.logic_and(u2 >= ulo, u2 <= 1.0))
    k_hit = ca.mmin(ca.if_else(ca.logic_or(v1, v2), w, W))
    k_hit_c = ca.fmin(k_hit, W - 1)
    hit_seg = _window_segment(seg, k_hit_c)
    u_h, found_h = _root(hit_seg, px, py, L2, _pick(ulo, k_hit_c), ca.logic_not(_pick(v1, k_hit_c)))
    found_h = ca.logic_and(k_hit < W, found_h)
    s_t = s_proj + L_d
    s_t = ca.if_else(closed, s_t, ca.fmin(s_t, L))
    outside_result = choose(found_h, _at_segment(table, hit_seg, u_h, off), fallback(s_t))
    outside_fitted = j_hi2 - j_lo <= W - 1
    x_t, y_t, s_target = choose(f0 < 0.0, inside_result, outside_result)
    return x_t, y_t, s_target, ca.if_else(f0 < 0.0, inside_fitted, outside_fitted)


def path_search_function(n_max: int = 2000, window_segments: int = 256, lookahead_segments: int = 256,
                         lookahead_mode: str = "dynamic", reading: str = "product") -> ca.Function:
    """``path_search``: the VRS follower's path geometry for one control period on a waypoint table.

    Per call, as the simulator's follower (:func:`vrs_symbolic.sim.vrs.simulate_vrs`) does it:
    the projection of the VRS position with monotone progress from ``s_prev``
    (:meth:`Path.project`), the Menger curvature ahead of it (:meth:`Path.curvature_ahead`),
    the look-ahead distance eq (5) (``lookahead_function(lookahead_mode, reading)``), the
    look-ahead point (:meth:`Path.lookahead_point`) and the path length left
    (:meth:`Path.remaining`).

    Parameters
    ----------
    n_max : int, default 2000
        Points the table holds (``path_xy`` has ``2 n_max`` entries; ``path_info`` says how
        many are used, at least 2, 3 for a closed path).
    window_segments : int, default 256
        Segments the projection searches: at least ``(window_back + window_ahead) / ds + 2``
        (``status[0]`` is 0 otherwise).
    lookahead_segments : int, default 256
        Segments the look-ahead searches: at least ``(3 L_d + 2 ds) / ds + 2`` (``status[1]``).
    lookahead_mode, reading : str
        Eq (5)'s variant, as :func:`~vrs_symbolic.symbolic.pursuit.lookahead_function`.

    Returns
    -------
    casadi.Function
        Inputs ``p[2]`` (VRS position, m), ``v_F`` (m/s), ``s_prev`` (previous projection, m,
        unwrapped on closed paths), ``path_xy[2 n_max]``, ``path_info[4]`` (:data:`PATH_INFO`),
        ``window[2]`` (:data:`PATH_WINDOW`), ``pursuit`` (PursuitGains). Outputs
        ``projection[4]`` (:data:`PATH_PROJECTION`), ``kappa`` (1/m), ``L_d`` (m),
        ``target[2]`` (m), ``s_target`` (m), ``s_remaining`` (m, +inf on a closed path) and
        ``status[2]`` (:data:`PATH_STATUS`).
    """
    n_max = integer(n_max, where="n_max", minimum=3)
    W1 = integer(window_segments, where="window_segments", minimum=2)
    W2 = integer(lookahead_segments, where="lookahead_segments", minimum=2)
    look = lookahead_function(lookahead_mode, reading)
    p, v_F, s_prev = ca.MX.sym("p", 2), ca.MX.sym("v_F"), ca.MX.sym("s_prev")
    xy, info = ca.MX.sym("path_xy", 2 * n_max), ca.MX.sym("path_info", len(PATH_INFO))
    window, pursuit = ca.MX.sym("window", len(PATH_WINDOW)), ca.MX.sym("pursuit", PursuitGains.size())
    table = _Table(xy, info, n_max)
    s_proj, dist, cross, segment, fitted = _project(table, p[0], p[1], s_prev, window[0], window[1], W1)
    kappa = _curvature_ahead(table, s_proj)
    L_d = look(v_F, kappa, pursuit)
    x_t, y_t, s_target, look_fitted = _lookahead_point(table, p[0], p[1], s_proj, L_d, W2)
    s_remaining = ca.if_else(table.closed > 0, ca.inf, ca.fmax(table.L - s_proj, 0.0))
    return ca.Function(
        "path_search",
        [p, v_F, s_prev, xy, info, window, pursuit],
        [ca.vertcat(s_proj, dist, cross, segment), kappa, L_d, ca.vertcat(x_t, y_t), s_target, s_remaining,
         ca.vertcat(fitted, look_fitted)],
        ["p", "v_F", "s_prev", "path_xy", "path_info", "window", "pursuit"],
        ["projection", "kappa", "L_d", "target", "s_target", "s_remaining", "status"],
    )
