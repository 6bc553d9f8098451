"""The path error type and the argument checkers shared by the :mod:`vrs_symbolic.paths` modules.

Every checker returns the value converted (a float, a bool, a string or a point) or raises
:class:`PathError` whose message names the argument, the offending value and what was
expected, e.g. ``scale: expected a finite number > 0, got -1.0``. Messages name Python
arguments (or scenario-table keys), never command-line flags: the CLI adds its own context.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

__all__ = [
    "PathError",
    "MAX_COORDINATE_M",
    "check_real",
    "check_positive",
    "check_nonnegative",
    "check_bool",
    "check_str",
    "check_point",
]


class PathError(ValueError):
    """A path, a path argument or a path file is invalid."""


#: largest |x| or |y| of a path point or a start pose, m (a million km: beyond it float
#: rounding of a position reaches the millimetre and squared distances approach overflow)
MAX_COORDINATE_M = 1e9


def check_real(value: Any, name: str) -> float:
    """``value`` as a finite float, else :class:`PathError` naming ``name``.

    Booleans are refused although they are integers: ``true`` for a radius is a typo.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise PathError(f"{name}: expected a finite real number, got {value!r} ({type(value).__name__})")
    x = float(value)
    if not math.isfinite(x):
        raise PathError(f"{name}: expected a finite real number, got {x!r}")
    return x


def check_positive(value: Any, name: str) -> float:
    """``value`` as a finite float > 0, else :class:`PathError` naming ``name``."""
    x = check_real(value, name)
    if x <= 0.0:
        raise PathError(f"{name}: expected a finite number > 0, got {x!r}")
    return x


def check_nonnegative(value: Any, name: str) -> float:
    """``value`` as a finite float >= 0, else :class:`PathError` naming ``name``."""
    x = check_real(value, name)
    if x < 0.0:
        raise PathError(f"{name}: expected a finite number >= 0, got {x!r}")
    return x


def check_bool(value: Any, name: str) -> bool:
    """``value`` if it is a (numpy) bool; ``0``/``1`` or ``"yes"`` are refused."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise PathError(f"{name}: expected true or false, got {value!r} ({type(value).__name__})")


def check_str(value: Any, name: str = "name") -> str:
    """``value`` if it is a string, else :class:`PathError` naming ``name``."""
    if not isinstance(value, str):
        raise PathError(f"{name}: expected a string, got {value!r} ({type(value).__name__})")
    return value


def check_point(p: Any, name: str = "p") -> tuple[float, float]:
    """A planar point as two finite floats.

    Called at every control step, so it indexes the input directly instead of building a
    numpy array (the fast path for tuples, lists and arrays).
    """
    try:
        n = len(p)
    except TypeError:
        raise PathError(f"{name}: expected a point [x, y], got {p!r}") from None
    if n != 2:
        raise PathError(f"{name}: expected a point [x, y] of length 2, got length {n}: {p!r}")
    try:
        x = float(p[0])
        y = float(p[1])
    except (TypeError, ValueError):
        raise PathError(f"{name}: expected a point [x, y] of two real numbers, got {p!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PathError(f"{name}: expected finite coordinates, got [{x!r}, {y!r}]")
    return x, y
