"""Named layouts of the state and signal vectors of the closed loop.

Every vector that crosses a Function boundary (plant state, controller state, reference state,
VRS state, the per-module state the tuner unrolls) has one :class:`Layout` here, and code
reaches its entries by name (``ASMC_STATE.unpack(c).z``, ``PLANT_STATE.slice("q")``), never by
position. Parameter vectors (gains, model) are laid out by their dataclasses in
:mod:`vrs_symbolic.param_blocks` (``ParamBlock.layout()``), which :meth:`Layout.of_block` wraps.

A layout holds no numbers of a scenario; it works on CasADi SX/MX/DM and on numpy arrays
(entries along the first axis, so a ``(size, N)`` block holds one column per module).
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

__all__ = [
    "Layout",
    "PLANT_STATE",
    "ASMC_STATE",
    "PID_STATE",
    "BASELINE_STATE",
    "REFERENCE_STATE",
    "FORCE",
    "MEASUREMENT_NOISE",
    "VRS_STATE",
    "SPEED_PID_STATE",
    "TORQUES",
    "LINK_PARAMETERS",
    "LINKED_PLANT_STATE",
    "ADMITTED_REFERENCE_STATE",
]


class Layout:
    """An ordered list of named scalar entries, with named contiguous groups.

    Parameters
    ----------
    name : str
        Name of the vector (its Function port name, e.g. ``"ctrl_state"``).
    entries : sequence of str
        The scalar entries, in vector order.
    groups : mapping of str to (str, str), optional
        Named contiguous ranges ``(first, last)`` of entries, e.g. ``{"q": ("x", "th")}``.
    """

    def __init__(self, name: str, entries: Sequence[str], groups: Mapping[str, tuple[str, str]] | None = None):
        entries = tuple(entries)
        if len(set(entries)) != len(entries):
            raise ValueError(f"Layout {name!r}: entries must be unique, got {entries}")
        self.name = name
        self.entries = entries
        self._slices: dict[str, slice] = {e: slice(i, i + 1) for i, e in enumerate(entries)}
        for group, (first, last) in (groups or {}).items():
            if group in self._slices:
                raise ValueError(f"Layout {name!r}: group {group!r} clashes with an entry or group of that name")
            a, b = self.index(first), self.index(last)
            if b < a:
                raise ValueError(f"Layout {name!r}: group {group!r} runs from {first!r} to {last!r}, backwards")
            self._slices[group] = slice(a, b + 1)
        self.groups = {g: (f, l) for g, (f, l) in (groups or {}).items()}

    # ---- description ------------------------------------------------------------------------
    @classmethod
    def of_block(cls, block) -> "Layout":
        """The layout of a :class:`vrs_symbolic.params.ParamBlock` subclass (its field order)."""
        return cls(block.__name__, block.layout())

    @property
    def size(self) -> int:
        """Number of scalar entries."""
        return len(self.entries)

    def __len__(self) -> int:
        return self.size

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, {list(self.entries)})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Layout) and (self.name, self.entries, self.groups) == (other.name, other.entries, other.groups)

    def __hash__(self) -> int:
        return hash((self.name, self.entries))

    def index(self, entry: str) -> int:
        """Position of a scalar entry."""
        try:
            return self.entries.index(entry)
        except ValueError:
            raise KeyError(f"{self.name}: no entry {entry!r}; entries: {list(self.entries)}") from None

    def slice(self, name: str) -> slice:
        """The rows of an entry or group."""
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(f"{self.name}: no entry or group {name!r}; known: {list(self._slices)}") from None

    # ---- symbolic and numeric access --------------------------------------------------------
    def unpack(self, vector) -> SimpleNamespace:
        """Entries and groups of ``vector`` (CasADi column or numpy array, rows first) by name."""
        casadi = _is_casadi(vector)
        n = vector.size1() if casadi else np.shape(vector)[0]
        if n != self.size:
            raise ValueError(f"{self.name}: expected {self.size} rows {list(self.entries)}, got {n}")
        # casadi's single index is linear (column-major): take rows explicitly for N-column blocks
        return SimpleNamespace(**{k: vector[s, :] if casadi else vector[s] for k, s in self._slices.items()})

    def pack(self, **parts):
        """Concatenate named parts (entries or groups covering the layout exactly once) in order."""
        covered, pieces = [], []
        for name, s in sorted(((k, self.slice(k)) for k in parts), key=lambda kv: kv[1].start):
            covered.extend(range(s.start, s.stop))
            pieces.append(parts[name])
        if covered != list(range(self.size)):
            raise ValueError(f"{self.name}.pack: parts {sorted(parts)} do not cover {list(self.entries)} exactly once")
        return ca.vertcat(*pieces)

    def sym(self, kind=ca.SX, columns: int = 1):
        """A symbol of this layout's size (``columns`` for one column per module)."""
        return kind.sym(self.name, self.size, columns)

    def zeros(self, columns: int | None = None) -> np.ndarray:
        """A numpy zero vector (or ``(size, columns)`` block)."""
        return np.zeros(self.size if columns is None else (self.size, columns))


def _is_casadi(x) -> bool:
    return isinstance(x, (ca.SX, ca.MX, ca.DM))


#: One module's plant state, eqs (15)-(16): pose q = (x, y, th), velocity V = (v, omega).
PLANT_STATE = Layout("X", ("x", "y", "th", "v", "omega"), {"q": ("x", "th"), "p": ("x", "y"), "V": ("v", "omega")})
#: The ASMC state of eqs (22)-(27), see :mod:`vrs_symbolic.symbolic.smc`.
ASMC_STATE = Layout("ctrl_state", ("z_v", "z_omega", "Vc_prev_v", "Vc_prev_omega", "ec_prev_v", "ec_prev_omega", "started"),
                    {"z": ("z_v", "z_omega"), "Vc_prev": ("Vc_prev_v", "Vc_prev_omega"),
                     "ec_prev": ("ec_prev_v", "ec_prev_omega")})
#: The PID state of the ref. [4] baseline, see :mod:`vrs_symbolic.symbolic.baseline`.
PID_STATE = Layout("pid_state", ("I_x", "I_phi", "ex_prev", "phi_prev", "pid_started"),
                   {"I": ("I_x", "I_phi"), "err_prev": ("ex_prev", "phi_prev")})
#: The baseline's controller state: the ASMC entries first, then the PID entries.
BASELINE_STATE = Layout("ctrl_state", ASMC_STATE.entries + PID_STATE.entries,
                        {**ASMC_STATE.groups, **PID_STATE.groups, "asmc": ("z_v", "started"), "pid": ("I_x", "pid_started")})
#: Per-module reference state of ``module_reference``: held th_r and admittance velocity v_a (eq (9)).
REFERENCE_STATE = Layout("ref_state", ("th_r_prev", "v_a"))
#: Per-module reference state of the linked loop (``admitted_reference``): REFERENCE_STATE and
#: the world-frame admittance velocity of eq (9)'s "vector" reading.
ADMITTED_REFERENCE_STATE = Layout("admitted_ref_state", REFERENCE_STATE.entries + ("v_a_x", "v_a_y"),
                                  {"v_a_vector": ("v_a_x", "v_a_y")})
#: Measured coupling force of eqs (9)-(10): magnitude F_ext (N) along direction phi (rad).
FORCE = Layout("force", ("F_ext", "phi"))
#: Measurement error added to a module's state X: what its controller reads is X + noise
#: (pose from a position sensor such as UWB, velocity from odometry/IMU; see ``[sensors]``).
MEASUREMENT_NOISE = Layout("noise", PLANT_STATE.entries, {"q": ("x", "th"), "V": ("v", "omega")})
#: A module's velocity (v, omega): V, V_r, V_c and the ASMC's velocity-like pairs.
VELOCITY = Layout("V", ("v", "omega"))
#: The tracking error of eq (18) in the module's body frame.
TRACKING_ERROR = Layout("e", ("e_x", "e_y", "e_th"))
#: Track torques (left, right).
TORQUES = Layout("tau", ("tau_left", "tau_right"))
#: The VRS state of ``vrs_ode``: pose and speed.
VRS_STATE = Layout("x", ("x", "y", "th", "v"), {"q": ("x", "th"), "p": ("x", "y")})
#: The VRS speed PID state of ``ppc_pid_step``: error integral, previous error.
SPEED_PID_STATE = Layout("pid_state", ("integral", "e_prev"))
#: One link's parameters (a column of the linked plant's ``links`` input): attachment points in
#: the body frames of modules a and b (m), rest length L0 of the connector (m), stiffness k
#: (N/m), damping c (N s/m), rotational stiffness k_rot (N m/rad), force limit f_max (N; inf: none).
LINK_PARAMETERS = Layout("link", ("ax", "ay", "bx", "by", "L0", "k", "c", "k_rot", "f_max"),
                         {"attach_a": ("ax", "ay"), "attach_b": ("bx", "by")})
#: One module's state in the linked plant: PLANT_STATE and the lateral (sideways) velocity
#: v_lat of the track-slip model of symbolic/links.py, m/s.
LINKED_PLANT_STATE = Layout("X_linked", PLANT_STATE.entries + ("v_lat",), {**PLANT_STATE.groups, "plant": ("x", "omega")})

#: The extra controller state of the robust torque layer (``[robust]``), appended to ASMC_STATE
#: only for the switches that are on: the resistance estimates (``estimate_resistance``) and the
#: disturbance observer's estimate and the previous applied torque (``disturbance_observer``).
ROBUST_RESISTANCE_STATE = ("theta_roll", "theta_turn")
ROBUST_OBSERVER_STATE = ("d_v", "d_omega", "tau_prev_left", "tau_prev_right")


def asmc_state_layout(robust=None) -> Layout:
    """The ASMC controller state with the robust layer's entries for ``robust`` (a RobustOptions).

    None or no stateful switch on: :data:`ASMC_STATE` itself (the paper's layout).
    """
    extra, groups = (), dict(ASMC_STATE.groups)
    if robust is not None and robust.estimate_resistance:
        extra += ROBUST_RESISTANCE_STATE
        groups["theta"] = ROBUST_RESISTANCE_STATE[0], ROBUST_RESISTANCE_STATE[-1]
    if robust is not None and robust.disturbance_observer:
        extra += ROBUST_OBSERVER_STATE
        groups["d"] = "d_v", "d_omega"
        groups["tau_prev"] = "tau_prev_left", "tau_prev_right"
    if not extra:
        return ASMC_STATE
    groups["asmc"] = ASMC_STATE.entries[0], ASMC_STATE.entries[-1]
    return Layout("ctrl_state", ASMC_STATE.entries + extra, groups)
