"""Formation: the slots (l_i, th_iF) of the virtual rigid framework, eq (1), and TOML I/O.

A formation file::

    name = "arrow3"
    description = "..."
    [[slot]]
    name = "tip"
    l = 5.0
    theta = 0          # rad; numbers or expressions such as "2*pi/3"
    [[link]]           # optional: a physical connector between two modules (Link)
    a = "tip"
    b = "left"
    stiffness_n_per_m = 20000.0
    damping_ns_per_m = 800.0
    # attach_a = [x, y], attach_b = [x, y]: body-frame points (default: the module centres)
    # rest_length_m (default: the points' distance with the modules in their slots)
    # rot_stiffness_nm_per_rad = 0.0 (free revolute joints), force_limit_n = ... (optional: breaks above it)
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic._expr import number, shown, vector
from vrs_symbolic.catalog import find_toml, shipped_folder
from vrs_symbolic.params import ParamError, read_toml

FORMATIONS_DIR = shipped_folder("formation")
#: a slot name: it becomes a column prefix of trajectory.csv (``NAME_x``), so no separators
SLOT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,39}")
#: slot names that would repeat the VRS columns of trajectory.csv (vrs_x, vrs_y, ...)
RESERVED_SLOT_NAMES = frozenset({"vrs"})
_TOP_KEYS = ("description", "footprint_radius_m", "link", "name", "slot")
#: Default radius of a module's footprint (a disc about its centre), m: the deformation planner
#: keeps it inside a corridor. Tracked modules 1 m apart in cross9: 0.3 m leaves 0.4 m between them.
DEFAULT_FOOTPRINT_RADIUS_M = 0.3
_SLOT_KEYS = ("l", "name", "theta")

#: The keys of a ``[[link]]`` table.
LINK_KEYS = ("a", "b", "attach_a", "attach_b", "rest_length_m", "stiffness_n_per_m", "damping_ns_per_m",
             "rot_stiffness_nm_per_rad", "force_limit_n", "joint_limit_rad")


def _finite(value, where: str, *, positive: bool = False) -> float:
    out = number(value, where=where)
    if (out <= 0) if positive else (out < 0):
        raise ParamError(f"{where}: expected a number {'> 0' if positive else '>= 0'}, got {value!r}")
    return out


@dataclass(frozen=True)
class Link:
    """A physical connector between modules ``a`` and ``b``: compliant revolute joints.

    A connector of rest length ``rest_length_m`` joins two attachment points, one fixed in
    each module's body frame, through a revolute joint at each end; a spring-damper acts on the
    separation of the two points (rest length 0: a single compliant pin), see
    :mod:`vrs_symbolic.symbolic.links`.

    Parameters
    ----------
    a, b : str
        Slot names of the two modules (distinct).
    attach_a, attach_b : (float, float)
        Attachment points in the body frames of ``a`` and ``b`` (x forward, y left), m.
    rest_length_m : float
        Length of the unloaded connector between the two attachment points, m (>= 0).
    stiffness_n_per_m : float
        Translational stiffness of the joint, N/m (> 0).
    damping_ns_per_m : float
        Translational damping, N s/m (>= 0).
    rot_stiffness_nm_per_rad : float
        Stiffness about the vertical axis against the relative heading, N m/rad (0: free joint,
        as in the paper).
    force_limit_n : float or None
        Breaking strength, N: the simulator breaks the link at the first control instant its force
        magnitude exceeds this, and it carries no force for the rest of the run
        (:class:`vrs_symbolic.sim.linked.Breakaway`); None: unbreakable.
    joint_limit_rad : float or None
        Travel of the revolute joints: the connector may turn at most this far (rad, > 0) from
        its direction in the nominal formation, relative to the modules (the deformation
        planner's limit; the plant does not model a stop); None: free.
    """

    a: str
    b: str
    attach_a: tuple[float, float]
    attach_b: tuple[float, float]
    rest_length_m: float
    stiffness_n_per_m: float
    damping_ns_per_m: float
    rot_stiffness_nm_per_rad: float = 0.0
    force_limit_n: float | None = None
    joint_limit_rad: float | None = None

    def __post_init__(self) -> None:
        where = f"link {self.a}-{self.b}"
        if self.joint_limit_rad is not None:
            object.__setattr__(self, "joint_limit_rad", _finite(self.joint_limit_rad, f"{where} joint_limit_rad", positive=True))
        if self.a == self.b:
            raise ParamError(f"{where}: a and b must be different modules, got {self.a!r} twice")
        for key in ("attach_a", "attach_b"):
            value = tuple(float(v) for v in getattr(self, key))
            if len(value) != 2 or not all(math.isfinite(v) for v in value):
                raise ParamError(f"{where} {key}: expected two finite numbers, got {getattr(self, key)!r}")
            object.__setattr__(self, key, value)
        object.__setattr__(self, "rest_length_m", _finite(self.rest_length_m, f"{where} rest_length_m"))
        object.__setattr__(self, "stiffness_n_per_m", _finite(self.stiffness_n_per_m, f"{where} stiffness_n_per_m", positive=True))
        object.__setattr__(self, "damping_ns_per_m", _finite(self.damping_ns_per_m, f"{where} damping_ns_per_m"))
        object.__setattr__(self, "rot_stiffness_nm_per_rad",
                           _finite(self.rot_stiffness_nm_per_rad, f"{where} rot_stiffness_nm_per_rad"))
        if self.force_limit_n is not None:
            object.__setattr__(self, "force_limit_n", _finite(self.force_limit_n, f"{where} force_limit_n", positive=True))

    @property
    def label(self) -> str:
        """``a-b``, the link's name in metrics and CSV columns."""
        return f"{self.a}-{self.b}"

    def parameter_vector(self) -> np.ndarray:
        """The link's column of the ``links`` input of the linked plant (``LINK_PARAMETERS`` layout)."""
        from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS

        values = {"ax": self.attach_a[0], "ay": self.attach_a[1], "bx": self.attach_b[0], "by": self.attach_b[1],
                  "L0": self.rest_length_m, "k": self.stiffness_n_per_m, "c": self.damping_ns_per_m, "k_rot": self.rot_stiffness_nm_per_rad,
                  "f_max": math.inf if self.force_limit_n is None else self.force_limit_n}
        return np.array([values[e] for e in LINK_PARAMETERS.entries], dtype=float)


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
    name : str, default "formation"
        Formation name.
    description : str, default ""
        One line on what it is.
    links : tuple of Link, default ()
        The physical connectors.
    footprint_radius_m : float, default 0.3
        Radius of a module's footprint (a disc about its centre), m: what the deformation
        planner keeps inside a corridor (TOML key ``footprint_radius_m``).

    Examples
    --------
    >>> from vrs_symbolic import Formation
    >>> line = Formation(names=("lead", "tail"), l=(0.0, 1.5), theta=(0.0, 3.141592653589793))
    >>> line.n_modules
    2
    """

    names: tuple[str, ...]
    l: tuple[float, ...]
    theta: tuple[float, ...]
    name: str = "formation"
    description: str = ""
    links: tuple[Link, ...] = ()
    footprint_radius_m: float = DEFAULT_FOOTPRINT_RADIUS_M

    def with_link_stiffness_scaled(self, factor: float) -> "Formation":
        """A copy whose links' translational stiffness is multiplied by ``factor`` (> 0).

        Parameters
        ----------
        factor : float
            The multiplier (1: this formation itself).

        Returns
        -------
        Formation
        """
        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not (math.isfinite(factor) and factor > 0):
            raise ParamError(f"factor: expected a finite number > 0, got {factor!r}")
        if factor == 1.0 or not self.links:
            return self
        links = tuple(dataclasses.replace(k, stiffness_n_per_m=k.stiffness_n_per_m * factor) for k in self.links)
        return dataclasses.replace(self, links=links)
    def __post_init__(self) -> None:
        r = self.footprint_radius_m
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and r > 0):
            raise ParamError(f"formation {self.name!r}: footprint_radius_m: expected a finite number > 0 (m), got {r!r}")
        n = len(self.names)
        if n < 1:
            raise ParamError(f"formation {self.name!r}: expected at least one module, got {n}")
        from vrs_symbolic.limits import check_formation_size

        check_formation_size(f"formation {self.name!r}", n, len(self.links or ()))  # the linked plant grows as N x L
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
        seen = set()
        for link in self.links:
            if not isinstance(link, Link):
                raise ParamError(f"formation {self.name!r}: links: expected Link objects, got {link!r}")
            for end in (link.a, link.b):
                if end not in self.names:
                    raise ParamError(f"formation {self.name!r}: link {link.label}: no module {end!r}; modules: {list(self.names)}")
            pair = frozenset((link.a, link.b))
            if pair in seen:
                raise ParamError(f"formation {self.name!r}: duplicate link between {link.a!r} and {link.b!r}")
            seen.add(pair)

    @property
    def n_links(self) -> int:
        return len(self.links)

    def link_pairs(self) -> tuple[tuple[int, int], ...]:
        """(index of a, index of b) of each link: the structure of the linked plant."""
        return tuple((self.names.index(k.a), self.names.index(k.b)) for k in self.links)

    def link_parameters(self) -> np.ndarray:
        """(8, L) the ``links`` input of the linked plant, one column per link (``LINK_PARAMETERS``)."""
        from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS

        return np.array([k.parameter_vector() for k in self.links], dtype=float).reshape(-1, LINK_PARAMETERS.size).T

    def slot_separation(self, a: str, b: str, attach_a, attach_b) -> float:
        """Distance between two attachment points when both modules sit in their slots, m.

        A module in its slot heads as the VRS, so its body frame is the VRS frame shifted to
        the slot: the points are at p_aF + r_a and p_bF + r_b in the VRS frame.
        """
        pos = self.slot_positions()
        d = pos[self.names.index(b)] + np.asarray(attach_b, float) - pos[self.names.index(a)] - np.asarray(attach_a, float)
        return float(np.hypot(*d))

    def without_links(self) -> "Formation":
        """The same slots with no links (independent modules)."""
        return Formation(self.names, self.l, self.theta, name=self.name, description=self.description,
                         footprint_radius_m=self.footprint_radius_m)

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
        unknown_top = sorted(set(data) - set(_TOP_KEYS))
        if unknown_top:
            raise ParamError(f"{source}: unknown key(s) {unknown_top}; known: {list(_TOP_KEYS)}")
        name = str(data.get("name", FsPath(source).stem))
        slotted = cls(tuple(names), tuple(ls), tuple(ths), name=name, description=str(data.get("description", "")))
        raw_links = data.get("link", [])
        if not isinstance(raw_links, list):
            raise ParamError(f"{source}: link: expected [[link]] tables, got {raw_links!r}")
        links = [_link_from_dict(slotted, raw, f"{source} link {i + 1}") for i, raw in enumerate(raw_links)]
        radius = (number(data["footprint_radius_m"], where=f"{source} footprint_radius_m") if "footprint_radius_m" in data
                  else DEFAULT_FOOTPRINT_RADIUS_M)
        return cls(slotted.names, slotted.l, slotted.theta, name=name, description=slotted.description, links=tuple(links),
                   footprint_radius_m=radius)

    def to_toml(self) -> str:
        lines = [f'name = "{self.name}"', f'description = "{self.description}"']
        if self.footprint_radius_m != DEFAULT_FOOTPRINT_RADIUS_M:
            lines.append(f"footprint_radius_m = {self.footprint_radius_m!r}")
        lines.append("")
        for n, li, ti in zip(self.names, self.l, self.theta):
            lines += ["[[slot]]", f'name = "{n}"', f"l = {li!r}", f"theta = {ti!r}", ""]
        for k in self.links:
            lines += ["[[link]]", f'a = "{k.a}"', f'b = "{k.b}"', f"attach_a = [{k.attach_a[0]!r}, {k.attach_a[1]!r}]",
                      f"attach_b = [{k.attach_b[0]!r}, {k.attach_b[1]!r}]", f"rest_length_m = {k.rest_length_m!r}",
                      f"stiffness_n_per_m = {k.stiffness_n_per_m!r}",
                      f"damping_ns_per_m = {k.damping_ns_per_m!r}", f"rot_stiffness_nm_per_rad = {k.rot_stiffness_nm_per_rad!r}"]
            if k.force_limit_n is not None:
                lines.append(f"force_limit_n = {k.force_limit_n!r}")
            if k.joint_limit_rad is not None:
                lines.append(f"joint_limit_rad = {k.joint_limit_rad!r}")
            lines.append("")
        return "\n".join(lines)


def _link_from_dict(formation: Formation, raw, where: str) -> Link:
    """One ``[[link]]`` table of ``formation``'s file (unknown keys and missing modules are errors)."""
    if not isinstance(raw, dict):
        raise ParamError(f"{where}: expected a table, got {raw!r}")
    unknown = sorted(set(raw) - set(LINK_KEYS))
    if unknown:
        raise ParamError(f"{where}: unknown key(s) {unknown}; known: {sorted(LINK_KEYS)}")
    for key in ("a", "b", "stiffness_n_per_m", "damping_ns_per_m"):
        if key not in raw:
            raise ParamError(f"{where}: missing key {key!r}")
    a, b = raw["a"], raw["b"]
    for key, end in (("a", a), ("b", b)):
        if not isinstance(end, str) or end not in formation.names:
            raise ParamError(f"{where} {key}: no module {end!r} in formation {formation.name!r}; modules: {list(formation.names)}")
    if a == b:
        raise ParamError(f"{where}: a and b must be different modules, got {a!r} twice")
    # default: the module centres (on the line between the slots), a connector as long as the slots are apart
    attach = {key: tuple(vector(raw[key], 2, where=f"{where} {key}")) if key in raw else (0.0, 0.0)
              for key in ("attach_a", "attach_b")}
    rest = (number(raw["rest_length_m"], where=f"{where} rest_length_m") if "rest_length_m" in raw
            else formation.slot_separation(a, b, attach["attach_a"], attach["attach_b"]))
    limit = raw.get("force_limit_n")
    joint = raw.get("joint_limit_rad")
    return Link(a, b, attach["attach_a"], attach["attach_b"], rest_length_m=rest,
                stiffness_n_per_m=number(raw["stiffness_n_per_m"], where=f"{where} stiffness_n_per_m"),
                damping_ns_per_m=number(raw["damping_ns_per_m"], where=f"{where} damping_ns_per_m"),
                rot_stiffness_nm_per_rad=number(raw.get("rot_stiffness_nm_per_rad", 0.0), where=f"{where} rot_stiffness_nm_per_rad"),
                force_limit_n=None if limit is None else number(limit, where=f"{where} force_limit_n"),
                joint_limit_rad=None if joint is None else number(joint, where=f"{where} joint_limit_rad"))


def load_formation(name_or_path: str | os.PathLike) -> Formation:
    """Load a formation by name (``arrow3``, ``cross9``, ...) or from a TOML file.

    Parameters
    ----------
    name_or_path : str or path-like
        A shipped formation name (``vrs list formation``) or a formation TOML file.

    Returns
    -------
    Formation
        The slots, checked.
    """
    path = find_toml("formation", name_or_path)
    return Formation.from_dict(read_toml(path, "formation"), source=str(path))
