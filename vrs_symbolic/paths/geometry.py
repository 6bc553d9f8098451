"""Path geometry for the pure-pursuit path follower (numeric, pure numpy).

A :class:`Path` is a planar polyline resampled at a uniform arc-length spacing ``ds``. It
provides what the VRS follower needs at every control step:

* :meth:`Path.project` -- the foot of the perpendicular with *monotone progress*: after the
  first (global) call the search is restricted to a window around the previous arc length,
  so a vehicle crossing the centre of a figure eight keeps the arc length of its own branch,
  and on closed paths the arc length is unwrapped (it keeps growing lap after lap);
* :meth:`Path.lookahead_point` -- the first point ahead on the path at Euclidean distance
  ``L_d`` from the vehicle, interpolated inside its segment (not snapped to a sample);
* :meth:`Path.curvature_ahead` -- the Menger curvature of three path points ahead, the
  ``kappa`` of the dynamic look-ahead distance (eq. (5) of Wei et al. 2024).

Conventions
-----------
* ``s`` is the arc length along the *source* curve (the waypoint polyline, or the densely
  sampled parametric curve): sample ``k`` sits at ``s[k] = k * ds``; the last spacing of an
  open path (and the closing segment of a closed path) may be shorter than ``ds``. Between
  two samples the path is the straight chord, parametrised linearly in ``s``.
* Closed paths do not repeat their first point at the end; ``length`` includes the closing
  segment from the last sample back to the first.
* Every invalid argument raises :class:`PathError` (a :class:`ValueError`) whose message
  names the argument, the offending value and what was expected. NaN and infinity are
  rejected on input and never propagate silently.

Constructors here are the geometric ones, :meth:`~vrs_symbolic.paths.geometry.Path.from_waypoints` and
:meth:`Path.from_parametric`. :meth:`Path.from_csv`, :meth:`Path.save_csv` and
:meth:`Path.from_spec` are thin delegates to ``io`` (waypoint files)
and ``builders`` (the path kinds of the scenario tables).
"""

from __future__ import annotations

import bisect
import math
from typing import Any, Callable, Mapping

import numpy as np

from vrs_symbolic.paths._checks import (
    MAX_COORDINATE_M,
    PathError,
    check_bool,
    check_nonnegative,
    check_point,
    check_positive,
    check_real,
    check_str,
)

__all__ = [
    "PathError",
    "Path",
    "menger_curvature",
    "uniform_stations",
]

# Parametric curves are sampled with max(_PARAM_MIN_SAMPLES, _PARAM_OVERSAMPLE * L / ds)
# points before the arc-length resampling (chord sag ~ kappa (ds/20)^2 / 8, i.e. micrometres
# for ds = 0.25 m and kappa <= 1 1/m); at most _PARAM_MAX_SAMPLES points are used.
_PARAM_MIN_SAMPLES = 2000
_PARAM_OVERSAMPLE = 20
_PARAM_MAX_SAMPLES = 4_000_000
#: most arc-length samples of a path (500 km at ds = 0.25 m): checked before allocating
MAX_PATH_SAMPLES = 2_000_000


def menger_curvature(a: Any, b: Any, c: Any) -> float:
    """Menger curvature of three planar points.

    Parameters
    ----------
    a, b, c : array_like, shape (2,)
        The three points.

    Returns
    -------
    float
        ``kappa = 2 |cross(b - a, c - a)| / (|b - a| |c - b| |c - a|) >= 0``, the inverse
        radius of the circle through the points; ``0.0`` when they are collinear or two of
        them coincide.
    """
    ax, ay = check_point(a, "a")
    bx, by = check_point(b, "b")
    cx, cy = check_point(c, "c")
    return _menger(ax, ay, bx, by, cx, cy)


def _menger(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
    abx, aby = bx - ax, by - ay
    acx, acy = cx - ax, cy - ay
    bcx, bcy = cx - bx, cy - by
    denom = math.hypot(abx, aby) * math.hypot(bcx, bcy) * math.hypot(acx, acy)
    if denom == 0.0:
        return 0.0
    cross = abx * acy - aby * acx
    kappa = 2.0 * abs(cross) / denom
    # cross-product round-off on (numerically) collinear points is not curvature
    scale = max(abs(abx * acy), abs(aby * acx))
    if abs(cross) <= 1e-14 * scale:
        return 0.0
    return kappa


def uniform_stations(length: float, ds: float) -> np.ndarray:
    """Arc lengths ``0, ds, 2 ds, ...`` strictly below ``length``.

    Parameters
    ----------
    length : float
        Length of the curve (> 0, already checked).
    ds : float
        Spacing (> 0, already checked).

    Returns
    -------
    ndarray, shape (k,)
        ``k * ds`` for ``k = 0 .. floor(length / ds)``, without a last station closer than
        ``1e-6 ds`` to ``length`` (it would duplicate the end point of an open path or the
        first sample of a closed one); at least ``[0.0]``. Open paths append ``length``.
    """
    k_max = math.floor(length / ds)
    rem = length - k_max * ds
    if rem < 1e-6 * ds and k_max >= 1:  # the last sample would (numerically) sit on the end point
        k_max -= 1
    return np.arange(k_max + 1, dtype=float) * ds


def path_stations(length: float, ds: float, closed: bool, *, ds_label: str, what: str) -> np.ndarray:
    """The sample stations of a path of ``length``: :func:`uniform_stations`, plus the end
    point when open; a closed path needs at least 3 (else a PathError naming ``ds_label``, the
    argument, and ``what``, the curve)."""
    s = uniform_stations(length, ds)
    if not closed:
        return np.append(s, length)
    if s.size < 3:
        raise PathError(f"{ds_label}: {ds!r} is too large for {what} of length {length:.6g}: "
                        f"expected ds <= length / 3 = {length / 3:.6g}")
    return s


# --------------------------------------------------------------------------------------
# the Path class
# --------------------------------------------------------------------------------------


class Path:
    """Planar path as an arc-length-resampled polyline.

    Build paths with :meth:`from_waypoints`, :meth:`from_parametric`, :meth:`from_csv` or
    :meth:`from_spec` (the last two delegate to ``io`` and
    ``builders``); the constructor takes an already resampled polyline.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Samples of the path (metres). Closed paths do not repeat the first point at the end.
    s : array_like, shape (n,)
        Arc length of each sample, strictly increasing, ``s[0] == 0``.
    length : float
        Total length. Open paths: ``length == s[-1]``. Closed paths: ``length > s[-1]``
        (the closing segment from ``points[-1]`` back to ``points[0]`` has arc length
        ``length - s[-1]``).
    closed : bool, default False
        Whether the path is a loop.
    name : str, default "path"
        Label for reports and plots.
    ds : float, optional
        Nominal sample spacing; default: the largest spacing of ``s``.

    Attributes
    ----------
    points : ndarray, shape (n, 2)
        Read-only samples.
    s : ndarray, shape (n,)
        Read-only cumulative arc length, ``s[0] = 0``.
    length : float
        Total length (closed paths include the closing segment).
    closed : bool
    name : str
    ds : float
        Nominal sample spacing.

    Notes
    -----
    Arc lengths passed to the query methods are clamped to ``[0, length]`` on open paths and
    taken modulo ``length`` on closed paths, where progress is *unwrapped*:
    :meth:`project` with ``s_prev`` returns values that keep growing past ``length``.
    """

    def __init__(
        self,
        points: Any,
        s: Any,
        length: float,
        closed: bool = False,
        name: str = "path",
        ds: float | None = None,
    ) -> None:
        closed = check_bool(closed, "closed")
        name = check_str(name)
        length = check_positive(length, "length")
        try:
            pts = np.array(points, dtype=float)
            sv = np.array(s, dtype=float)
        except (TypeError, ValueError) as exc:
            raise PathError(f"points/s: expected numeric arrays ({exc})") from None
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise PathError(f"points: expected an array of shape (n, 2) with n >= 2, got shape {pts.shape}")
        n = pts.shape[0]
        if sv.shape != (n,):
            raise PathError(f"s: expected shape ({n},) to match points, got {sv.shape}")
        bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
        if bad.size:
            raise PathError(f"points[{bad[0]}] = {pts[bad[0]].tolist()} is not finite")
        bad = np.flatnonzero(~np.isfinite(sv))
        if bad.size:
            raise PathError(f"s[{bad[0]}] = {sv[bad[0]]!r} is not finite")
        if sv[0] != 0.0:
            raise PathError(f"s[0]: expected 0.0, got {sv[0]!r}")
        steps = np.diff(sv)
        bad = np.flatnonzero(steps <= 0.0)
        if bad.size:
            i = bad[0]
            raise PathError(
                f"s: expected strictly increasing values, got s[{i}] = {sv[i]!r} >= s[{i + 1}] = {sv[i + 1]!r}"
            )
        tol = 1e-9 * max(length, 1.0)
        if closed:
            if length <= sv[-1]:
                raise PathError(f"length: a closed path needs length > s[-1] = {sv[-1]!r}, got {length!r}")
            if n < 3:
                raise PathError(f"points: a closed path needs at least 3 samples, got {n}")
        elif abs(length - sv[-1]) > tol:
            raise PathError(f"length: an open path needs length == s[-1] = {sv[-1]!r}, got {length!r}")
        else:
            length = float(sv[-1])
        spacing = np.append(steps, length - sv[-1]) if closed else steps
        ds = float(spacing.max()) if ds is None else check_positive(ds, "ds")

        pts.setflags(write=False)
        sv.setflags(write=False)
        self._points = pts
        self._s = sv
        self._length = float(length)
        self._closed = closed
        self._name = name
        self._ds = ds
        self._build_segments()

    # ---------------------------------------------------------------- internals
    def _build_segments(self) -> None:
        """Precompute the segment arrays used by the vectorised queries.

        Open paths have ``m = n - 1`` segments. Closed paths have ``m = n`` segments (the
        last one closes the loop); their arrays are stored twice (the second copy shifted
        by ``length`` in arc length), so that any window of at most one lap starting in
        the first lap is a contiguous slice.
        """
        pts, sv, L = self._points, self._s, self._length
        if self._closed:
            P = np.vstack([pts, pts[:1]])
            S = np.append(sv, L)
        else:
            P, S = pts, sv
        a = P[:-1]
        d = P[1:] - P[:-1]
        s0 = S[:-1]
        dS = S[1:] - S[:-1]
        l2 = np.einsum("ij,ij->i", d, d)
        il2 = np.zeros_like(l2)
        np.divide(1.0, l2, out=il2, where=l2 > 0.0)
        seglen = np.sqrt(l2)
        tang = np.zeros_like(d)
        np.divide(d, seglen[:, None], out=tang, where=seglen[:, None] > 0.0)
        # a (rare) zero-length chord takes the tangent of the previous non-degenerate one
        zero = np.flatnonzero(seglen == 0.0)
        for i in zero:  # pragma: no cover - only for hairpins sampled exactly on the fold
            j = i - 1
            while j >= 0 and seglen[j] == 0.0:
                j -= 1
            tang[i] = tang[j] if j >= 0 else (1.0, 0.0)
        self._m = a.shape[0]
        if self._closed:
            a = np.vstack([a, a])
            d = np.vstack([d, d])
            s0 = np.append(s0, s0 + L)
            dS = np.append(dS, dS)
            il2 = np.append(il2, il2)
            l2 = np.append(l2, l2)
        self._ax = np.ascontiguousarray(a[:, 0])
        self._ay = np.ascontiguousarray(a[:, 1])
        self._dx = np.ascontiguousarray(d[:, 0])
        self._dy = np.ascontiguousarray(d[:, 1])
        self._bx = self._ax + self._dx
        self._by = self._ay + self._dy
        self._l2 = l2
        self._il2 = il2
        self._s0 = s0
        self._dS = dS
        self._s0_list = s0.tolist()
        self._tang = tang
        # scalar look-ups (point_at) on Python lists are faster than numpy indexing
        self._S_list = S.tolist()
        self._Px = P[:, 0].tolist()
        self._Py = P[:, 1].tolist()

    def _wrap(self, s: float) -> tuple[float, float]:
        """``(s_local, offset)``: local arc length in [0, length] and the lap offset."""
        if self._closed:
            L = self._length
            off = math.floor(s / L) * L
            loc = s - off
            if loc >= L:  # round-off of floor
                loc -= L
                off += L
            elif loc < 0.0:
                loc += L
                off -= L
            return loc, off
        return min(max(s, 0.0), self._length), 0.0

    def _seg_index(self, s_local: float) -> int:
        """Index of the (first-lap) segment containing local arc length ``s_local``."""
        j = bisect.bisect_right(self._s0_list, s_local, 0, self._m) - 1
        return 0 if j < 0 else j

    def _xy_local(self, s_local: float) -> tuple[float, float]:
        S = self._S_list
        i = bisect.bisect_right(S, s_local) - 1
        i = min(max(i, 0), len(S) - 2)
        u = (s_local - S[i]) / (S[i + 1] - S[i])
        x0, y0 = self._Px[i], self._Py[i]
        return x0 + u * (self._Px[i + 1] - x0), y0 + u * (self._Py[i + 1] - y0)

    def _xy(self, s: float) -> tuple[float, float]:
        return self._xy_local(self._wrap(s)[0])

    def _points_at(self, s: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`point_at` for a finite 1-D array."""
        S = np.asarray(self._S_list)
        if self._closed:
            s = np.mod(s, self._length)
        else:
            s = np.clip(s, 0.0, self._length)
        P = np.column_stack([self._Px, self._Py])
        return np.column_stack([np.interp(s, S, P[:, 0]), np.interp(s, S, P[:, 1])])

    def __reduce__(self):
        return (Path, (np.array(self._points), np.array(self._s), self._length, self._closed, self._name, self._ds))

    def __repr__(self) -> str:
        kind = "closed" if self._closed else "open"
        return f"Path(name={self._name!r}, {kind}, length={self._length:.6g} m, n={self.n}, ds={self._ds:.6g})"

    # ---------------------------------------------------------------- properties
    @property
    def points(self) -> np.ndarray:
        """ndarray, shape (n, 2): the read-only samples."""
        return self._points

    @property
    def s(self) -> np.ndarray:
        """ndarray, shape (n,): the read-only cumulative arc length of the samples."""
        return self._s

    @property
    def length(self) -> float:
        """float: total length (closed paths include the closing segment)."""
        return self._length

    @property
    def closed(self) -> bool:
        """bool: whether the path is a loop."""
        return self._closed

    @property
    def name(self) -> str:
        """str: label of the path."""
        return self._name

    @property
    def ds(self) -> float:
        """float: nominal sample spacing."""
        return self._ds

    @property
    def n(self) -> int:
        """int: number of samples."""
        return self._points.shape[0]

    @property
    def start(self) -> np.ndarray:
        """ndarray, shape (2,): the first point."""
        return self._points[0].copy()

    @property
    def end(self) -> np.ndarray:
        """ndarray, shape (2,): the last point of an open path (the first one if closed)."""
        return (self._points[0] if self._closed else self._points[-1]).copy()

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_waypoints(
        cls,
        xy: Any,
        *,
        closed: bool = False,
        scale: float = 1.0,
        ds: float = 0.25,
        name: str = "waypoints",
    ) -> "Path":
        """Path through waypoints, resampled by arc length.

        Parameters
        ----------
        xy : array_like, shape (k, 2)
            Waypoints (metres before scaling). Consecutive duplicates are dropped; for a
            closed path a last waypoint equal to the first is dropped too.
        closed : bool, default False
            Close the loop with a segment from the last waypoint back to the first.
        scale : float, default 1.0
            Factor applied to the coordinates (> 0).
        ds : float, default 0.25
            Arc-length spacing of the samples (> 0, metres).
        name : str, default "waypoints"

        Returns
        -------
        Path
            Samples at arc lengths ``0, ds, 2 ds, ...`` along the waypoint polyline, by
            linear interpolation along it (so dense input, e.g. a sampled parametric
            curve, stays accurate); open paths end exactly at the last waypoint.

        Raises
        ------
        PathError
            Not an array of shape (k, 2); a NaN/inf waypoint (its index is named); fewer
            than two distinct waypoints; zero length; ``ds`` or ``scale`` not finite and
            positive; ``ds`` too large for a closed path (fewer than 3 samples).
        """
        closed = check_bool(closed, "closed")
        scale = check_positive(scale, "scale")
        ds = check_positive(ds, "ds")
        name = check_str(name)
        try:
            arr = np.array(xy, dtype=float)
        except (TypeError, ValueError) as exc:
            raise PathError(
                f"xy: expected an array of waypoints of shape (k, 2), got {type(xy).__name__} ({exc})"
            ) from None
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise PathError(f"xy: expected an array of waypoints of shape (k, 2), got shape {arr.shape}")
        if arr.shape[0] < 2:
            raise PathError(f"xy: a path needs at least two distinct waypoints, got {arr.shape[0]}")
        bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
        if bad.size:
            raise PathError(f"xy[{bad[0]}] = {arr[bad[0]].tolist()}: waypoint is not finite (NaN or inf)")
        arr = arr * scale
        too_far = np.flatnonzero(np.abs(arr).max(axis=1) > MAX_COORDINATE_M)
        if too_far.size:
            raise PathError(
                f"xy[{too_far[0]}] = {arr[too_far[0]].tolist()} (after scale = {scale!r}): expected |x|, |y| <= "
                f"{MAX_COORDINATE_M:g} m"
            )
        span = float(np.ptp(arr, axis=0).max())
        if span == 0.0:
            raise PathError(
                f"xy: the path has zero length: all {arr.shape[0]} waypoints coincide at {arr[0].tolist()} "
                "(fewer than two distinct waypoints)"
            )
        tol = 1e-10 * span
        step = np.hypot(*np.diff(arr, axis=0).T)
        keep = np.concatenate([[True], step > tol])
        arr = arr[keep]
        if closed and arr.shape[0] >= 2 and math.hypot(*(arr[-1] - arr[0])) <= tol:
            arr = arr[:-1]
        if arr.shape[0] < 2:  # pragma: no cover - span > 0 guarantees two distinct points
            raise PathError("xy: a path needs at least two distinct waypoints")
        poly = np.vstack([arr, arr[:1]]) if closed else arr
        seg = np.hypot(*np.diff(poly, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(cum[-1])
        if not total > 0.0:  # pragma: no cover - guarded above
            raise PathError("xy: the path has zero length")
        if total / ds > MAX_PATH_SAMPLES:
            raise PathError(
                f"xy: the path is {total:.6g} m long (after scale = {scale!r}): at ds = {ds!r} m that is "
                f"{total / ds:.3g} samples, more than the limit {MAX_PATH_SAMPLES} "
                f"(length / ds <= {MAX_PATH_SAMPLES}; use a smaller scale or a larger ds)"
            )
        s_new = path_stations(total, ds, closed, ds_label="ds", what=f"the closed path {name!r}")
        pts = np.column_stack([np.interp(s_new, cum, poly[:, 0]), np.interp(s_new, cum, poly[:, 1])])
        return cls(pts, s_new, total, closed=closed, name=name, ds=ds)

    @classmethod
    def from_parametric(
        cls,
        fx: Callable[[np.ndarray], Any],
        fy: Callable[[np.ndarray], Any],
        t0: float,
        t1: float,
        *,
        ds: float = 0.25,
        name: str = "parametric",
        closed: bool = False,
    ) -> "Path":
        """Path of a parametric curve ``(fx(t), fy(t))``, ``t0 <= t <= t1``.

        Parameters
        ----------
        fx, fy : callable
            Vectorised functions of a numpy array ``t`` (metres).
        t0, t1 : float
            Parameter interval, ``t1 > t0``.
        ds : float, default 0.25
            Arc-length spacing of the samples.
        name : str, default "parametric"
        closed : bool, default False
            The curve is a loop (``(fx(t1), fy(t1))`` equal to the start is then dropped).

        Returns
        -------
        Path
            The curve is sampled at ``max(2000, 20 * L_est / ds)`` uniform parameter values
            (``L_est`` from a 2001-point pre-pass, at most 4e6 samples), which keeps the
            polyline within micrometres of the curve for curvatures up to 1/m and
            ``ds = 0.25``, then resampled by arc length (:meth:`from_waypoints`).

        Raises
        ------
        PathError
            ``fx``/``fy`` not callable, failing, of the wrong shape or not finite (the first
            bad ``t`` is named); bad ``t0``/``t1``/``ds``.
        """
        if not callable(fx):
            raise PathError(f"fx: expected a callable of a numpy array t, got {fx!r}")
        if not callable(fy):
            raise PathError(f"fy: expected a callable of a numpy array t, got {fy!r}")
        t0 = check_real(t0, "t0")
        t1 = check_real(t1, "t1")
        if not t1 > t0:
            raise PathError(f"t1: expected t1 > t0 = {t0!r}, got {t1!r}")
        ds = check_positive(ds, "ds")
        closed = check_bool(closed, "closed")
        name = check_str(name)

        def evaluate(n: int) -> np.ndarray:
            t = np.linspace(t0, t1, n)
            cols = []
            for fname, f in (("fx", fx), ("fy", fy)):
                try:
                    v = np.asarray(f(t), dtype=float)
                    v = np.broadcast_to(v, t.shape)
                except Exception as exc:  # noqa: BLE001 - report whatever the callable raised
                    raise PathError(
                        f"{fname}: evaluating on a numpy array t of shape {t.shape} failed: {exc!r}"
                    ) from exc
                bad = np.flatnonzero(~np.isfinite(v))
                if bad.size:
                    raise PathError(f"{fname}(t) is not finite at t = {t[bad[0]]!r}: {v[bad[0]]!r}")
                cols.append(v)
            return np.column_stack(cols)

        xy = evaluate(_PARAM_MIN_SAMPLES + 1)
        est = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        n = int(min(_PARAM_MAX_SAMPLES, max(_PARAM_MIN_SAMPLES, math.ceil(_PARAM_OVERSAMPLE * est / ds)))) + 1
        if n > xy.shape[0]:
            xy = evaluate(n)
        return cls.from_waypoints(xy, closed=closed, ds=ds, name=name)

    @classmethod
    def from_csv(
        cls,
        file: Any,
        *,
        scale: float = 1.0,
        closed: bool = False,
        ds: float = 0.25,
        name: str | None = None,
    ) -> "Path":
        """Path from a waypoint CSV file; see :func:`vrs_symbolic.paths.io.read_csv`.

        Plain ``x,y`` files and the racetrack-database format
        (``# x_m,y_m,w_tr_right_m,w_tr_left_m``) are read; ``scale``, ``closed``, ``ds`` and
        ``name`` are those of :meth:`from_waypoints` (``name`` defaults to the file stem).
        """
        # imported here: io builds paths with Path.from_waypoints, so it imports this module
        from vrs_symbolic.paths.io import read_csv

        return read_csv(file, scale=scale, closed=closed, ds=ds, name=name)

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], *, base_dir: Any = None) -> "Path":
        """Path from a scenario TOML table; see :func:`vrs_symbolic.paths.builders.build_path`.

        ``spec["kind"]`` is one of :data:`vrs_symbolic.paths.builders.PATH_KINDS`; relative ``csv``
        file names are resolved against ``base_dir`` (default: the current directory).
        """
        # imported here: the builders construct Path objects, so they import this module
        from vrs_symbolic.paths.builders import build_path

        return build_path(spec, base_dir=base_dir)

    # ---------------------------------------------------------------- queries
    def point_at(self, s: Any) -> np.ndarray:
        """Point at arc length ``s`` (linear interpolation between the samples).

        Parameters
        ----------
        s : float or array_like
            Arc length; clamped to ``[0, length]`` on open paths, modulo ``length`` on
            closed ones (unwrapped progress is fine).

        Returns
        -------
        ndarray
            Shape (2,) for a scalar ``s``, (k, 2) for an array of k values.
        """
        if np.ndim(s) > 0:
            sv = np.asarray(s, dtype=float).ravel()
            bad = np.flatnonzero(~np.isfinite(sv))
            if bad.size:
                raise PathError(f"s[{bad[0]}]: expected a finite arc length, got {sv[bad[0]]!r}")
            return self._points_at(sv)
        x, y = self._xy(check_real(s, "s"))
        return np.array([x, y])

    def tangent_at(self, s: Any) -> np.ndarray:
        """Unit tangent (direction of travel) at arc length ``s``.

        At a sample the tangent of the segment that starts there is returned (of the last
        segment at the end of an open path).

        Returns
        -------
        ndarray, shape (2,)
        """
        loc, _ = self._wrap(check_real(s, "s"))
        return self._tang[self._seg_index(loc)].copy()

    def heading_at(self, s: Any) -> float:
        """Heading (rad, ``atan2`` of the unit tangent) at arc length ``s``."""
        t = self.tangent_at(s)
        return math.atan2(t[1], t[0])

    def remaining(self, s: Any) -> float:
        """Path length left after arc length ``s``: ``max(length - s, 0)``; ``inf`` if closed."""
        s = check_real(s, "s")
        if self._closed:
            return math.inf
        return max(self._length - s, 0.0)

    def sample(self, n: int) -> np.ndarray:
        """``n`` points evenly spaced in arc length from ``0`` to ``length`` (for plotting).

        Closed paths end with the first point again, so that the plotted loop closes.

        Returns
        -------
        ndarray, shape (n, 2)
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise PathError(f"n: expected an integer >= 2, got {n!r}")
        s = np.linspace(0.0, self._length, int(n))
        pts = self._points_at(s)
        if self._closed:
            pts[-1] = self._points[0]
        return pts

    def resampled(self, ds: float) -> "Path":
        """The same path resampled at spacing ``ds`` (along the current polyline)."""
        ds = check_positive(ds, "ds")
        return Path.from_waypoints(self._points, closed=self._closed, ds=ds, name=self._name)

    def save_csv(self, file: Any) -> None:
        """Write the samples as ``x_m,y_m`` rows (loadable by :meth:`from_csv`).

        Atomic (temporary file, then rename; missing parent folders are created), see
        :func:`vrs_symbolic.paths.io.save_csv`.
        """
        from vrs_symbolic.paths.io import save_csv  # here: io imports this module

        save_csv(self, file)

    def curvature_ahead(self, s: Any, *, spacing: Any = None) -> float:
        """Menger curvature of the path points at ``s``, ``s + h`` and ``s + 2 h``.

        Parameters
        ----------
        s : float
            Arc length (unwrapped progress is fine on closed paths).
        spacing : float, optional
            ``h`` (> 0), default ``max(ds, 0.5)``. On an open path the triple is shifted
            back so that it ends at ``length`` at the latest (and ``h`` shrinks to
            ``length / 2`` if the path is shorter than ``2 h``).

        Returns
        -------
        float
            ``kappa >= 0`` (1/m), 0 for collinear points. See :func:`menger_curvature`.

        Notes
        -----
        Between samples the path is a chord, which sags ``ds^2 / (8 R)`` inside an arc of
        radius ``R``. Samples of a circle give exactly ``1/R``; so do chord points when
        ``h`` is a multiple of ``ds`` (all three sag alike). Where the three points sit at
        different fractions of their chords (a shorter last or closing segment, ``h`` not
        a multiple of ``ds``) the relative error is up to about ``ds^2 / (4 h^2)``.
        """
        s = check_real(s, "s")
        h = max(self._ds, 0.5) if spacing is None else check_positive(spacing, "spacing")
        if not self._closed:
            L = self._length
            if 2.0 * h > L:
                h = 0.5 * L
            s = min(max(s, 0.0), L - 2.0 * h)
        ax, ay = self._xy(s)
        bx, by = self._xy(s + h)
        cx, cy = self._xy(s + 2.0 * h)
        return _menger(ax, ay, bx, by, cx, cy)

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

    # ---------------------------------------------------------------- look-ahead helpers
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
