"""The path kinds of the scenario tables: a registry of builders, one per ``kind``.

A scenario's ``[path]`` table names a ``kind`` and its parameters, e.g.::

    [path]
    kind = "circle"
    radius = 20.0
    ds = 0.1

:func:`build_path` (also :meth:`~vrs_symbolic.paths.geometry.Path.from_spec`) checks the table
against the registry :data:`~vrs_symbolic.paths.builders.PATH_BUILDERS` (kind -> :class:`PathBuilder`) and calls the
builder of its kind. Every kind accepts ``ds`` (sample spacing, default 0.25 m) and ``name``
(default: the kind) besides its own keys; an unknown kind, an unknown key, a missing
required key or an invalid value raise :class:`~vrs_symbolic.paths._checks.PathError` naming the
key and the value.

A new kind is one function decorated with :func:`path_kind`; :data:`PATH_KINDS` follows.
"""

from __future__ import annotations

import math
import os
import pathlib
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Callable, Mapping

import numpy as np

from vrs_symbolic.paths import _hooks
from vrs_symbolic.paths._checks import PathError, check_bool, check_positive, check_real, check_str
from vrs_symbolic.paths.geometry import Path
from vrs_symbolic.paths.stations import path_stations, uniform_stations

__all__ = [
    "PATH_BUILDERS",
    "PATH_KINDS",
    "PathBuilder",
    "PathSpec",
    "build_path",
    "path_kind",
]

#: Keys every kind accepts (``kind`` itself, the sample spacing and the label).
COMMON_KEYS = ("kind", "ds", "name")

_DEFAULT_DS = 0.25


class PathSpec:
    """A ``[path]`` table being read by a builder: typed access that names the key on error.

    Parameters
    ----------
    table : mapping
        The table (already checked for unknown keys by :func:`build_path`).
    kind : str
        Its ``kind``.
    base_dir : str or os.PathLike, optional
        Folder that relative file names are resolved against.

    Attributes
    ----------
    ds : float
        The ``ds`` key (default 0.25), checked > 0.
    name : str
        The ``name`` key (default: the kind).
    """

    def __init__(self, table: Mapping[str, Any], kind: str, base_dir: Any = None) -> None:
        self.table = table
        self.kind = kind
        self.base_dir = base_dir
        # read in this order so that a bad ds is reported before a bad name, as always
        self.ds = self.positive("ds", _DEFAULT_DS)
        self.name = check_str(table.get("name", kind), self.label("name"))

    def __contains__(self, key: str) -> bool:
        return key in self.table

    def label(self, key: str) -> str:
        """How messages name ``key``: ``path spec (kind 'circle') key 'radius'``."""
        return f"path spec (kind {self.kind!r}) key {key!r}"

    def required(self, key: str) -> Any:
        """The raw value of a required key."""
        if key not in self.table:
            raise PathError(f"path spec (kind {self.kind!r}): missing required key {key!r}")
        return self.table[key]

    def _raw(self, key: str, default: Any) -> Any:
        # no default: the key is required
        return self.required(key) if default is None else self.table.get(key, default)

    def real(self, key: str, default: float | None = None) -> float:
        """A finite number; required when ``default`` is None."""
        return check_real(self._raw(key, default), self.label(key))

    def positive(self, key: str, default: float | None = None) -> float:
        """A finite number > 0; required when ``default`` is None."""
        return check_positive(self._raw(key, default), self.label(key))

    def flag(self, key: str, default: bool) -> bool:
        """``true`` or ``false``."""
        return check_bool(self.table.get(key, default), self.label(key))

    def point(self, key: str, default: tuple[float, float]) -> tuple[float, float]:
        """A planar point ``[x, y]``."""
        v = self.table.get(key, default)
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2:
            raise PathError(f"{self.label(key)}: expected [x, y], got {v!r}")
        return check_real(v[0], self.label(key) + "[0]"), check_real(v[1], self.label(key) + "[1]")


@dataclass(frozen=True)
class PathBuilder:
    """One entry of the registry.

    Attributes
    ----------
    kind : str
        The ``kind`` value.
    keys : tuple of str
        Keys the kind accepts besides ``COMMON_KEYS``.
    build : callable
        ``build(spec: PathSpec) -> Path``.
    """

    kind: str
    keys: tuple[str, ...]
    build: Callable[[PathSpec], Path]

    @property
    def accepted_keys(self) -> tuple[str, ...]:
        """Every key a table of this kind may hold, in the order the messages list them."""
        return COMMON_KEYS + self.keys


#: The registry: kind -> builder, in registration order.
PATH_BUILDERS: dict[str, PathBuilder] = {}


def path_kind(kind: str, keys: tuple[str, ...]) -> Callable[[Callable[[PathSpec], Path]], Callable[[PathSpec], Path]]:
    """Decorator registering ``build(spec) -> Path`` as the builder of ``kind``.

    Parameters
    ----------
    kind : str
        The new kind; registering a kind twice is an error.
    keys : tuple of str
        The keys it accepts besides ``COMMON_KEYS``.
    """
    if not isinstance(kind, str) or not kind:
        raise TypeError(f"kind: expected a non-empty string, got {kind!r}")
    if kind in PATH_BUILDERS:
        raise ValueError(f"kind: {kind!r} is already registered")

    def register(build: Callable[[PathSpec], Path]) -> Callable[[PathSpec], Path]:
        PATH_BUILDERS[kind] = PathBuilder(kind, tuple(keys), build)
        return build

    return register


def _known_kinds() -> str:
    """The registered kinds, for messages (the live registry, not the PATH_KINDS snapshot)."""
    return ", ".join(PATH_BUILDERS)


def build_path(spec: Mapping[str, Any], *, base_dir: Any = None) -> Path:
    """Path from a scenario TOML table.

    Parameters
    ----------
    spec : mapping
        ``spec["kind"]`` is one of :data:`PATH_KINDS` (the builders below document their
        keys); every kind also accepts ``ds`` (default 0.25) and ``name`` (default: the kind).
    base_dir : str or os.PathLike, optional
        Folder that relative ``csv`` file names are resolved against (default: the
        current directory).

    Returns
    -------
    Path

    Raises
    ------
    PathError
        Not a mapping; unknown kind (the known kinds are listed); unknown key (the accepted
        keys are listed); missing required key (named) or an invalid value.
    """
    if not isinstance(spec, Mapping):
        raise PathError(f"path spec: expected a table (mapping), got {type(spec).__name__}: {spec!r}")
    if "kind" not in spec:
        raise PathError(f"path spec: missing required key 'kind' (one of {_known_kinds()})")
    kind = spec["kind"]
    # a list or dict as kind is unhashable: it is an unknown kind, not a TypeError
    builder = PATH_BUILDERS.get(kind) if isinstance(kind, str) else None
    if builder is None:
        raise PathError(f"path spec: unknown kind {kind!r}; known kinds: {_known_kinds()}")
    allowed = builder.accepted_keys
    unknown = [k for k in spec if k not in allowed]
    if unknown:
        raise PathError(f"path spec (kind {kind!r}): unknown key(s) {unknown}; accepted keys: {', '.join(allowed)}")
    return builder.build(PathSpec(spec, kind, base_dir))


# --------------------------------------------------------------------------------------
# the kinds
# --------------------------------------------------------------------------------------


@path_kind("paper32", keys=("t_start", "t_end"))
def build_paper32(spec: PathSpec) -> Path:
    """Eq. (32) of the paper: ``x = t, y = (t/2) sin(t/10)``, open.

    Keys: ``t_start`` (default 0), ``t_end`` (required, > ``t_start``).
    """
    t0 = spec.real("t_start", 0.0)
    t1 = spec.real("t_end")
    if not t1 > t0:
        raise PathError(f"{spec.label('t_end')}: expected t_end > t_start = {t0!r}, got {t1!r}")
    return Path.from_parametric(lambda t: t, lambda t: 0.5 * t * np.sin(t / 10.0), t0, t1, ds=spec.ds, name=spec.name)


@path_kind("figure_eight", keys=("A", "a", "B", "b", "t_start", "t_end", "closed"))
def build_figure_eight(spec: PathSpec) -> Path:
    """Lissajous figure eight ``x = A sin(a t), y = B sin(b t)``.

    Keys: ``A = 50, a = 0.05, B = 20, b = 0.1, t_start = 0, t_end = t_start + 2 pi / a`` by
    default (``A, B != 0``; ``a, b > 0``). ``closed`` defaults to whether
    ``t_end - t_start`` is a whole number of common periods of x and y.
    """
    A, B = spec.real("A", 50.0), spec.real("B", 20.0)
    a, b = spec.positive("a", 0.05), spec.positive("b", 0.1)
    if A == 0.0 or B == 0.0:
        raise PathError(f"path spec (kind 'figure_eight'): expected A != 0 and B != 0, got A={A!r}, B={B!r}")
    t0 = spec.real("t_start", 0.0)
    t1 = spec.real("t_end", t0 + 2.0 * math.pi / a)
    if not t1 > t0:
        raise PathError(f"{spec.label('t_end')}: expected t_end > t_start = {t0!r}, got {t1!r}")
    if "closed" in spec:
        closed = spec.flag("closed", False)
    else:
        closed = False
        # x and y share a period only when a / b is rational (to 1e-12)
        ratio = Fraction(a / b).limit_denominator(1000)
        if abs(float(ratio) - a / b) <= 1e-12 * (a / b):
            period = 2.0 * math.pi * ratio.numerator / a  # common period of x and y
            laps = (t1 - t0) / period
            closed = round(laps) >= 1 and abs(laps - round(laps)) <= 1e-9
    return Path.from_parametric(
        lambda t: A * np.sin(a * t), lambda t: B * np.sin(b * t), t0, t1, ds=spec.ds, name=spec.name, closed=closed
    )


@path_kind("line", keys=("start", "heading", "length"))
def build_line(spec: PathSpec) -> Path:
    """Straight segment, open.

    Keys: ``start = [x, y]`` (default ``[0, 0]``), ``heading`` (rad, default 0), ``length``
    (required, > 0). The samples are exact (no resampling).
    """
    x0, y0 = spec.point("start", (0.0, 0.0))
    heading = spec.real("heading", 0.0)
    length = spec.positive("length")
    ds = spec.ds
    s = np.append(uniform_stations(length, ds), length)
    pts = np.column_stack([x0 + s * math.cos(heading), y0 + s * math.sin(heading)])
    return Path(pts, s, length, closed=False, name=spec.name, ds=ds)


@path_kind("circle", keys=("center", "radius", "start_angle", "ccw", "laps", "closed"))
def build_circle(spec: PathSpec) -> Path:
    """Circle or arc; the samples lie exactly on the circle.

    Keys: ``center = [x, y]`` (default ``[0, 0]``), ``radius`` (required, > 0),
    ``start_angle`` (rad, default 0), ``ccw`` (default true), ``laps`` (> 0, default 1);
    ``closed`` defaults to whether ``laps`` is a whole number.
    """
    cx, cy = spec.point("center", (0.0, 0.0))
    R = spec.positive("radius")
    th0 = spec.real("start_angle", 0.0)
    ccw = spec.flag("ccw", True)
    laps = spec.positive("laps", 1.0)
    if "closed" in spec:
        closed = spec.flag("closed", False)
    else:
        closed = abs(laps - round(laps)) <= 1e-12
    ds = spec.ds
    length = 2.0 * math.pi * R * laps
    s = path_stations(length, ds, closed, ds_label=spec.label("ds"), what="a circle")
    th = th0 + (1.0 if ccw else -1.0) * s / R
    pts = np.column_stack([cx + R * np.cos(th), cy + R * np.sin(th)])
    return Path(pts, s, length, closed=closed, name=spec.name, ds=ds)


@path_kind("lemniscate", keys=("a",))
def build_lemniscate(spec: PathSpec) -> Path:
    """Bernoulli lemniscate ``x = a cos t / (1 + sin^2 t), y = a sin t cos t / (1 + sin^2 t)``, closed.

    Keys: ``a`` (> 0, default 20).
    """
    a = spec.positive("a", 20.0)

    def lx(t: np.ndarray) -> np.ndarray:
        return a * np.cos(t) / (1.0 + np.sin(t) ** 2)

    def ly(t: np.ndarray) -> np.ndarray:
        return a * np.sin(t) * np.cos(t) / (1.0 + np.sin(t) ** 2)

    return Path.from_parametric(lx, ly, 0.0, 2.0 * math.pi, ds=spec.ds, name=spec.name, closed=True)


@path_kind("csv", keys=("file", "scale", "closed"))
def build_csv(spec: PathSpec) -> Path:
    """Waypoint file, see :func:`vrs_symbolic.paths.io.read_csv`.

    Keys: ``file`` (required, relative to ``base_dir``), ``scale`` (> 0, default 1),
    ``closed`` (default false). ``name`` defaults to the file stem.
    """
    from vrs_symbolic.paths.io import read_csv  # here: io is only needed by this kind

    file = spec.required("file")
    if not isinstance(file, (str, os.PathLike)):
        raise PathError(f"{spec.label('file')}: expected a file name, got {file!r}")
    fpath = pathlib.Path(file)
    if not fpath.is_absolute() and spec.base_dir is not None:
        fpath = pathlib.Path(spec.base_dir) / fpath
    scale = spec.positive("scale", 1.0)
    closed = spec.flag("closed", False)
    # a scenario may name any readable file: its rows are quoted in messages only when the
    # file lies in the scenario's own folder (never echo, say, a line of a file elsewhere)
    inside = False
    if spec.base_dir is not None:
        try:
            fpath.resolve().relative_to(pathlib.Path(spec.base_dir).resolve())
            inside = True
        except (ValueError, OSError):
            inside = False
    return read_csv(fpath, scale=scale, closed=closed, ds=spec.ds, name=spec.name if "name" in spec else fpath.stem,
                    quote_rows=inside)


#: The ``kind`` values of the builders above, in registration order (the keys of
#: :data:`~vrs_symbolic.paths.builders.PATH_BUILDERS` once this module is imported).
PATH_KINDS: tuple[str, ...] = tuple(PATH_BUILDERS)


_hooks.register("build_path", build_path)
