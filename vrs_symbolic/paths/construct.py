"""The geometric constructors of :class:`~vrs_symbolic.paths.geometry.Path`: through waypoints, and of a
parametric curve (``Path.from_waypoints`` and ``Path.from_parametric`` are these functions, with
the class as ``cls``; this module does not import the class).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from vrs_symbolic.paths._checks import MAX_COORDINATE_M, PathError, check_bool, check_positive, check_real, check_str
from vrs_symbolic.paths.stations import MAX_PATH_SAMPLES, path_stations

if TYPE_CHECKING:
    from vrs_symbolic.paths.geometry import Path

__all__ = ["from_parametric", "from_waypoints"]

# Parametric curves are sampled with max(_PARAM_MIN_SAMPLES, _PARAM_OVERSAMPLE * L / ds)
# points before the arc-length resampling (chord sag ~ kappa (ds/20)^2 / 8, i.e. micrometres
# for ds = 0.25 m and kappa <= 1 1/m); at most _PARAM_MAX_SAMPLES points are used.
_PARAM_MIN_SAMPLES = 2000
_PARAM_OVERSAMPLE = 20
_PARAM_MAX_SAMPLES = 4_000_000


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
