"""The path follower's searches on a :class:`~vrs_symbolic.paths.geometry.Path`: the projection with
monotone progress and the pure-pursuit look-ahead point (``Path.project`` and
``Path.lookahead_point`` are these functions, with the path as ``self``; this module does not
import the class).
"""

from __future__ import annotations

import bisect
import math
from typing import Any

import numpy as np

from vrs_symbolic.paths._checks import check_nonnegative, check_point, check_positive, check_real

__all__ = ["lookahead_point", "project"]


def project(
    self,
    p: Any,
    s_prev: Any = None,
    *,
    window_back: float = 2.0,
    window_ahead: float | None = None,
) -> tuple[float, float, float]:
    """Projection of ``p`` onto the path, with monotone progress.

    Parameters
    ----------
    p : array_like, shape (2,)
        The point (e.g. the VRS position).
    s_prev : float, optional
        Previous projection. ``None``: global search over all segments (once, at the
        start). Otherwise only the arc-length window
        ``[s_prev - window_back, s_prev + window_ahead]`` is searched, so the result
        never drops below ``s_prev - window_back`` and cannot jump to another branch
        of a self-crossing path (e.g. at the centre of a figure eight) that is farther
        away in arc length. On closed paths ``s_prev`` and the result are unwrapped.
    window_back : float, default 2.0
        How far the projection may move back (>= 0, metres).
    window_ahead : float, optional
        How far it may move ahead (> 0), default ``max(10, 40 ds)``. A window longer
        than one lap of a closed path is cut to one lap.

    Returns
    -------
    s_proj : float
        Arc length of the nearest point in the window (in ``[0, length)`` for the
        global search of a closed path, unwrapped otherwise).
    distance : float
        Euclidean distance from ``p`` to that point (>= 0).
    cross_track : float
        Signed distance, ``+distance`` when ``p`` is left of the path direction and
        ``-distance`` when right; 0 when ``p`` is on the path or on the straight
        extension of an end segment of an open path (neither left nor right).
    """
    px, py = check_point(p)
    if s_prev is None:
        j_lo, j_hi, off = 0, self._m - 1, 0.0
        lo = hi = None
    else:
        sp = check_real(s_prev, "s_prev")
        back = check_nonnegative(window_back, "window_back")
        ahead = max(10.0, 40.0 * self._ds) if window_ahead is None else check_positive(window_ahead, "window_ahead")
        L = self._length
        if self._closed:
            s_lo = sp - back
            s_hi = min(sp + ahead, s_lo + L)  # at most one lap
            lo, off = self._wrap(s_lo)
            hi = s_hi - off
        else:
            sp = min(max(sp, 0.0), L)
            lo = max(sp - back, 0.0)
            hi = min(sp + ahead, L)
            off = 0.0
        j_lo = self._seg_index(lo)
        j_hi = bisect.bisect_right(self._s0_list, hi) - 1
        if j_hi < j_lo:
            j_hi = j_lo
    sl = slice(j_lo, j_hi + 1)
    ax, ay, dx, dy = self._ax[sl], self._ay[sl], self._dx[sl], self._dy[sl]
    wx = px - ax
    wy = py - ay
    u = (wx * dx + wy * dy) * self._il2[sl]
    np.maximum(u, 0.0, out=u)
    np.minimum(u, 1.0, out=u)
    if lo is not None:
        # restrict the end segments of the window to [lo, hi] in arc length
        s0, dS = self._s0_list, self._dS
        u_lo = (lo - s0[j_lo]) / dS[j_lo]
        if u[0] < u_lo:
            u[0] = u_lo
        u_hi = (hi - s0[j_hi]) / dS[j_hi]
        if u[-1] > u_hi:
            u[-1] = u_hi
    ex = wx - u * dx
    ey = wy - u * dy
    d2 = ex * ex + ey * ey
    k = int(d2.argmin())
    if lo is not None:
        # A tie (within rounding) with a point of a later leg goes to that leg: where two
        # legs of the path coincide (a zero-radius hairpin, out and back on one line) the
        # first leg would otherwise hold the projection, and the VRS circle at the tip.
        d_tie = math.sqrt(float(d2[k])) * (1 + 1e-9) + 1e-9 * self._ds
        k_far = int(np.flatnonzero(d2 <= d_tie * d_tie)[-1])
        s_of = lambda i: self._s0_list[j_lo + i] + float(u[i]) * float(self._dS[j_lo + i])  # noqa: E731
        if k_far != k and s_of(k_far) - s_of(k) > 2 * self._ds:
            k = k_far
    j = j_lo + k
    s_proj = self._s0_list[j] + float(u[k]) * float(self._dS[j]) + off
    if lo is None and self._closed and s_proj >= self._length:
        s_proj -= self._length
    dist = math.sqrt(float(d2[k]))
    cross = float(dx[k]) * float(wy[k]) - float(dy[k]) * float(wx[k])
    signed = 0.0 if (dist == 0.0 or cross == 0.0) else math.copysign(dist, cross)
    return s_proj, dist, signed

def lookahead_point(self, p: Any, s_proj: Any, L_d: Any) -> tuple[np.ndarray, float]:
    """Pure-pursuit look-ahead point.

    Parameters
    ----------
    p : array_like, shape (2,)
        Vehicle position.
    s_proj : float
        Its projection (e.g. from :meth:`project`); unwrapped on closed paths.
    L_d : float
        Look-ahead distance (> 0, metres).

    Returns
    -------
    point : ndarray, shape (2,)
        A point of the path with arc length ``>= s_proj`` at Euclidean distance
        ``L_d`` from ``p`` (see Notes for which one), interpolated inside its segment (the root in ``[0, 1]`` of
        ``|a + u (b - a) - p| = L_d``).
    s_target : float
        Its arc length (unwrapped on closed paths).

    Notes
    -----
    * If the path point at ``s_proj`` is within ``L_d`` of ``p`` (the usual case), the
      last exit from the circle of radius ``L_d`` within ``s_proj + 3 L_d + 2 ds`` is
      returned (at a sharp corner a short circle can leave, re-enter and leave again;
      the last exit lies on the outgoing leg); without one there, the first exit is
      searched over the rest of the path (one lap on closed paths). If an open path ends inside the circle, the
      intersection would lie beyond the end: the end point is returned
      (``s_target = length``).
    * If ``p`` is farther than ``L_d`` from the point at ``s_proj``, the first entry
      into the circle within the horizon ``[s_proj, s_proj + 2 L_d + 5 ds]`` (rounded
      up to whole segments, at most one lap) is returned; if there is none (``p`` too
      far from the path), the documented fallback is the path point at
      ``s_proj + L_d`` (clamped to ``length`` on open paths), which is then not at
      distance ``L_d`` from ``p``.
    """
    L_d = check_positive(L_d, "L_d")
    px, py = check_point(p)
    s_proj = check_real(s_proj, "s_proj")
    L2 = L_d * L_d
    lo, off = self._wrap(s_proj)
    if not self._closed:
        s_proj = lo
    qx, qy = self._xy_local(lo)
    f0 = (qx - px) ** 2 + (qy - py) ** 2 - L2
    j_lo = self._seg_index(lo)
    j_max = j_lo + self._m if self._closed else self._m - 1
    j_max = min(j_max, len(self._s0_list) - 1)
    u_lo = (lo - self._s0_list[j_lo]) / float(self._dS[j_lo])

    if f0 < 0.0:
        # inside the circle: take the LAST exit within a local horizon of arc length. With
        # a short L_d at a sharp corner the circle can cross the incoming leg, re-enter and
        # leave again on the outgoing leg; the first exit would then lie behind the corner
        # and steer the VRS away from the path (seen on exp1 with eq (5)).
        hor = lo + 3.0 * L_d + 2.0 * self._ds
        j_hor = min(max(bisect.bisect_right(self._s0_list, hor) - 1, j_lo), j_max)
        sl = slice(j_lo, j_hor + 1)
        wx = self._ax[sl] - px
        wy = self._ay[sl] - py
        B = wx * self._dx[sl] + wy * self._dy[sl]
        disc = B * B - self._l2[sl] * (wx * wx + wy * wy - L2)
        ok = disc >= 0.0
        u_exit = (-B + np.sqrt(np.where(ok, disc, 0.0))) * self._il2[sl]
        ulo = np.zeros_like(u_exit)
        ulo[0] = u_lo
        valid = ok & (u_exit >= ulo) & (u_exit <= 1.0)
        if valid.any():
            k = len(valid) - 1 - int(valid[::-1].argmax())
            u = self._root(px, py, L2, j_lo + k, ulo[k], larger=True)
            if u is not None:
                return self._at_segment(j_lo + k, u, off)
        # otherwise the first segment whose end point is outside holds the exit
        hi1 = lo + 1.5 * L_d + 2.0 * self._ds
        j_hi1 = min(max(bisect.bisect_right(self._s0_list, hi1) - 1, j_lo), j_max)
        j = self._first_outside(px, py, L2, j_lo, j_hi1)
        if j is None and j_hi1 < j_max:
            j = self._first_outside(px, py, L2, j_hi1 + 1, j_max)
        if j is not None:
            u = self._root(px, py, L2, j, u_lo if j == j_lo else 0.0, larger=True)
            if u is not None:
                return self._at_segment(j, u, off)
        if not self._closed:
            return self._points[-1].copy(), self._length
        return self._fallback(s_proj + L_d)

    # outside the circle (p farther than L_d from the point at s_proj)
    hi2 = lo + min(2.0 * L_d + 5.0 * self._ds, self._length)
    j_hi2 = min(max(bisect.bisect_right(self._s0_list, hi2) - 1, j_lo), j_max)
    sl = slice(j_lo, j_hi2 + 1)
    wx = self._ax[sl] - px
    wy = self._ay[sl] - py
    dx, dy, l2 = self._dx[sl], self._dy[sl], self._l2[sl]
    B = wx * dx + wy * dy
    C = wx * wx + wy * wy - L2
    disc = B * B - l2 * C
    ok = disc >= 0.0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    il2 = self._il2[sl]
    u1 = (-B - sq) * il2
    u2 = (-B + sq) * il2
    ulo = np.zeros_like(u1)
    ulo[0] = u_lo
    v1 = ok & (u1 >= ulo) & (u1 <= 1.0)
    v2 = ok & (u2 >= ulo) & (u2 <= 1.0)
    hit = v1 | v2
    k = int(hit.argmax())
    if hit[k]:
        j = j_lo + k
        u = self._root(px, py, L2, j, ulo[k], larger=not bool(v1[k]))
        if u is not None:
            return self._at_segment(j, u, off)
    s_t = s_proj + L_d
    if not self._closed:
        s_t = min(s_t, self._length)
    return self._fallback(s_t)

def _first_outside(self, px: float, py: float, L2: float, ja: int, jb: int) -> int | None:
    """First segment in ``[ja, jb]`` whose end point is at distance >= sqrt(L2) from p."""
    ex = self._bx[ja : jb + 1] - px
    ey = self._by[ja : jb + 1] - py
    hit = ex * ex + ey * ey >= L2
    k = int(hit.argmax())
    return ja + k if hit[k] else None

def _root(self, px: float, py: float, L2: float, j: int, u_min: float, larger: bool) -> float | None:
    """Root u in [u_min, 1] of |a_j + u d_j - p|^2 = L2 (numerically stable form)."""
    ax, ay = float(self._ax[j]), float(self._ay[j])
    dx, dy = float(self._dx[j]), float(self._dy[j])
    l2 = float(self._l2[j])
    if l2 == 0.0:
        return None
    wx, wy = ax - px, ay - py
    B = wx * dx + wy * dy
    C = wx * wx + wy * wy - L2
    disc = B * B - l2 * C
    if disc < 0.0:
        disc = 0.0  # tangency lost to round-off
    sq = math.sqrt(disc)
    q = -(B + math.copysign(sq, B))
    r1 = q / l2
    r2 = C / q if q != 0.0 else r1
    small, large = (r1, r2) if r1 <= r2 else (r2, r1)
    tol = 1e-12
    if larger:
        cand = [large]
    else:
        cand = [small, large]
    for u in cand:
        if u_min - tol <= u <= 1.0 + tol:
            return min(max(u, u_min), 1.0)
    return None

def _at_segment(self, j: int, u: float, off: float) -> tuple[np.ndarray, float]:
    x = float(self._ax[j]) + u * float(self._dx[j])
    y = float(self._ay[j]) + u * float(self._dy[j])
    s_t = self._s0_list[j] + u * float(self._dS[j]) + off
    if not self._closed:
        s_t = min(s_t, self._length)
    return np.array([x, y]), s_t

def _fallback(self, s_t: float) -> tuple[np.ndarray, float]:
    x, y = self._xy(s_t)
    return np.array([x, y]), s_t
