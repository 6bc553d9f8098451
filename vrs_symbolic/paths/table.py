"""A path as the waypoint table of the on-board path search (``path_search`` of ``vrs codegen``)."""

from __future__ import annotations

import numpy as np

from vrs_symbolic.paths._checks import PathError
from vrs_symbolic.paths.geometry import Path

__all__ = ["path_table", "default_window"]


def path_table(path: Path, n_max: int) -> tuple[np.ndarray, np.ndarray]:
    """``(path_xy, path_info)`` of :func:`vrs_symbolic.symbolic.pathsearch.path_search_function` for ``path``.

    ``path_xy`` has ``2 n_max`` entries (x0, y0, x1, y1, ...; the unused tail repeats the last
    point), ``path_info`` is (n, ds, length, closed). The table keeps the path's own samples,
    which sit at ``k ds`` (the uniform stations of :func:`~vrs_symbolic.paths.geometry.uniform_stations`);
    a path with other stations raises a PathError, as does one with more than ``n_max`` points.
    """
    if not isinstance(path, Path):
        raise TypeError(f"path: expected a vrs_symbolic.paths.Path, got {type(path).__name__}")
    if isinstance(n_max, bool) or not isinstance(n_max, (int, np.integer)) or n_max < 3:
        raise PathError(f"n_max: expected an integer >= 3, got {n_max!r}")
    n = path.n
    if n > n_max:
        raise PathError(f"path: {n} points do not fit a table of n_max = {n_max} points "
                        f"(resample it with Path.resampled(ds) at ds >= {path.length / (n_max - 2):.4g} m)")
    stations = np.arange(n, dtype=float) * path.ds
    if not path.closed:
        stations[-1] = path.length
    if not np.array_equal(stations, path.s):
        raise PathError(f"path: its stations are not the uniform k ds (ds = {path.ds!r}) of the table; "
                        "build it with Path.from_waypoints / from_parametric (or resampled)")
    xy = np.empty((n_max, 2))
    xy[:n] = path.points
    xy[n:] = path.points[-1]
    return xy.ravel(), np.array([n, path.ds, path.length, 1.0 if path.closed else 0.0])


def default_window(path: Path) -> np.ndarray:
    """The projection window of :meth:`Path.project`'s defaults: (window_back, window_ahead) = (2, max(10, 40 ds))."""
    return np.array([2.0, max(10.0, 40.0 * path.ds)])
