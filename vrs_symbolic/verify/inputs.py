"""What the checks are run on: the gain set, the kinematic law and the operating region.

Also the names of a sample point of the region, ``(e_x, e_y, e_th, v_r, omega_r)``, and how a
point is shown in messages. Nothing here evaluates a check.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from vrs_symbolic.params import GainSet, ModuleGains, ParamError, load_gains
from vrs_symbolic.sampled_bound import _positive_finite  # noqa: F401 (the verify modules import it from here)
from vrs_symbolic.symbolic.backstepping import kinematic_law

__all__ = [
    "DEFAULT_GAINS",
    "DEFAULT_LAW",
    "LAWS",
    "POINT_NAMES",
    "OperatingRegion",
    "check_kinematic_gains",
    "format_point",
    "named_point",
    "resolve_gains",
    "resolve_law",
]

#: gain set checked when none is given: ``gains/paper.toml`` (or the paper's defaults)
DEFAULT_GAINS = "paper"

#: name of the kinematic law checked when none is given: the paper's eq (21)
DEFAULT_LAW = "paper"

#: the named kinematic laws ``law(e, V_r, K_x, K_y, K_th) -> V_c``; only real laws belong here
#: (``vrs verify --law`` offers these names): any other law is passed as a callable
LAWS: dict[str, Callable] = {
    DEFAULT_LAW: kinematic_law,
}

#: the coordinates of a sample point of the operating region, in order
POINT_NAMES = ("e_x", "e_y", "e_th", "v_r", "omega_r")


def resolve_law(law=None) -> tuple[Callable, str]:
    """The law callable and its name.

    Parameters
    ----------
    law : None, str or callable
        None (the paper's eq (21)), a name in :data:`LAWS` or a callable
        ``law(e, V_r, K_x, K_y, K_th) -> V_c``.

    Returns
    -------
    (callable, str)
        The law and its name: the key of :data:`LAWS` for a registered law, else the
        callable's ``__name__`` (``"custom"`` without one).

    Raises
    ------
    ValueError
        Unknown name, or neither a name nor a callable.
    """
    if law is None:
        return LAWS[DEFAULT_LAW], DEFAULT_LAW
    if isinstance(law, str):
        if law not in LAWS:
            raise ValueError(f"law: expected one of {sorted(LAWS)} or a callable law(e, V_r, K_x, K_y, K_th), "
                             f"got {law!r}")
        return LAWS[law], law
    if callable(law):
        for name, fn in LAWS.items():
            if fn is law:
                return fn, name
        return law, getattr(law, "__name__", "custom")
    raise ValueError(f"law: expected a name {sorted(LAWS)} or a callable law(e, V_r, K_x, K_y, K_th), got {law!r}")


def resolve_gains(gains=None) -> GainSet:
    """A :class:`GainSet` from None (:data:`DEFAULT_GAINS`), a name/path of a gain file, a GainSet or ModuleGains.

    Raises
    ------
    ParamError
        The gain file cannot be read or holds bad values.
    ValueError
        ``gains`` is of another type.
    """
    if gains is None:
        gains = DEFAULT_GAINS
    if isinstance(gains, GainSet):
        return gains
    if isinstance(gains, ModuleGains):
        return GainSet(module=gains, source="ModuleGains")
    if isinstance(gains, (str, os.PathLike)):
        try:
            return load_gains(gains)
        except ParamError:
            if str(gains) == "paper":  # no gains/paper.toml: the defaults are the paper's values
                return GainSet(source="defaults (paper values)")
            raise
    raise ValueError(f"gains: expected a gain file, GainSet or ModuleGains, got {type(gains).__name__}")


def check_kinematic_gains(module: ModuleGains) -> None:
    """Refuse gains for which the Lyapunov conditions of eqs (19)-(21) cannot hold.

    Raises
    ------
    ParamError
        If K_x, K_y or K_th is not > 0 (named, with the value).
    """
    for name in ("K_x", "K_y", "K_th"):
        value = getattr(module, name)
        if not (math.isfinite(value) and value > 0):
            raise ParamError(f"{name} must be > 0 for the Lyapunov conditions of eqs (19)-(21) "
                             f"(W1 needs K_y > 0, eq (20) needs K_x > 0 and K_th > 0); got {name} = {value!r}")


def _positive_int(name: str, value) -> int:
    """``value`` as an int, or ValueError naming ``name`` unless it is a whole number >= 1."""
    try:
        whole = int(value) == value and value >= 1
    except (TypeError, ValueError, OverflowError):
        whole = False
    if not whole:
        raise ValueError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


#: largest bound of an operating region (m, m/s, rad/s ...): far beyond a tracked module, and
#: small enough that the sampled errors and speeds stay finite in the checks
REGION_BOUND_MAX = 1e3


@dataclass(frozen=True)
class OperatingRegion:
    """The operating region the conditions are checked over.

    Kinematic part: e_x, e_y in [-e_xy_max, e_xy_max] m, e_th in [-e_th_max, e_th_max] rad,
    v_r in [vr_min, vr_max] m/s, omega_r in [-omega_r_max, omega_r_max] rad/s. Sliding-mode
    part: velocity errors e_c in [-ec_v_max, ec_v_max] x [-ec_w_max, ec_w_max], surface
    integral z in [-z_max, z_max]^2, commanded accelerations ``|vdot_c| <= vdot_c_max``,
    ``|omegadot_c| <= omegadot_c_max``; module speeds V = V_c + e_c with V_c from the kinematic box.

    Parameters
    ----------
    e_xy_max, e_th_max : float
        Bounds of the position (m) and heading (rad, at most pi) errors.
    vr_min, vr_max : float
        Reference speed range, m/s.
    omega_r_max : float
        Reference turn rate bound, rad/s.
    ec_v_max, ec_w_max : float
        Velocity error bounds (m/s, rad/s).
    z_max : float
        Bound of the sliding-surface integral.
    speeds_from : str or None
        The scenario whose run the reference speed bounds were taken from (``vrs verify
        --scenario``), or None for declared bounds. With a scenario, a rate-aware speed cap above
        ``vr_max`` is a warning, not a failure: the scenario's own speed keeps the modules in the
        region, not the cap (``--vr-max`` at the cap certifies the cap itself).
    vdot_c_max, omegadot_c_max : float
        Commanded acceleration bounds (m/s^2, rad/s^2).

    Raises
    ------
    ValueError
        A bound that is not a finite number > 0 (``vr_min``: finite and <= ``vr_max``;
        ``e_th_max`` at most pi), named ``region.<field>``.
    """

    e_xy_max: float = 2.0
    e_th_max: float = math.pi
    vr_min: float = 0.0
    vr_max: float = 5.0
    omega_r_max: float = 1.0
    ec_v_max: float = 1.0
    ec_w_max: float = 1.0
    z_max: float = 2.0
    vdot_c_max: float = 3.0
    omegadot_c_max: float = 3.0
    speeds_from: str | None = None

    def __post_init__(self):
        if self.speeds_from is not None and not (isinstance(self.speeds_from, str) and self.speeds_from):
            raise TypeError(f"region.speeds_from: expected a scenario name or None, got {self.speeds_from!r}")
        for name in ("e_xy_max", "e_th_max", "vr_max", "omega_r_max", "ec_v_max", "ec_w_max", "z_max",
                     "vdot_c_max", "omegadot_c_max"):
            value = _positive_finite(f"region.{name}", getattr(self, name))
            if value > REGION_BOUND_MAX:
                raise ValueError(f"region.{name}: expected at most {REGION_BOUND_MAX:g}, got {value!r}")
            object.__setattr__(self, name, value)
        vr_min = float(self.vr_min)
        if not math.isfinite(vr_min) or vr_min > self.vr_max:
            raise ValueError(f"region.vr_min: expected a finite number <= vr_max ({self.vr_max}), got {self.vr_min!r}")
        object.__setattr__(self, "vr_min", vr_min)
        if self.e_th_max > math.pi:
            raise ValueError(f"region.e_th_max: expected <= pi, got {self.e_th_max!r}")

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of (e_x, e_y, e_th, v_r, omega_r)."""
        return np.array([-self.e_xy_max, -self.e_xy_max, -self.e_th_max, self.vr_min, -self.omega_r_max])

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of (e_x, e_y, e_th, v_r, omega_r)."""
        return np.array([self.e_xy_max, self.e_xy_max, self.e_th_max, self.vr_max, self.omega_r_max])

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(5, n) uniform samples of (e_x, e_y, e_th, v_r, omega_r)."""
        lo, hi = self.lower, self.upper
        return lo[:, None] + (hi - lo)[:, None] * rng.random((5, n))


def named_point(x, **more: float) -> dict[str, float]:
    """A sample point (5 numbers in the order of :data:`POINT_NAMES`) as ``{name: value}``.

    ``more`` appends further named coordinates of the sample (e.g. ``s_v=...`` of a sliding-mode check).
    """
    values = np.asarray(x, dtype=float).ravel()
    if values.size != len(POINT_NAMES):
        raise ValueError(f"x: expected {len(POINT_NAMES)} numbers {POINT_NAMES}, got {values.size}")
    return {**{k: float(v) for k, v in zip(POINT_NAMES, values)}, **{k: float(v) for k, v in more.items()}}


def format_point(p: Mapping[str, float]) -> str:
    """``(e_x +0.1, e_y -0.2, ...)``: a named point for messages."""
    return "(" + ", ".join(f"{k} {v:+.3g}" for k, v in p.items()) + ")"
