"""Corridors: the free width of a path along its arc length (numeric, numpy).

A :class:`Corridor` gives, at arc length ``s`` of a path, how far the free space reaches to
the left and to the right of the path's centre line (``left(s)``, ``right(s)``, metres, > 0
inside the corridor; ``inf`` where the path is unbounded). It comes from

* the widths of a waypoint CSV (:func:`vrs_symbolic.paths.io.read_corridor`): a ``width_m``
  column (centred on the line) or the racetrack-database pair ``w_tr_right_m, w_tr_left_m``;
* the ``[[passage]]`` tables of a scenario (:meth:`Corridor.from_passages`): ``s_start_m``,
  ``s_end_m``, ``width_m`` and optionally ``offset_m`` (the passage's centre line, to the left of
  the path's when positive); elsewhere the path is unbounded.

Between stations the bounds are linear in ``s``; a passage is a step (its bounds hold on the
closed interval ``[s_start_m, s_end_m]``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from vrs_symbolic.paths._checks import PathError, check_positive, check_real

__all__ = ["Corridor", "PASSAGE_KEYS", "signed_offsets", "wall_points"]

#: The keys of a scenario's ``[[passage]]`` table.
PASSAGE_KEYS = ("s_start_m", "s_end_m", "width_m", "offset_m")


@dataclass(frozen=True, eq=False)
class Corridor:
    """Left and right free distance from a path's centre line along its arc length.

    Parameters
    ----------
    s : array_like, shape (k,)
        Stations (arc length, m), non-decreasing, finite; a repeated station is a step.
    left, right : array_like, shape (k,)
        Free distance to the left / right of the centre line at each station, m (``inf``:
        unbounded; the interval ``[-right, left]`` must be non-empty: ``left + right > 0``).
    length : float
        The path length the stations belong to (m, > 0).
    closed : bool, default False
        The path is a loop: ``s`` is taken modulo ``length``.
    """

    s: np.ndarray
    left: np.ndarray
    right: np.ndarray
    length: float
    closed: bool = False

    def __post_init__(self) -> None:
        length = check_positive(self.length, "length")
        arrays = {}
        for key in ("s", "left", "right"):
            try:
                arr = np.array(getattr(self, key), dtype=float).ravel()
            except (TypeError, ValueError):
                raise PathError(f"{key}: expected an array of numbers, got {getattr(self, key)!r}") from None
            arrays[key] = arr
        s, left, right = arrays["s"], arrays["left"], arrays["right"]
        if not (len(s) == len(left) == len(right)) or len(s) < 1:
            raise PathError(f"s, left, right: expected arrays of one equal length >= 1, got {len(s)}, {len(left)}, {len(right)}")
        bad = np.flatnonzero(~np.isfinite(s))
        if bad.size:
            raise PathError(f"s[{bad[0]}]: expected a finite station, got {s[bad[0]]!r}")
        if np.any(np.diff(s) < 0):
            k = int(np.flatnonzero(np.diff(s) < 0)[0])
            raise PathError(f"s[{k + 1}] = {s[k + 1]!r}: expected non-decreasing stations (previous {s[k]!r})")
        for key, arr in (("left", left), ("right", right)):
            bad = np.flatnonzero(np.isnan(arr) | (arr == -np.inf))
            if bad.size:
                raise PathError(f"{key}[{bad[0]}]: expected a number or inf, got {arr[bad[0]]!r}")
        empty = np.flatnonzero(~(left + right > 0))
        if empty.size:
            k = int(empty[0])
            raise PathError(f"left[{k}] + right[{k}] = {left[k] + right[k]!r} at s = {s[k]!r} m: expected a corridor "
                            "of positive width")
        object.__setattr__(self, "length", length)
        object.__setattr__(self, "closed", bool(self.closed))
        for key, arr in arrays.items():
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)

    # ------------------------------------------------------------------ construction
    @classmethod
    def unbounded(cls, length: float, closed: bool = False) -> "Corridor":
        """No bound anywhere (both sides ``inf``)."""
        return cls(np.array([0.0, float(length)]), np.full(2, np.inf), np.full(2, np.inf), length, closed)

    @classmethod
    def from_widths(cls, s: Any, width: Any, length: float, closed: bool = False, *, offset: Any = 0.0) -> "Corridor":
        """A corridor of total ``width`` (m, > 0) centred ``offset`` (m, to the left) off the line."""
        w = np.asarray(width, dtype=float)
        bad = np.flatnonzero(~(np.isfinite(w) & (w > 0)).ravel())
        if bad.size:
            raise PathError(f"width_m[{bad[0]}]: expected a finite width > 0, got {w.ravel()[bad[0]]!r}")
        off = np.broadcast_to(np.asarray(offset, dtype=float), w.shape)
        return cls(s, off + w / 2, w / 2 - off, length, closed)

    @classmethod
    def from_passages(cls, passages: Sequence[Mapping[str, Any]], length: float, closed: bool = False,
                      *, where: str = "passage") -> "Corridor":
        """The corridor of a scenario's ``[[passage]]`` tables (unbounded outside them).

        Parameters
        ----------
        passages : sequence of mapping
            Tables with ``s_start_m`` (>= 0), ``s_end_m`` (> ``s_start_m``, <= ``length``),
            ``width_m`` (> 0) and optionally ``offset_m`` (centre line of the passage to the
            left of the path's, m; default 0). Passages may not overlap.
        length : float
            The path's length, m.
        closed : bool, default False
        where : str
            Names the tables in messages.

        Raises
        ------
        PathError
            A table that is not a mapping, an unknown or missing key, a value out of range,
            overlapping passages (each named by its 1-based index and key).
        """
        length = check_positive(length, "length")
        if isinstance(passages, Mapping) or not isinstance(passages, Sequence):
            raise PathError(f"{where}: expected a list of [[passage]] tables, got {passages!r}")
        spans = []
        for i, table in enumerate(passages, start=1):
            name = f"{where} {i}"
            if not isinstance(table, Mapping):
                raise PathError(f"{name}: expected a table, got {table!r}")
            unknown = sorted(set(table) - set(PASSAGE_KEYS))
            if unknown:
                raise PathError(f"{name}: unknown key(s) {unknown}; known: {list(PASSAGE_KEYS)}")
            for key in ("s_start_m", "s_end_m", "width_m"):
                if key not in table:
                    raise PathError(f"{name}: missing key {key!r}")
            a = check_real(table["s_start_m"], f"{name} s_start_m")
            b = check_real(table["s_end_m"], f"{name} s_end_m")
            w = check_positive(table["width_m"], f"{name} width_m")
            off = check_real(table.get("offset_m", 0.0), f"{name} offset_m")
            if a < 0 or a > length:
                raise PathError(f"{name} s_start_m: expected 0 <= s_start_m <= {length!r} (the path length), got {a!r}")
            if not (a < b <= length):
                raise PathError(f"{name} s_end_m: expected s_start_m = {a!r} < s_end_m <= {length!r} (the path length), "
                                f"got {b!r}")
            spans.append((a, b, w, off, i))
        spans.sort()
        for (_, b0, _, _, i0), (a1, _, _, _, i1) in zip(spans, spans[1:]):
            if a1 < b0:
                raise PathError(f"{where} {i1} s_start_m = {a1!r}: overlaps {where} {i0} (which ends at s_end_m = {b0!r})")
        s, left, right = [0.0], [np.inf], [np.inf]
        for a, b, w, off, _ in spans:
            s += [a, a, b, b]
            left += [np.inf, off + w / 2, off + w / 2, np.inf]
            right += [np.inf, w / 2 - off, w / 2 - off, np.inf]
        s.append(length)
        left.append(np.inf)
        right.append(np.inf)
        return cls(np.array(s), np.array(left), np.array(right), length, closed)

    # ------------------------------------------------------------------ queries
    @property
    def bounded(self) -> bool:
        """Whether any station has a finite bound."""
        return bool(np.isfinite(self.left).any() or np.isfinite(self.right).any())

    def _local(self, s: Any) -> np.ndarray:
        sv = np.asarray(s, dtype=float)
        if not np.all(np.isfinite(sv)):
            raise PathError(f"s: expected finite arc lengths, got {s!r}")
        return np.mod(sv, self.length) if self.closed else sv

    def _interp(self, values: np.ndarray, s: Any) -> np.ndarray:
        sv = self._local(s)
        flat = np.ravel(sv).astype(float)
        st = self.s
        # between stations linear; next to an inf bound inf (a passage is a step, not a ramp);
        # at a repeated station (a step) the narrower side; beyond the ends the end values
        j = np.clip(np.searchsorted(st, flat, side="right") - 1, 0, max(len(st) - 2, 0))
        if len(st) == 1:
            res = np.full(flat.shape, values[0])
        else:
            s0, s1 = st[j], st[j + 1]
            v0, v1 = values[j], values[j + 1]
            span = np.where(s1 > s0, s1 - s0, 1.0)
            u = np.clip((flat - s0) / span, 0.0, 1.0)
            both = np.isfinite(v0) & np.isfinite(v1)
            with np.errstate(invalid="ignore"):
                lin = np.where(both, v0 + u * (np.where(both, v1, 0.0) - np.where(both, v0, 0.0)), np.inf)
            res = np.where(flat < st[0], values[0], np.where(flat > st[-1], values[-1], lin))
            # exactly at a station (repeated or not): the minimum of the values given there
            at = np.searchsorted(st, flat, side="left")
            hit = (at < len(st)) & (st[np.minimum(at, len(st) - 1)] == flat)
            if hit.any():
                last = np.searchsorted(st, flat[hit], side="right")
                res[hit] = [values[a:b].min() for a, b in zip(at[hit], last)]
        return res.reshape(np.shape(sv)) if np.ndim(sv) else float(res[0])

    def left_at(self, s: Any):
        """Free distance to the left of the centre line at ``s`` (float or array), m."""
        return self._interp(self.left, s)

    def right_at(self, s: Any):
        """Free distance to the right of the centre line at ``s`` (float or array), m."""
        return self._interp(self.right, s)

    def width_at(self, s: Any):
        """``left + right`` at ``s``, m."""
        return self.left_at(s) + self.right_at(s)

    def clearance(self, s: Any, offset: Any, radius: float = 0.0):
        """Distance from a disc of ``radius`` at signed lateral ``offset`` (m, left > 0) to the nearer wall.

        Negative where the disc leaves the corridor; ``inf`` where both sides are unbounded.
        """
        off = np.asarray(offset, dtype=float)
        return np.minimum(self.left_at(s) - off, self.right_at(s) + off) - radius

    def narrowest(self, s_from: float, s_to: float) -> tuple[float, float]:
        """``(min left, min right)`` over the stations in ``[s_from, s_to]`` and at its ends."""
        inside = self.s[(self.s >= s_from) & (self.s <= s_to)]
        probe = np.concatenate([[s_from, s_to], inside])
        return float(np.min(self.left_at(probe))), float(np.min(self.right_at(probe)))

    def bounded_spans(self) -> list[tuple[float, float]]:
        """The ``[s_a, s_b]`` intervals where a side is finite (merged), in path order."""
        fin = np.isfinite(self.left) | np.isfinite(self.right)
        spans: list[tuple[float, float]] = []
        for j in range(len(self.s)):
            if not fin[j]:
                continue
            a = self.s[j]
            if spans and a <= spans[-1][1]:
                continue
            k = j
            while k + 1 < len(self.s) and fin[k + 1]:
                k += 1
            spans.append((float(a), float(self.s[k])))
        return spans


def signed_offsets(path, points: Any, s_guess: Any, window_m: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Arc length and signed lateral offset (left > 0) of ``points`` (k, 2) near arc lengths ``s_guess``.

    Each point is projected on the path's polyline within +-``window_m`` of its guess (numeric,
    for metrics and checks; vectorised over the points).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    guess = np.broadcast_to(np.asarray(s_guess, dtype=float), (len(pts),))
    n = max(int(2 * window_m / max(path.ds, 1e-3)) + 1, 3)
    ss = guess[:, None] + np.linspace(-window_m, window_m, n)[None, :]
    if not path.closed:
        ss = np.clip(ss, 0.0, path.length)
    xy = path.point_at(ss.ravel()).reshape(len(pts), n, 2)
    a, b = xy[:, :-1], xy[:, 1:]
    t = b - a
    L2 = np.sum(t * t, axis=2)
    u = np.clip(np.sum((pts[:, None, :] - a) * t, axis=2) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    q = a + u[..., None] * t
    d2 = np.sum((pts[:, None, :] - q) ** 2, axis=2)
    j = np.argmin(d2, axis=1)
    rows = np.arange(len(pts))
    tj, aj = t[rows, j], a[rows, j]
    cross = tj[:, 0] * (pts[:, 1] - aj[:, 1]) - tj[:, 1] * (pts[:, 0] - aj[:, 0])
    s_out = ss[rows, j] + u[rows, j] * (ss[rows, j + 1] - ss[rows, j])
    return s_out, np.copysign(np.sqrt(d2[rows, j]), cross)


def wall_points(path, corridor, ds: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) each: the left and right walls of ``corridor`` along ``path`` (NaN where unbounded).

    Sampled every ``ds`` (default the path's spacing), offset along the path's left normal.
    """
    step = path.ds if ds is None else float(ds)
    s = np.arange(0.0, path.length + 0.5 * step, step)
    s[-1] = min(s[-1], path.length)
    xy = path.point_at(s)
    tangent = np.gradient(xy, axis=0)
    norm = np.linalg.norm(tangent, axis=1)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) / np.where(norm > 0, norm, 1.0)[:, None]
    left = corridor.left_at(s)
    right = corridor.right_at(s)
    left = np.where(np.isfinite(left), left, np.nan)
    right = np.where(np.isfinite(right), right, np.nan)
    return xy + left[:, None] * normal, xy - right[:, None] * normal
