"""A slot schedule: the formation's slots as functions of the VRS arc length s (numeric).

:class:`SlotSchedule` holds, for one or more windows of arc length, the slot positions
p_iF = (x, y) (VRS frame) of every module at stations s_0 < ... < s_K; outside the windows the
slots are the formation's. Between stations each coordinate is a clamped cubic spline (C2,
zero slope at both ends of a window, where the planner holds the nominal shape), so the slot
and its first two derivatives along s exist everywhere. :meth:`SlotSchedule.slots_at` gives
the rows of ``frames.MOVING_SLOT_ROWS`` (l, th and their time derivatives) that the linked
loop's moving-slot reference takes, through the CasADi Function
:func:`vrs_symbolic.symbolic.deformation.scheduled_slot_function` (the one ``vrs plan --export-c``
writes as C; a slot within 1e-9 m of the VRS centre is held there).

File (``vrs plan --out slots.toml``)::

    formation = "cross9"
    footprint_radius_m = 0.3
    [[window]]
    stations_m = [ ... ]
    [[window.module]]
    name = "centre"
    x_m = [ ... ]
    y_m = [ ... ]
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping

import casadi as ca
import numpy as np

from vrs_symbolic.params import ParamError, atomic_write_text, read_toml

__all__ = ["ScheduleWindow", "SlotSchedule", "load_schedule"]



@dataclass(frozen=True, eq=False)
class ScheduleWindow:
    """Slot positions (VRS frame) of N modules at K stations of arc length.

    Parameters
    ----------
    stations : (K,) array
        Increasing arc lengths, m (K >= 4).
    x, y : (N, K) arrays
        Slot positions, m.
    """

    stations: np.ndarray
    x: np.ndarray
    y: np.ndarray
    kappa: np.ndarray | None = None  # signed path curvature at the stations, 1/m (what the planner used)
    vrs_speed_mps: float | None = None  # the VRS slowed to this through the window (None: not slowed)
    _splines: tuple = field(default=(), repr=False)

    def __post_init__(self) -> None:
        s = np.asarray(self.stations, float).ravel()
        x, y = np.atleast_2d(np.asarray(self.x, float)), np.atleast_2d(np.asarray(self.y, float))
        if len(s) < 4 or not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0):
            raise ParamError(f"stations_m: expected at least 4 finite, increasing arc lengths, got {s.tolist()[:8]}...")
        if x.shape != y.shape or x.shape[1] != len(s):
            raise ParamError(f"x_m, y_m: expected one value per station ({len(s)}), got shapes {x.shape}, {y.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ParamError("x_m, y_m: expected finite slot positions")
        from scipy.interpolate import CubicSpline  # here: scipy.interpolate takes 0.3-1.5 s to import (issue 23)

        splines = tuple(CubicSpline(s, np.stack([x[i], y[i]], axis=1), bc_type="clamped") for i in range(x.shape[0]))
        kappa = None
        if self.kappa is not None:
            kappa = np.asarray(self.kappa, float).ravel()
            if kappa.shape != s.shape or not np.all(np.isfinite(kappa)):
                raise ParamError(f"kappa_per_m: expected {len(s)} finite curvatures, one per station, got {kappa.tolist()[:8]}")
        if self.vrs_speed_mps is not None and not (math.isfinite(self.vrs_speed_mps) and self.vrs_speed_mps > 0):
            raise ParamError(f"vrs_speed_mps: expected a speed > 0 (m/s), got {self.vrs_speed_mps!r}")
        for key, value in (("stations", s), ("x", x), ("y", y), ("kappa", kappa), ("_splines", splines)):
            object.__setattr__(self, key, value)

    @property
    def s_start(self) -> float:
        return float(self.stations[0])

    @property
    def s_end(self) -> float:
        return float(self.stations[-1])

    def coefficients(self, module: int) -> tuple[np.ndarray, np.ndarray]:
        """(4, K-1) each: the cubic coefficients of x and y of ``module`` (the ``scheduled_slot`` inputs)."""
        c = self._splines[module].c  # (4, K-1, 2)
        return np.ascontiguousarray(c[:, :, 0]), np.ascontiguousarray(c[:, :, 1])

    def positions(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 2) each: p, dp/ds, d2p/ds2 at ``s`` (inside the window)."""
        p = np.array([sp(s) for sp in self._splines])
        dp = np.array([sp(s, 1) for sp in self._splines])
        ddp = np.array([sp(s, 2) for sp in self._splines])
        return p, dp, ddp


@functools.lru_cache(maxsize=None)
def _scheduled_slot(n_stations: int) -> ca.Function:
    from vrs_symbolic.symbolic.deformation import scheduled_slot_function

    return scheduled_slot_function(n_stations)


@dataclass(frozen=True, eq=False)
class SlotSchedule:
    """The slots of a formation along the VRS arc length: nominal outside the windows.

    Parameters
    ----------
    names : tuple of str
        The formation's module names, in its order.
    nominal : (N, 2) array
        The formation's slot positions (eq (1)), m.
    windows : tuple of ScheduleWindow
        Non-overlapping, in arc-length order.
    meta : mapping
        What produced it (formation, footprint radius, margin, speeds, solver figures).
    """

    names: tuple[str, ...]
    nominal: np.ndarray
    windows: tuple[ScheduleWindow, ...]
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        nom = np.asarray(self.nominal, float).reshape(-1, 2)
        if nom.shape[0] != len(self.names):
            raise ParamError(f"nominal: expected {len(self.names)} slot positions, got {nom.shape[0]}")
        for w in self.windows:
            if w.x.shape[0] != len(self.names):
                raise ParamError(f"window at s = {w.s_start:g} m: expected {len(self.names)} modules, got {w.x.shape[0]}")
        for a, b in zip(self.windows, self.windows[1:]):
            if b.s_start < a.s_end:
                raise ParamError(f"windows: the window starting at s = {b.s_start:g} m overlaps the one ending at {a.s_end:g} m")
        object.__setattr__(self, "nominal", nom)

    @classmethod
    def of_formation(cls, formation, windows=(), meta=None) -> "SlotSchedule":
        return cls(tuple(formation.names), formation.slot_positions(), tuple(windows), dict(meta or {}))

    def window_at(self, s: float):
        for w in self.windows:
            if w.s_start <= s <= w.s_end:
                return w
        return None

    def speed_limit_function(self, pursuit):
        """``s -> speed or None``: the VRS speed limit of the slowed windows (None: no window is slowed).

        A slowed window's speed holds from 1.5 times the braking distance (v_max^2 - v^2) / (2 a_stop),
        plus 2 m, before it to its end (the speed PID settles on the new set-point exponentially;
        ``pursuit``: the gain set's PursuitGains).
        """
        slowed = [(w.s_start - 1.5 * max(pursuit.v_max**2 - w.vrs_speed_mps**2, 0.0) / (2 * pursuit.a_stop) - 2.0, w.s_end,
                   w.vrs_speed_mps) for w in self.windows if w.vrs_speed_mps is not None]
        if not slowed:
            return None

        def limit(s: float):
            inside = [v for a, b, v in slowed if a <= s <= b]
            return min(inside) if inside else None

        return limit

    def positions_at(self, s: float) -> np.ndarray:
        """(N, 2) slot positions (VRS frame) at arc length ``s``."""
        w = self.window_at(s)
        return self.nominal.copy() if w is None else w.positions(s)[0]

    def slots_at(self, s: float, s_dot: float, s_ddot: float = 0.0) -> np.ndarray:
        """(6, N) moving slots at ``s`` (rows ``frames.MOVING_SLOT_ROWS``: l, th and their time derivatives).

        ``s_dot``, ``s_ddot``: the VRS's progress rate and its derivative (time derivatives by the
        chain rule). A slot at the VRS centre stays there (l = 0, its nominal th, no rates).
        """
        N = len(self.names)
        nominal_polar = np.stack([np.hypot(self.nominal[:, 0], self.nominal[:, 1]),
                                  np.arctan2(self.nominal[:, 1], self.nominal[:, 0])])
        out = np.zeros((6, N))
        out[:2] = nominal_polar
        w = self.window_at(s)
        if w is None:
            return out
        f = _scheduled_slot(len(w.stations))
        for i in range(N):
            cx, cy = w.coefficients(i)
            out[:, i] = np.array(f(s, s_dot, s_ddot, w.stations, cx, cy, nominal_polar[1, i])).ravel()
        return out

    # ------------------------------------------------------------------ file
    def to_toml(self) -> str:
        def arr(v):
            return "[" + ", ".join(repr(float(x)) for x in v) + "]"

        lines = ["# slot schedule written by vrs plan: slot positions (VRS frame, m) at stations of arc length"]
        for k, v in self.meta.items():
            if isinstance(v, bool):
                lines.append(f"{k} = {'true' if v else 'false'}")
            elif isinstance(v, (int, float)):
                lines.append(f"{k} = {float(v)!r}" if isinstance(v, float) else f"{k} = {v}")
            elif isinstance(v, str):
                lines.append(f"{k} = {json.dumps(v)}")  # a TOML basic string (quotes, backslashes escaped)
        lines.append(f"modules = [{', '.join(repr(n).replace(chr(39), chr(34)) for n in self.names)}]")
        lines.append(f"nominal_x_m = {arr(self.nominal[:, 0])}")
        lines.append(f"nominal_y_m = {arr(self.nominal[:, 1])}")
        for w in self.windows:
            lines += ["", "[[window]]", f"stations_m = {arr(w.stations)}"]
            if w.kappa is not None:
                lines.append(f"kappa_per_m = {arr(w.kappa)}")
            if w.vrs_speed_mps is not None:
                lines.append(f"vrs_speed_mps = {float(w.vrs_speed_mps)!r}")
            for i, n in enumerate(self.names):
                lines += ["[[window.module]]", f'name = "{n}"', f"x_m = {arr(w.x[i])}", f"y_m = {arr(w.y[i])}"]
        return "\n".join(lines) + "\n"

    def save(self, file: str | os.PathLike) -> None:
        """Write the schedule TOML atomically."""
        atomic_write_text(file, self.to_toml())

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<dict>") -> "SlotSchedule":
        for key in ("modules", "nominal_x_m", "nominal_y_m"):
            if key not in data:
                raise ParamError(f"{source}: missing key {key!r} (a slot schedule written by vrs plan)")
        names = data["modules"]
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise ParamError(f"{source} modules: expected a list of module names, got {names!r}")
        nominal = np.column_stack([np.asarray(data["nominal_x_m"], float), np.asarray(data["nominal_y_m"], float)])
        windows = []
        for j, w in enumerate(data.get("window", []), start=1):
            where = f"{source} window {j}"
            mods = w.get("module", [])
            if [m.get("name") for m in mods] != names:
                raise ParamError(f"{where}: expected one [[window.module]] per module in the order {names}, got "
                                 f"{[m.get('name') for m in mods]}")
            try:
                windows.append(ScheduleWindow(np.asarray(w["stations_m"], float), np.array([m["x_m"] for m in mods], float),
                                              np.array([m["y_m"] for m in mods], float), w.get("kappa_per_m"),
                                              w.get("vrs_speed_mps")))
            except (KeyError, ValueError) as exc:
                raise ParamError(f"{where}: {exc}") from None
        meta = {k: v for k, v in data.items() if k not in ("modules", "nominal_x_m", "nominal_y_m", "window")}
        return cls(tuple(names), nominal, tuple(windows), meta)

    def check_formation(self, formation, *, where: str = "schedule") -> None:
        """ParamError unless the schedule was made for ``formation``'s modules and slots."""
        if tuple(formation.names) != self.names:
            raise ParamError(f"{where}: made for modules {list(self.names)}, the formation {formation.name!r} has "
                             f"{list(formation.names)}")
        if not np.allclose(formation.slot_positions(), self.nominal, atol=1e-9):
            raise ParamError(f"{where}: its nominal slots differ from formation {formation.name!r}'s")


def load_schedule(file: str | os.PathLike) -> SlotSchedule:
    """Read a slot schedule TOML (written by ``vrs plan``)."""
    return SlotSchedule.from_dict(read_toml(file, "slot schedule"), source=str(file))
