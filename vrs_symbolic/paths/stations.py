"""Arc-length stations and the Menger curvature, the numbers every :class:`~vrs_symbolic.paths.geometry.Path` is made of."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vrs_symbolic.paths._checks import PathError, check_point

__all__ = ["MAX_PATH_SAMPLES", "menger_curvature", "path_stations", "uniform_stations"]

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
