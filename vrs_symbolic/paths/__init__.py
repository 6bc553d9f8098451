"""Paths for the pure-pursuit path follower (numeric, pure numpy).

One job per module:

* :mod:`vrs_symbolic.paths.geometry` -- :class:`Path` (arc length, projection with monotone
  progress, Menger curvature ahead, look-ahead point, sampling, resampling; construction
  from waypoints or a parametric curve) and :func:`menger_curvature`;
  the searches are :mod:`vrs_symbolic.paths.search`, the geometric constructors
  :mod:`vrs_symbolic.paths.construct`, the arc-length stations :mod:`vrs_symbolic.paths.stations`;
* :mod:`vrs_symbolic.paths.builders` -- the path kinds of the scenario tables, a registry
  ``kind -> builder`` (:data:`PATH_KINDS`, :meth:`Path.from_spec`);
* :mod:`vrs_symbolic.paths.io` -- waypoint CSV files, read (:meth:`Path.from_csv`, also
  the racetrack-database format) and written atomically (:meth:`Path.save_csv`);
* :mod:`vrs_symbolic.paths._checks` -- :class:`PathError` and the argument checkers.

Everything public is importable from here, as before the split
(``from vrs_symbolic.paths import Path, PathError, PATH_KINDS, menger_curvature``).
"""

from __future__ import annotations

from vrs_symbolic.paths._checks import PathError
from vrs_symbolic.paths.builders import PATH_BUILDERS, PATH_KINDS, build_path
from vrs_symbolic.paths.geometry import Path, menger_curvature
from vrs_symbolic.paths.io import read_csv, save_csv

__all__ = [
    "PathError",
    "Path",
    "PATH_KINDS",
    "PATH_BUILDERS",
    "build_path",
    "menger_curvature",
    "read_csv",
    "save_csv",
]
