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
from typing import Any, Mapping

import numpy as np

from vrs_symbolic.paths import _hooks
from vrs_symbolic.paths import construct as _construct
from vrs_symbolic.paths import search as _search
from vrs_symbolic.paths._checks import (
    PathError,
    check_bool,
    check_positive,
    check_real,
    check_str,
)
from vrs_symbolic.paths.stations import _menger, menger_curvature, uniform_stations

__all__ = [
    "PathError",
    "Path",
    "menger_curvature",
    "uniform_stations",
]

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
        # io builds paths with Path.from_waypoints: it imports this module and registers its reader
        return _hooks.hook("read_csv")(file, scale=scale, closed=closed, ds=ds, name=name)

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], *, base_dir: Any = None) -> "Path":
        """Path from a scenario TOML table; see :func:`vrs_symbolic.paths.builders.build_path`.

        ``spec["kind"]`` is one of :data:`vrs_symbolic.paths.builders.PATH_KINDS`; relative ``csv``
        file names are resolved against ``base_dir`` (default: the current directory).
        """
        # the builders construct Path objects: they import this module and register build_path
        return _hooks.hook("build_path")(spec, base_dir=base_dir)

    # ---------------------------------------------------------------- constructors (paths.construct)
    from_waypoints = classmethod(_construct.from_waypoints)
    from_parametric = classmethod(_construct.from_parametric)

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
        _hooks.hook("save_csv")(self, file)  # io imports this module: it registers its writer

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

    # ---------------------------------------------------------------- the searches (paths.search)
    project = _search.project
    lookahead_point = _search.lookahead_point
    _first_outside = _search._first_outside
    _root = _search._root
    _at_segment = _search._at_segment
    _fallback = _search._fallback
