"""The VRS follower in compiled stretches: :func:`~vrs_symbolic.symbolic.follower.follower_stretch_function`
called once per :data:`STRETCH` control periods, the stop and divergence checks of
:func:`~vrs_symbolic.sim.vrs.simulate_vrs` between (and within) the calls.

The Function is sized from the path (table points, window segments rounded up to powers of two,
so that paths of similar size share one build) and built through the recipe cache
(:func:`~vrs_symbolic.sim.compiled.prepare_recipe`): a warm process loads the library without
building the graph.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from vrs_symbolic.paths._checks import PathError
from vrs_symbolic.paths.table import default_window, path_table
from vrs_symbolic.sim.compiled import FastFunction, prepare_recipe
from vrs_symbolic.symbolic.follower import (FOLLOWER_ROW, FOLLOWER_STATE, follower_period_function,
                                            follower_stretch_function)

#: Control periods per call of the compiled follower.
STRETCH = 64
_MIN_TABLE = 256  # smallest table (points) a build is made for
#: The longest look-ahead distance the look-ahead window is sized for, m.
LOOKAHEAD_SIZED_M = 8.0


def _pow2(n: int, at_least: int = 2) -> int:
    return max(at_least, 1 << max(0, math.ceil(math.log2(max(n, 1)))))


def follower_sizes(path, pursuit_gains) -> tuple[int, int, int]:
    """(n_max, window_segments, lookahead_segments) of the compiled follower for ``path``: the table
    rounded up to a power of two, the windows wide enough for Path.project's default window and for
    a look-ahead distance of ``max(L_max, L_static)``, at most :data:`LOOKAHEAD_SIZED_M`, also powers of
    two. (The look-ahead search is a serial loop over its window, every period: sized for the
    20 m of L_max on a 5 cm path it would be 2048 segments; a longer look-ahead than the window
    holds is reported by path_search, and that period runs on the Python follower.)"""
    ds = path.ds
    back, ahead = default_window(path)
    w1 = math.ceil((back + ahead) / ds) + 3
    L = min(max(pursuit_gains.L_max, pursuit_gains.L_static), LOOKAHEAD_SIZED_M)
    w2 = math.ceil((3.0 * L + 2.0 * ds) / ds) + 3
    return _pow2(path.n, _MIN_TABLE), _pow2(w1), _pow2(w2)


def follower_recipe(n_max: int, w1: int, w2: int, substeps: int, lookahead: str, reading: str,
                    n_periods: int = STRETCH):
    """``(recipe, build)`` of the compiled follower stretch (:func:`vrs_symbolic.sim.compiled.prepare_recipe`)."""
    recipe = (f"follower_stretch_function(follower_period_function({n_max!r}, {w1!r}, {w2!r}, {substeps!r}, "
              f"{lookahead!r}, {reading!r}), {n_periods!r})")
    return recipe, lambda: follower_stretch_function(
        follower_period_function(n_max, w1, w2, substeps, lookahead, reading), n_periods)


def path_follower_recipe(path, pursuit_gains, substeps: int, lookahead: str, reading: str):
    """``(recipe, build)`` of the follower stretch :class:`CompiledFollower` runs on ``path``, or None where
    the path does not fit a waypoint table (the Python follower runs it)."""
    n_max, w1, w2 = follower_sizes(path, pursuit_gains)
    try:
        path_table(path, n_max)
    except PathError:
        return None
    return follower_recipe(n_max, w1, w2, int(substeps), lookahead, reading)


@functools.lru_cache(maxsize=16)
def compiled_follower(n_max: int, w1: int, w2: int, substeps: int, lookahead: str, reading: str,
                      backend: str = "compiled") -> ca.Function:
    return prepare_recipe(*follower_recipe(n_max, w1, w2, substeps, lookahead, reading), backend)


class CompiledFollower:
    """The compiled follower on one path: :meth:`run` steps it from a state for up to n periods.

    ``CompiledFollower.for_path`` returns None where the path cannot be put in a table
    (stations other than the uniform ``k ds``); the caller then stays on the Python follower.
    """

    def __init__(self, f: ca.Function, fixed: dict):
        self.f = FastFunction(f)  # pre-bound buffers: a call converts only z and reads two outputs
        for name, value in fixed.items():
            self.f.set(name, value)
        self.n_periods = f.size2_out(f.index_out("Z"))
        self._z, self._p = f.index_in("z"), f.index_in("pursuit")
        self._Z, self._rows = f.index_out("Z"), f.index_out("rows")
        self._shape = {"Z": (f.size1_out(self._Z), self.n_periods), "rows": (f.size1_out(self._rows), self.n_periods)}

    @classmethod
    def for_path(cls, path, pursuit_gains, *, substeps: int, lookahead: str, reading: str, dt: float,
                 s_remaining_max: float, backend: str = "compiled"):
        n_max, w1, w2 = follower_sizes(path, pursuit_gains)
        try:
            xy, info = path_table(path, n_max)
        except PathError:
            return None
        f = compiled_follower(n_max, w1, w2, int(substeps), lookahead, reading, backend)
        fixed = {"path_xy": xy, "path_info": info, "window": default_window(path), "dt": dt,
                 "s_remaining_max": s_remaining_max}
        return cls(f, fixed)

    def stretch(self, z, pursuit_vector) -> tuple[np.ndarray, np.ndarray]:
        """One call: (Z, rows), (n_periods, 7) states after each period and (n_periods, 11) log rows."""
        self.f.set(self._p, pursuit_vector)
        self.f.set(self._z, z)
        out = self.f()
        Z = out[self._Z].reshape(self._shape["Z"], order="F").T.copy()
        return Z, out[self._rows].reshape(self._shape["rows"], order="F").T.copy()


ROW = {name: i for i, name in enumerate(FOLLOWER_ROW)}
STATE = {name: i for i, name in enumerate(FOLLOWER_STATE)}
