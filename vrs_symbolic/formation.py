"""Formation: the slots (l_i, th_iF) of the virtual rigid framework, eq (1), and TOML I/O.

A formation file::

    name = "arrow3"
    description = "..."
    [[slot]]
    name = "tip"
    l = 5.0
    theta = 0          # rad; numbers or expressions such as "2*pi/3"
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic._expr import number, shown
from vrs_symbolic.catalog import find_toml, shipped, shipped_folder
from vrs_symbolic.params import ParamError, read_toml

FORMATIONS_DIR = shipped_folder("formation")
#: a slot name: it becomes a column prefix of trajectory.csv (``NAME_x``), so no separators
SLOT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,39}")
#: slot names that would repeat the VRS columns of trajectory.csv (vrs_x, vrs_y, ...)
RESERVED_SLOT_NAMES = frozenset({"vrs"})
_TOP_KEYS = ("description", "name", "slot")
_SLOT_KEYS = ("l", "name", "theta")


@dataclass(frozen=True)
class Formation:
    """Named slots of the virtual rigid structure.

    Parameters
    ----------
    names : tuple of str
        One name per module, unique.
    l : tuple of float
        Distance of each slot from the VRS centre O_F, m (>= 0).
    theta : tuple of float
        Polar angle of each slot in the VRS frame, rad (eq (1)).
    """

    names: tuple[str, ...]
    l: tuple[float, ...]
    theta: tuple[float, ...]
    name: str = "formation"
    description: str = ""

    def __post_init__(self) -> None:
        n = len(self.names)
        if n < 1:
            raise ParamError(f"formation {self.name!r}: expected at least one module, got {n}")
        if len(self.l) != n or len(self.theta) != n:
            raise ParamError(
                f"formation {self.name!r}: names, l and theta must have the same length, got {n}, {len(self.l)}, {len(self.theta)}"
            )
        for slot_name in self.names:
            if not isinstance(slot_name, str) or not SLOT_NAME.fullmatch(slot_name):
                raise ParamError(f"formation {self.name!r}: slot name {shown(slot_name)} is not allowed; expected a letter "
                                 "then up to 39 letters, digits, '_' or '-' (it names columns of trajectory.csv)")
            if slot_name.lower() in RESERVED_SLOT_NAMES:
                raise ParamError(f"formation {self.name!r}: slot name {slot_name!r} is reserved (the VRS columns of "
                                 f"trajectory.csv); reserved: {sorted(RESERVED_SLOT_NAMES)}")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise ParamError(f"formation {self.name!r}: duplicate slot name(s) {dup}")
        for i, (li, ti) in enumerate(zip(self.l, self.theta)):
            if not (math.isfinite(li) and math.isfinite(ti)):
                raise ParamError(f"formation {self.name!r}: slot {self.names[i]!r} has non-finite l={li!r} or theta={ti!r}")
            if li < 0:
                raise ParamError(f"formation {self.name!r}: slot {self.names[i]!r} has l={li!r}; expected l >= 0")
        pos = self.slot_positions()
        for i in range(n):
            for j in range(i):
                if np.hypot(*(pos[i] - pos[j])) < 1e-6:
                    raise ParamError(
                        f"formation {self.name!r}: slots {self.names[j]!r} and {self.names[i]!r} are at the same position {pos[i].round(6).tolist()}"
                    )

    @property
    def n_modules(self) -> int:
        return len(self.names)

    def slots(self) -> np.ndarray:
        """(2, N) array of (l_i, th_iF): the ``slot`` input of ``module_reference``, mapped."""
        return np.array([self.l, self.theta], dtype=float)

    def slot_positions(self) -> np.ndarray:
        # eq (1), numeric, for checks and plots only
        l, th = np.asarray(self.l), np.asarray(self.theta)
        return np.stack([l * np.cos(th), l * np.sin(th)], axis=1)

    def poses_in_slots(self, q_F, heading: str = "vrs") -> np.ndarray:
        """(N, 3) poses of modules sitting in their slots of a VRS at ``q_F``, heading as the VRS."""
        x, y, th = (float(v) for v in q_F)
        c, s = math.cos(th), math.sin(th)
        p = self.slot_positions()
        return np.column_stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1], np.full(len(p), th)])

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "<dict>") -> "Formation":
        if not isinstance(data, dict):
            raise ParamError(f"{source}: expected a TOML table, got {type(data).__name__}")
        unknown_top = sorted(set(data) - set(_TOP_KEYS))
        if unknown_top:
            raise ParamError(f"{source}: unknown key(s) {unknown_top}; known: {list(_TOP_KEYS)}")
        slots = data.get("slot")
        if not isinstance(slots, list) or not slots:
            raise ParamError(f"{source}: expected at least one [[slot]] table, got {shown(slots)}")
        names, ls, ths = [], [], []
        for i, slot in enumerate(slots):
            where = f"{source} slot {i + 1}"
            if not isinstance(slot, dict):
                raise ParamError(f"{where}: expected a [[slot]] table, got {shown(slot)}")
            unknown = sorted(set(slot) - {"name", "l", "theta"})
            if unknown:
                raise ParamError(f"{where}: unknown key(s) {unknown}; known: {list(_SLOT_KEYS)}")
            for key in ("l", "theta"):
                if key not in slot:
                    raise ParamError(f"{where}: missing key {key!r}")
            slot_name = slot.get("name", f"m{i + 1}")
            if not isinstance(slot_name, str):
                raise ParamError(f"{where} name: expected a string, got {shown(slot_name)}")
            names.append(slot_name)
            ls.append(number(slot["l"], where=f"{where} l"))
            ths.append(number(slot["theta"], where=f"{where} theta"))
        return cls(tuple(names), tuple(ls), tuple(ths), name=str(data.get("name", FsPath(source).stem)),
                   description=str(data.get("description", "")))

    def to_toml(self) -> str:
        lines = [f'name = "{self.name}"', f'description = "{self.description}"', ""]
        for n, li, ti in zip(self.names, self.l, self.theta):
            lines += ["[[slot]]", f'name = "{n}"', f"l = {li!r}", f"theta = {ti!r}", ""]
        return "\n".join(lines)


def known_formations() -> list[str]:
    return shipped("formation")


def load_formation(name_or_path: str | os.PathLike) -> Formation:
    """Load a formation by name (``arrow3``, ``cross9``, ...) or from a TOML file."""
    path = find_toml("formation", name_or_path)
    return Formation.from_dict(read_toml(path, "formation"), source=str(path))
