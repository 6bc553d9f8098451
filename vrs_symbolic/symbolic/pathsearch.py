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
  ``lookahead_segments`` segments from the projection. Each search is one serial loop of a
  scalar index Function over the window, a gather of the window's points by index, one serial
  loop of a scalar per-segment body and a few reductions: no data-dependent loop, no
  allocation, the work size fixed at build time. The index arithmetic (stations, segment
  starts, interpolation) is in scalar sub-Functions called where needed, so the generated C
  holds each once (``vrs codegen`` on a Cortex-M4F: see bench/bench_onboard.py);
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


class _Geometry:
    """Arc lengths and table indices of Path._build_segments from ``path_info`` alone (no table access).

    Written once for symbols of any kind: the per-segment and per-point work below is a scalar
    SX Function of these, called (or mapped over a window) by the MX graph, which alone reads
    the table. Keeping the table out of the sub-Functions keeps their work small: a sub-Function
    given the table would make CasADi reserve work for a copy of it (2 n_max reals).
    """

    def __init__(self, info, n_max):
        self.n_max = n_max
        self.n, self.ds, self.L, self.closed = info[0], info[1], info[2], info[3]
        self.m = self.n - 1 + self.closed  # segments per lap
        # closed paths: two laps of segments (Path stores its arrays twice), open: one
        self.total = self.m * (1 + self.closed)

    def station(self, k):
        """Arc length of station k = 0 .. n (open: the last point at length; closed: k = n closes)."""
        return ca.if_else(k >= self.n - 1 + self.closed, self.L, k * self.ds)

    def point_index(self, k):
        """Index in path_xy of the x of table point k (k = n wraps to 0), clamped to the table."""
        k = ca.if_else(k >= self.n, k - self.n, k)
        return 2 * ca.fmin(ca.fmax(k, 0), self.n_max - 1)

    def segment(self, g):
        """Indices of the end points, start and arc length of (two-lap) segment g, as Path._build_segments has them."""
        g = ca.fmin(ca.fmax(g, 0), self.total - 1)
        second = g >= self.m
        local = ca.if_else(second, g - self.m, g)
        s_start = self.station(local)
        dS = self.station(local + 1) - s_start
        s0 = ca.if_else(second, s_start + self.L, s_start)
        return self.point_index(local), self.point_index(local + 1), s0, dS

    def s0(self, g):
        second = g >= self.m
        return ca.if_else(second, self.station(g - self.m) + self.L, self.station(g))

    def last_segment_starting_by(self, s, first_lap_only=False):
        """bisect_right(s0, s) - 1 over the segment starts (clamped to >= 0), exactly: a guess from
        s / ds corrected by comparing with the very station values. ``first_lap_only``: a bool, or a
        0/1 symbol."""
        if isinstance(first_lap_only, bool):
            upper = self.m if first_lap_only else self.total
        else:
            upper = ca.if_else(first_lap_only > 0, self.m, self.total)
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

    def xy_index(self, s):
        """Path._xy's interpolation at arc length s: indices of the two table points and the fraction u."""
        loc, _ = self.wrap(s)
        # bisect_right(S, loc) - 1 over the stations 0 .. n - 1 + closed, clamped to [0, len(S) - 2]
        last = self.n - 2 + self.closed
        i = ca.fmin(ca.fmax(ca.floor(loc / self.ds), 0), last)
        i = ca.if_else(ca.logic_and(i > 0, self.station(i) > loc), i - 1, i)  # as above
        i = ca.if_else(ca.logic_and(i + 1 <= last, self.station(i + 1) <= loc), i + 1, i)
        S0, S1 = self.station(i), self.station(i + 1)
        return self.point_index(i), self.point_index(i + 1), (loc - S0) / (S1 - S0)


def _scalars(*names):
    return [ca.SX.sym(n) for n in names]


@functools.lru_cache(maxsize=None)
def _index_functions(n_max: int) -> dict:
    """The scalar sub-Functions of the search that need path_info only, built once per table size."""
    s, g, first_lap = _scalars("s", "g", "first_lap")
    info = ca.SX.sym("path_info", len(PATH_INFO))
    geo = _Geometry(info, n_max)
    i0, i1, u = geo.xy_index(s)
    ka, kb, s0, dS = geo.segment(g)
    opts = {"never_inline": True}
    return {
        "xy": ca.Function("path_xy_index", [s, info], [i0, i1, u], ["s", "path_info"], ["i0", "i1", "u"], opts),
        "segment": ca.Function("path_segment", [g, info], [ka, kb, s0, dS], ["g", "path_info"],
                               ["ia", "ib", "s0", "dS"], opts),
        "start": ca.Function("path_segment_start", [s, info, first_lap], [geo.last_segment_starting_by(s, first_lap)],
                             ["s", "path_info", "first_lap"], ["g"], opts),
    }


class _Table:
    """The waypoint table: its reads (gathers by index) in the MX graph, the index arithmetic in sub-Functions."""

    def __init__(self, xy, info, n_max):
        self.xy, self.info, self.n_max = xy, info, n_max
        self.geo = _Geometry(info, n_max)
        self.n, self.ds, self.L, self.closed = info[0], info[1], info[2], info[3]
        self.m, self.total = self.geo.m, self.geo.total
        self._f = _index_functions(n_max)

    def last_segment_starting_by(self, s, first_lap_only=False):
        return self._f["start"](s, self.info, 1 if first_lap_only else 0)

    def wrap(self, s):
        return self.geo.wrap(s)

    def point(self, k):
        """(x, y) of table point k (k = n wraps to 0), indices clamped to the table."""
        i = self.geo.point_index(k)
        return self.xy[i], self.xy[i + 1]

    def xy_at(self, s):
        """Path._xy: the point at arc length s (linear between the stations)."""
        i0, i1, u = self._f["xy"](s, self.info)
        x0, y0, x1, y1 = self.xy[i0], self.xy[i0 + 1], self.xy[i1], self.xy[i1 + 1]
        return x0 + u * (x1 - x0), y0 + u * (y1 - y0)

    def xy_at_row(self, s_row):
        """Path._xy at the arc lengths of a 1 x k row: one serial loop of the index Function, one gather."""
        i0, i1, u = _xy_index_row(self.n_max, s_row.size2())(s_row, self.info)
        x0, y0, x1, y1 = self.xy[i0], self.xy[i0 + 1], self.xy[i1], self.xy[i1 + 1]
        return x0 + u * (x1 - x0), y0 + u * (y1 - y0)

    def window(self, g_first, W):
        """Segments g_first .. g_first + W - 1 as 1 x W rows (start point, end point, s0, dS): one serial
        loop over the index Function, then a gather of the points."""
        ia, ib, s0, dS = _segment_window(self.n_max, W)(g_first + ca.DM(list(range(W))).T, self.info)
        return {"ax": self.xy[ia], "ay": self.xy[ia + 1], "bx": self.xy[ib], "by": self.xy[ib + 1],
                "s0": s0, "dS": dS}


@functools.lru_cache(maxsize=None)
def _segment_window(n_max: int, W: int) -> ca.Function:
    return _index_functions(n_max)["segment"].map("path_segment_window", "serial", W, [1], [])


@functools.lru_cache(maxsize=None)
def _xy_index_row(n_max: int, k: int) -> ca.Function:
    return _index_functions(n_max)["xy"].map("path_xy_index_row", "serial", k, [1], [])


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


def _chord(ax, ay, bx, by):
    """Chord, squared length and its inverse (0 for a zero-length segment), as Path._build_segments."""
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    return dx, dy, l2, ca.if_else(l2 > 0, 1 / l2, 0)


def _mapped_body(name, inputs, outputs, W):
    """A per-segment scalar body mapped serially over a window of W segments: inputs[0] is the
    window index w (a constant row), inputs[1:-1] are mapped rows, inputs[-1] the shared scalars."""
    body = ca.Function(name, inputs, outputs, {"never_inline": True})
    return body.map(name + "_window", "serial", W, [len(inputs) - 1], [])


@functools.lru_cache(maxsize=None)
def _project_body(W: int) -> ca.Function:
    """Path.project's per-segment work on a window: squared distance (inf outside), arc length and cross term."""
    w, ax, ay, bx, by, s0, dS = _scalars("w", "ax", "ay", "bx", "by", "s0", "dS")
    shared = ca.SX.sym("shared", 5)
    px, py, u_lo, u_hi, span = (shared[i] for i in range(5))
    dx, dy, _, il2 = _chord(ax, ay, bx, by)
    in_window = w <= span
    wx, wy = px - ax, py - ay
    u = ca.fmin(ca.fmax((wx * dx + wy * dy) * il2, 0.0), 1.0)
    u = ca.if_else(ca.logic_and(w == 0, u < u_lo), u_lo, u)  # the end segments restricted to [lo, hi]
    u = ca.if_else(ca.logic_and(w == span, u > u_hi), u_hi, u)
    ex, ey = wx - u * dx, wy - u * dy
    d2 = ca.if_else(in_window, ex * ex + ey * ey, ca.inf)
    return _mapped_body("path_project_segment", [w, ax, ay, bx, by, s0, dS, shared],
                        [d2, s0 + u * dS, dx * wy - dy * wx, in_window], W)


def _window_offsets(W):
    return ca.DM(list(range(W))).T


@functools.lru_cache(maxsize=None)
def _project_window_function(n_max: int) -> ca.Function:
    """Path.project's window [lo, hi] in arc length (lo on the first lap, off its lap offset)."""
    s_prev, back, ahead = _scalars("s_prev", "window_back", "window_ahead")
    info = ca.SX.sym("path_info", len(PATH_INFO))
    geo = _Geometry(info, n_max)
    L, closed = geo.L, geo.closed > 0
    s_lo = s_prev - back
    s_hi = ca.fmin(s_prev + ahead, s_lo + L)
    lo_c, off_c = geo.wrap(s_lo)
    sp_open = ca.fmin(ca.fmax(s_prev, 0), L)
    lo = ca.if_else(closed, lo_c, ca.fmax(sp_open - back, 0))
    off = ca.if_else(closed, off_c, 0)
    hi = ca.if_else(closed, s_hi - off_c, ca.fmin(sp_open + ahead, L))
    return ca.Function("path_project_window", [s_prev, back, ahead, info], [lo, hi, off],
                       ["s_prev", "window_back", "window_ahead", "path_info"], ["lo", "hi", "off"],
                       {"never_inline": True})


def _project(table, px, py, s_prev, back, ahead, W):
    """Path.project with s_prev (the windowed search): s_proj, distance, signed cross-track, segment, fitted."""
    lo, hi, off = _project_window_function(table.n_max)(s_prev, back, ahead, table.info)
    j_lo = table.last_segment_starting_by(lo, first_lap_only=True)
    j_hi = ca.fmax(table.last_segment_starting_by(hi), j_lo)
    rows = table.window(j_lo, W)
    span = j_hi - j_lo
    fitted = span <= W - 1
    u_lo = (lo - _pick(rows["s0"], 0)) / _pick(rows["dS"], 0)
    last = ca.fmin(span, W - 1)
    u_hi = (hi - _pick(rows["s0"], last)) / _pick(rows["dS"], last)
    w = _window_offsets(W)
    d2, s_w, cross_w, in_window = _project_body(W)(w, rows["ax"], rows["ay"], rows["bx"], rows["by"], rows["s0"],
                                                   rows["dS"], ca.vertcat(px, py, u_lo, u_hi, span))
    d2_min = ca.mmin(d2)
    k = ca.mmin(ca.if_else(d2 == d2_min, w, W))  # the first minimum (numpy argmin)
    # a tie (within rounding) with a point of a later leg goes to that leg (Path.project)
    d_tie = ca.sqrt(d2_min) * (1 + _TIE_REL) + _TIE_REL * table.ds
    k_far = ca.mmax(ca.if_else(ca.logic_and(in_window, d2 <= d_tie * d_tie), w, -1))
    later = ca.logic_and(k_far != k, _pick(s_w, k_far) - _pick(s_w, k) > 2 * table.ds)
    k = ca.if_else(later, k_far, k)
    s_proj = _pick(s_w, k) + off
    dist = ca.sqrt(_pick(d2, k))
    cross = _pick(cross_w, k)
    signed = ca.if_else(ca.logic_or(dist == 0, cross == 0), 0, ca.sign(cross) * dist)
    return s_proj, dist, signed, j_lo + k, fitted


def _curvature_ahead(table, s):
    """Path.curvature_ahead(s) with the default spacing h = max(ds, 0.5)."""
    h = ca.fmax(table.ds, 0.5)
    open_ = table.closed <= 0
    h = ca.if_else(ca.logic_and(open_, 2.0 * h > table.L), 0.5 * table.L, h)
    s = ca.if_else(open_, ca.fmin(ca.fmax(s, 0.0), table.L - 2.0 * h), s)
    x, y = table.xy_at_row(ca.horzcat(s, s + h, s + 2.0 * h))  # the three points in one loop
    return _menger_function()(x[0], y[0], x[1], y[1], x[2], y[2])


@functools.lru_cache(maxsize=None)
def _menger_function() -> ca.Function:
    """:func:`_menger` as a scalar Function (its arithmetic emitted once, in scalar C)."""
    args = _scalars("ax", "ay", "bx", "by", "cx", "cy")
    return ca.Function("path_menger", args, [_menger(*args)], ["ax", "ay", "bx", "by", "cx", "cy"], ["kappa"],
                       {"never_inline": True})


@functools.lru_cache(maxsize=None)
def _lookahead_body(W: int) -> ca.Function:
    """Path.lookahead_point's per-segment work on a window: the keys of the three searches (the last
    exit, the first end point outside, the first entry), whether the entry is the first root, and u_lo."""
    w, ax, ay, bx, by = _scalars("w", "ax", "ay", "bx", "by")
    shared = ca.SX.sym("shared", 7)
    px, py, L2, u_lo, span_hor, span_max, span_hi2 = (shared[i] for i in range(7))
    dx, dy, l2, il2 = _chord(ax, ay, bx, by)
    ulo = ca.if_else(w == 0, u_lo, 0.0)
    wx, wy = ax - px, ay - py
    B = wx * dx + wy * dy
    # inside the circle: the exits (the larger root) within the horizon
    disc = B * B - l2 * (wx * wx + wy * wy - L2)
    ok = disc >= 0.0
    sq = ca.sqrt(ca.if_else(ok, disc, 0.0))
    u_exit = (-B + sq) * il2
    valid = ca.logic_and(ca.logic_and(w <= span_hor, ok), ca.logic_and(u_exit >= ulo, u_exit <= 1.0))
    # else the segments whose end point is outside the circle (Path._first_outside, up to j_max)
    ebx, eby = (ax + dx) - px, (ay + dy) - py
    outside = ca.logic_and(w <= span_max, ebx * ebx + eby * eby >= L2)
    # outside the circle: the entries (either root) within the horizon
    u1, u2 = (-B - sq) * il2, (-B + sq) * il2
    near = ca.logic_and(ok, w <= span_hi2)
    v1 = ca.logic_and(near, ca.logic_and(u1 >= ulo, u1 <= 1.0))
    v2 = ca.logic_and(near, ca.logic_and(u2 >= ulo, u2 <= 1.0))
    return _mapped_body("path_lookahead_segment", [w, ax, ay, bx, by, shared],
                        [ca.if_else(valid, w, -1), ca.if_else(outside, w, W), ca.if_else(ca.logic_or(v1, v2), w, W),
                         v1, ulo], W)


@functools.lru_cache(maxsize=None)
def _target_function() -> ca.Function:
    """Path._root on one segment then Path._at_segment: the point at the root, its arc length, found."""
    names = ["ax", "ay", "bx", "by", "s0", "dS", "px", "py", "L2", "u_min", "larger", "off"]
    args = _scalars(*names)
    info = ca.SX.sym("path_info", len(PATH_INFO))
    ax, ay, bx, by, s0, dS, px, py, L2, u_min, larger, off = args
    dx, dy, l2, _ = _chord(ax, ay, bx, by)
    u, found = _root_expression({"ax": ax, "ay": ay, "dx": dx, "dy": dy, "l2": l2}, px, py, L2, u_min, larger > 0)
    s_t = s0 + u * dS + off
    s_t = ca.if_else(info[3] > 0, s_t, ca.fmin(s_t, info[2]))  # open: clamped to the length
    return ca.Function("path_segment_target", args + [info], [ax + u * dx, ay + u * dy, s_t, found],
                       names + ["path_info"], ["x", "y", "s", "found"], {"never_inline": True})


def _segment_target(table, rows, k, px, py, L2, u_min, larger, off):
    """(x, y, s, found) of the root on window segment k (read from the gathered rows)."""
    picked = [_pick(rows[n], k) for n in ("ax", "ay", "bx", "by", "s0", "dS")]
    return _target_function()(*picked, px, py, L2, u_min, larger, off, table.info)


def _lookahead_window(table, s_proj, L_d):
    """Path.lookahead_point's start lo (first lap), lap offset and s_proj (open: clamped), and the segments of
    its searches: j_lo, j_max (the rest of the path), j_hor (the exit horizon) and j_hi2 (the entry horizon)."""
    L, ds, closed = table.L, table.ds, table.closed > 0
    lo, off = table.wrap(s_proj)
    j_lo = table.last_segment_starting_by(lo, first_lap_only=True)
    j_max = ca.fmin(ca.if_else(closed, j_lo + table.m, table.m - 1), table.total - 1)

    def horizon(s):
        return ca.fmin(ca.fmax(table.last_segment_starting_by(s), j_lo), j_max)

    j_hor = horizon(lo + 3.0 * L_d + 2.0 * ds)  # inside: the LAST exit within lo + 3 L_d + 2 ds
    j_hi2 = horizon(lo + ca.fmin(2.0 * L_d + 5.0 * ds, L))  # outside: the FIRST entry within lo + min(2 L_d + 5 ds, L)
    return lo, off, ca.if_else(closed, s_proj, lo), j_lo, j_max, j_hor, j_hi2


def _lookahead_point(table, px, py, s_proj, L_d, W):
    """Path.lookahead_point: (x_t, y_t, s_target, fitted)."""
    L, closed = table.L, table.closed > 0
    L2 = L_d * L_d
    lo, off, s_proj, j_lo, j_max, j_hor, j_hi2 = _lookahead_window(table, s_proj, L_d)
    qx, qy = table.xy_at(lo)
    f0 = (qx - px) ** 2 + (qy - py) ** 2 - L2
    rows = table.window(j_lo, W)
    u_lo = (lo - _pick(rows["s0"], 0)) / _pick(rows["dS"], 0)

    def fallback(s_t):
        x, y = table.xy_at(s_t)
        return x, y, s_t

    def choose(cond, a, b):
        return tuple(ca.if_else(cond, x, y) for x, y in zip(a, b))

    exit_key, out_key, hit_key, v1, ulo = _lookahead_body(W)(
        _window_offsets(W), rows["ax"], rows["ay"], rows["bx"], rows["by"],
        ca.vertcat(px, py, L2, u_lo, j_hor - j_lo, j_max - j_lo, j_hi2 - j_lo))
    inside = f0 < 0.0
    # inside the circle: the last exit (k_e), else the first segment whose end point is outside (Path._first_outside);
    # outside: the first entry (k_hit), else the point L_d ahead. The exit and the entry are never both needed:
    # one root search on segment k_e (inside) or k_hit (outside), the arithmetic of one search per branch
    k_exit = ca.mmax(exit_key)
    k_e = ca.fmax(k_exit, 0)
    k_hit = ca.mmin(hit_key)
    k_hit_c = ca.fmin(k_hit, W - 1)
    k_first = ca.if_else(inside, k_e, k_hit_c)
    larger = ca.if_else(inside, 1, ca.if_else(_pick(v1, k_hit_c), 0, 1))
    *first_point, found_first = _segment_target(table, rows, k_first, px, py, L2, _pick(ulo, k_first), larger, off)
    found_e = ca.logic_and(k_exit >= 0, found_first)
    k_out = ca.mmin(out_key)
    *out_point, found_o = _segment_target(table, rows, ca.fmin(k_out, W - 1), px, py, L2,
                                          ca.if_else(k_out == 0, u_lo, 0.0), 1, off)
    found_o = ca.logic_and(k_out < W, found_o)
    end_point = (*table.point(table.n - 1), L)
    # the point L_d ahead: inside the circle it is used on a closed path only, where it is s_t (one interpolation)
    s_t = s_proj + L_d
    s_t = ca.if_else(closed, s_t, ca.fmin(s_t, L))
    ahead = fallback(s_t)
    inside_result = choose(found_e, first_point, choose(found_o, out_point, choose(closed, ahead, end_point)))
    # the exit search must see its whole horizon; the search for an end point outside only matters without an exit
    inside_fitted = ca.logic_and(j_hor - j_lo <= W - 1,
                                 ca.logic_or(found_e, ca.logic_or(k_out < W, j_max - j_lo <= W - 1)))
    found_h = ca.logic_and(k_hit < W, found_first)
    outside_result = choose(found_h, first_point, ahead)
    outside_fitted = j_hi2 - j_lo <= W - 1
    x_t, y_t, s_target = choose(inside, inside_result, outside_result)
    return x_t, y_t, s_target, ca.if_else(inside, inside_fitted, outside_fitted)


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
        {"cse": True},  # one node per distinct subexpression: the same arithmetic, emitted once in C
    )
