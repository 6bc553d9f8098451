"""Frozen parameter and gain dataclasses and their vector layouts (no file or TOML I/O).

Every symbolic ``casadi.Function`` of the toolkit takes gains and model parameters as
*inputs* (parameter vectors), never as baked-in numbers. The vector layout of each dataclass
is its field order (:meth:`ParamBlock.layout`), so the simulator, the verifier, the tuner
and the generated C all read the same vector the same way.

A gain file (``gains/NAME.toml``) has the tables ``[pursuit]``, ``[module]``,
``[admittance]``, ``[model]`` (the nominal module model the controller uses) and ``[plant]``
(how the simulated plant differs from it), plus optional ``[provenance]`` and ``[rate_aware]``
tables (the rate-aware options of the controller: switches :class:`RateAwareOptions`, all
off by default = the paper's law, and their numbers :class:`RateAwareGains`) and ``[robust]``
(the robust torque layer: switches :class:`RobustOptions`, numbers :class:`RobustGains`,
likewise all off by default). Missing
tables or keys take the defaults below, which are the paper's values where the paper gives
them (Wei et al. 2024, Sections 4.1-4.2) and documented choices where it does not.

:class:`~vrs_symbolic.gain_set.GainSet` gathers them; the files are read and written by
:mod:`vrs_symbolic.params` (which re-exports everything here). This module does no I/O, so the
symbolic layer may import it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Mapping

import numpy as np

from vrs_symbolic.errors import ParamError

__all__ = [
    "ParamError",
    "ParamBlock",
    "PursuitGains",
    "ModuleGains",
    "AdmittanceParams",
    "ModelParams",
    "PlantParams",
    "RateAwareGains",
    "RateAwareOptions",
    "RobustGains",
    "RobustOptions",
    "NmpcGains",
    "NmpcOptions",
    "NMPC_SOLVERS",
]


@dataclass(frozen=True)
class ParamBlock:
    """Base of the frozen parameter blocks: checks, vector layout, dict round trip.

    Subclasses declare float fields (the vector, in field order) and may declare
    ``_positive`` / ``_nonnegative`` name sets that ``__post_init__`` enforces.
    """

    _positive: ClassVar[frozenset[str]] = frozenset()
    _nonnegative: ClassVar[frozenset[str]] = frozenset()
    _table: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ParamError(
                    f"{type(self).__name__}.{f.name}: expected a real number, got {value!r}"
                )
            try:
                value = float(value)
            except OverflowError:
                raise ParamError(f"{type(self).__name__}.{f.name}: expected a finite number, got an integer of "
                                 f"{len(str(abs(int(value))))} digits") from None
            if not math.isfinite(value):
                raise ParamError(f"{type(self).__name__}.{f.name}: expected a finite number, got {value!r}")
            if f.name in self._positive and value <= 0.0:
                raise ParamError(f"{type(self).__name__}.{f.name}: expected > 0, got {value!r}")
            if f.name in self._nonnegative and value < 0.0:
                raise ParamError(f"{type(self).__name__}.{f.name}: expected >= 0, got {value!r}")
            object.__setattr__(self, f.name, value)

    @classmethod
    def layout(cls) -> tuple[str, ...]:
        """Names of the parameter vector's entries, in order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def size(cls) -> int:
        """Length of the parameter vector."""
        return len(fields(cls))

    def to_vector(self) -> np.ndarray:
        """The parameter vector, in :meth:`layout` order."""
        return np.array([getattr(self, n) for n in self.layout()], dtype=float)

    @classmethod
    def from_vector(cls, vector) -> "ParamBlock":
        """Inverse of :meth:`to_vector`."""
        vector = np.asarray(vector, dtype=float).ravel()
        if vector.size != cls.size():
            raise ParamError(
                f"{cls.__name__}.from_vector: expected {cls.size()} values {cls.layout()}, got {vector.size}"
            )
        return cls(**dict(zip(cls.layout(), vector.tolist())))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, *, where: str = "") -> "ParamBlock":
        """Build from a TOML table; unknown keys are an error that lists the known ones."""
        if data is not None and not isinstance(data, Mapping):
            raise ParamError(f"{where or cls.__name__}: expected a table of numbers, got {data!r:.60}"
                             f" ({type(data).__name__})")
        data = dict(data or {})
        known = set(cls.layout())
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParamError(
                f"{where or cls.__name__}: unknown key(s) {unknown}; known keys: {sorted(known)}"
            )
        if not where:
            return cls(**data)
        try:
            return cls(**data)
        except ParamError as exc:
            raise ParamError(f"{where}: {exc}") from None

    def to_dict(self) -> dict[str, float]:
        return {n: getattr(self, n) for n in self.layout()}

    def replace(self, **changes: float) -> "ParamBlock":
        """Copy with some fields changed (checked like the constructor)."""
        unknown = sorted(set(changes) - set(self.layout()))
        if unknown:
            raise ParamError(f"{type(self).__name__}: unknown field(s) {unknown}; known: {list(self.layout())}")
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class PursuitGains(ParamBlock):
    """VRS path follower: dynamic look-ahead eq (5), pure pursuit eqs (3)-(4), eq (6), PID.

    ``v_max`` and ``v_min`` are the speed set-point limits of eq (6); scenarios set
    ``v_max`` (the desired straight-line speed). The ``[pursuit]`` table of a gain file.

    Parameters
    ----------
    L0 : float
        Base look-ahead distance of eq (5), m.
    k_v : float
        Look-ahead speed coefficient of eq (5), s.
    k_kappa : float
        Look-ahead curvature coefficient of eq (5).
    k_delta : float
        Speed reduction with the steering angle, eq (6), 1/rad.
    k_p, k_i, k_d : float
        Speed PID gains (1/s, 1/s^2, -).
    v_max, v_min : float
        Speed set-point limits of eq (6), m/s.
    L_min, L_max : float
        Look-ahead clamp, m.
    L_static : float
        Static look-ahead of ref. [19] (scenarios with ``lookahead = "static"``), m.
    a_max : float
        VRS acceleration limit (PID output, anti-windup), m/s^2.
    a_stop : float
        Braking deceleration used to stop at the end of an open path, m/s^2.
    """

    L0: float = 2.0  # base look-ahead distance, m (paper, Sec. 4.1)
    k_v: float = 0.12  # look-ahead speed coefficient, s (paper)
    k_kappa: float = 0.9  # look-ahead curvature coefficient (paper)
    k_delta: float = 1.0  # speed reduction with steering, 1/rad (paper)
    k_p: float = 1.9  # speed PID proportional gain, 1/s (paper)
    k_i: float = 0.01  # speed PID integral gain, 1/s^2 (paper)
    k_d: float = 0.0  # speed PID derivative gain (paper: not given, 0)
    v_max: float = 5.0  # eq (6) v_F^d max, m/s (paper, Fig. 6)
    v_min: float = 0.5  # eq (6) v_F^d min, m/s (paper: not given; chosen)
    L_min: float = 0.5  # look-ahead clamp, m (chosen)
    L_max: float = 20.0  # look-ahead clamp, m (chosen)
    L_static: float = 1.0  # static look-ahead of ref. [19] when lookahead = "static", m
    a_max: float = 3.0  # PID output (VRS acceleration) limit; anti-windup, m/s^2 (chosen)
    a_stop: float = 1.0  # braking deceleration used to stop at the end of an open path, m/s^2

    _positive: ClassVar[frozenset[str]] = frozenset(
        {"L0", "v_max", "L_min", "L_max", "L_static", "a_max", "a_stop"}
    )
    _nonnegative: ClassVar[frozenset[str]] = frozenset({"k_v", "k_kappa", "k_delta", "k_p", "k_i", "k_d", "v_min"})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.L_min >= self.L_max:
            raise ParamError(f"PursuitGains: L_min ({self.L_min}) must be < L_max ({self.L_max})")
        if self.v_min > self.v_max:
            raise ParamError(f"PursuitGains: v_min ({self.v_min}) must be <= v_max ({self.v_max})")


@dataclass(frozen=True)
class ModuleGains(ParamBlock):
    """Module controller: kinematic law eq (21) and adaptive integral sliding mode eqs (22)-(27).

    The ``[module]`` table of a gain file.

    Parameters
    ----------
    K_x, K_y, K_th : float
        Kinematic backstepping gains of eq (21) (1/s, 1/m^2, 1/m).
    k_s0, k_s1 : float
        Fixed and adaptive parts of the sliding gain K_s, eq (22).
    gamma : float
        Switching gain of eq (26), m/s^2 resp. rad/s^2.
    eps_v, eps_w : float
        Boundary layers of eq (26) on s_v and s_omega.
    """

    K_x: float = 0.6  # eq (21), 1/s (paper)
    K_y: float = 3.2  # eq (21), 1/m^2 (paper)
    K_th: float = 0.8  # eq (21), 1/m (paper)
    k_s0: float = 0.1  # eq (22) fixed part of K_s, 1/s (paper)
    k_s1: float = 0.01  # eq (22) adaptive part of K_s (paper)
    gamma: float = 2.1  # eq (26) switching gain, m/s^2 resp. rad/s^2 (paper)
    eps_v: float = 0.2  # eq (26) boundary layer on s_v (paper: "small"; chosen so gamma*T/eps < 2 at 10 Hz)
    eps_w: float = 0.2  # eq (26) boundary layer on s_omega (chosen, as eps_v)

    _positive: ClassVar[frozenset[str]] = frozenset({"K_y", "eps_v", "eps_w"})
    _nonnegative: ClassVar[frozenset[str]] = frozenset({"k_s0", "k_s1", "gamma"})

    @property
    def kinematic(self) -> np.ndarray:
        """(K_x, K_y, K_th): the ``gains[3]`` input of ``kinematic_law``."""
        return np.array([self.K_x, self.K_y, self.K_th])


@dataclass(frozen=True)
class AdmittanceParams(ParamBlock):
    """Admittance velocity compensation eq (9): M_a dv_a/dt + B_a v_a = F_ext.

    The paper gives no numbers. Chosen on the linked fig10, exp1 and exp2 (REPORT.md, links):
    the compensation loop closes through the stiff links and the module controller, so a
    light or weakly damped admittance oscillates (M_a = 20 kg, B_a = 40 N s/m: fig10 diverges
    to metres of error); M_a = 200 kg keeps the loop slow against the 10 Hz control rate, and
    B_a = 150 N s/m yields about 7 mm/s per newton of link force in steady state. The Euler
    step of eq (9) is stable for dt B_a / M_a < 2: 0.075 at 10 Hz.
    """

    M_a: float = 200.0  # virtual mass, kg (paper: not given; chosen)
    B_a: float = 150.0  # virtual damping, N s/m (chosen)

    _positive: ClassVar[frozenset[str]] = frozenset({"M_a"})
    _nonnegative: ClassVar[frozenset[str]] = frozenset({"B_a"})


@dataclass(frozen=True)
class ModelParams(ParamBlock):
    """Tracked differential-drive module, eq (16), with track-soil resistance.

    The paper gives no numbers; these are a 30 kg tracked module (docs/readings.rst). Resistance:
    force f_v = mu_roll m g tanh(v / v_smooth) + c_v v, moment
    f_w = mu_turn m g L_track / 4 tanh(omega / w_smooth) + c_w omega.
    """

    m: float = 30.0  # mass, kg
    I: float = 2.0  # yaw inertia, kg m^2
    r: float = 0.1  # sprocket radius, m
    b: float = 0.25  # half track width, m
    L_track: float = 0.5  # track contact length, m
    mu_roll: float = 0.05  # rolling resistance coefficient
    mu_turn: float = 0.3  # lateral (turning) resistance coefficient
    c_v: float = 2.0  # viscous linear resistance, N s/m
    c_w: float = 1.0  # viscous turning resistance, N m s/rad
    v_smooth: float = 0.05  # Coulomb smoothing speed, m/s
    w_smooth: float = 0.05  # Coulomb smoothing yaw rate, rad/s
    tau_max: float = 20.0  # torque limit per track, N m
    g: float = 9.81  # gravity, m/s^2

    _positive: ClassVar[frozenset[str]] = frozenset(
        {"m", "I", "r", "b", "L_track", "v_smooth", "w_smooth", "tau_max", "g"}
    )
    _nonnegative: ClassVar[frozenset[str]] = frozenset({"mu_roll", "mu_turn", "c_v", "c_w"})

    def scaled(self, *, mass: float = 1.0, inertia: float = 1.0, friction: float = 1.0) -> "ModelParams":
        """Model with mass and inertia multiplied by factors and the resistance by ``friction``.

        ``friction`` scales the resistance force and moment at a given velocity (the Coulomb
        terms are proportional to m g, so their coefficients are scaled by friction / mass):
        "friction 20 % away" means 20 % more resistance, not 20 % on a coefficient that the
        heavier plant multiplies again (which would be 44 %).
        """
        return dataclasses.replace(self, **ModelParams.scaled_entries(self, mass=mass, inertia=inertia, friction=friction))

    @staticmethod
    def scaled_entries(mp, *, mass=1.0, inertia=1.0, friction=1.0) -> dict:
        """The entries :meth:`scaled` changes, from anything with ModelParams' attributes.

        Plain arithmetic, so that it also applies to an unpacked CasADi parameter vector
        (``symbolic._util.unpack``) with symbolic factors: the one definition of what a mass,
        inertia or resistance factor means (the verifier's uncertainty check uses it).
        """
        return dict(
            m=mp.m * mass,
            I=mp.I * inertia,
            mu_roll=mp.mu_roll * friction / mass,
            mu_turn=mp.mu_turn * friction / mass,
            c_v=mp.c_v * friction,
            c_w=mp.c_w * friction,
        )


@dataclass(frozen=True)
class PlantParams(ParamBlock):
    """How the simulated plant differs from the nominal model the controller uses."""

    mass_scale: float = 1.2  # plant mass / nominal mass
    inertia_scale: float = 1.2  # plant inertia / nominal inertia
    friction_scale: float = 1.2  # plant resistance force and moment / nominal, at equal velocity

    _positive: ClassVar[frozenset[str]] = frozenset({"mass_scale", "inertia_scale", "friction_scale"})

    def apply(self, nominal: ModelParams) -> ModelParams:
        return nominal.scaled(mass=self.mass_scale, inertia=self.inertia_scale, friction=self.friction_scale)


@dataclass(frozen=True)
class RateAwareGains(ParamBlock):
    """The numbers of the rate-aware kinematic layer (``[rate_aware]``; used only where switched on).

    ``schedule_vT`` is the largest effective v_r T of the speed schedule of eq (21) (K_y and
    K_th scaled by sigma^2 and sigma, sigma = min(1, schedule_vT / (v_r T))). It is *derived*
    from the verifier's one-period map for ``rho_max`` (``vrs verify --derive-schedule``,
    :func:`vrs_symbolic.verify.schedule.derive_schedule`), not chosen.
    """

    rho_max: float = 0.97  # spectral radius the schedule keeps the linearised one-period map below
    schedule_vT: float = 0.5  # largest effective v_r T of the schedule, m (derived for rho_max)
    omega_c_max: float = 3.0  # |omega_c| limit, rad/s (chosen)
    omega_c_rate_max: float = 30.0  # |d omega_c / dt| limit, rad/s^2 (chosen)
    v_module_max: float = 13.3  # module reference speed the VRS speed cap keeps v_F + l_i |omega_F| below, m/s

    _positive: ClassVar[frozenset[str]] = frozenset(
        {"rho_max", "schedule_vT", "omega_c_max", "omega_c_rate_max", "v_module_max"})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.rho_max >= 1.0:
            raise ParamError(f"RateAwareGains.rho_max: expected a number in (0, 1), got {self.rho_max!r}")


@dataclass(frozen=True)
class RateAwareOptions:
    """Switches of the rate-aware kinematic layer (``[rate_aware]`` booleans); all off = the paper's law.

    Parameters
    ----------
    schedule : bool
        Speed-scheduled K_y, K_th in eq (21) (``RateAwareGains.schedule_vT``).
    omega_limit : bool
        |omega_c| <= ``omega_c_max``.
    omega_rate_limit : bool
        |omega_c(k) - omega_c(k-1)| <= ``omega_c_rate_max`` T.
    anti_windup : bool
        Conditional integration of eq (22): z frozen while a track torque saturates and
        integrating would grow |z|.
    speed_cap : bool
        The VRS speed set-point of eq (6) also capped so that every module's reference speed
        v_F + l_i |omega_F| stays below ``v_module_max``.
    """

    schedule: bool = False
    omega_limit: bool = False
    omega_rate_limit: bool = False
    anti_windup: bool = False
    speed_cap: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (bool, np.bool_)):
                raise ParamError(f"rate_aware.{f.name}: expected true or false, got {value!r}")
            object.__setattr__(self, f.name, bool(value))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @property
    def kinematic(self) -> bool:
        """Whether any option changes the module controller (everything but the VRS speed cap)."""
        return self.schedule or self.omega_limit or self.omega_rate_limit or self.anti_windup

    @property
    def any(self) -> bool:
        return self.kinematic or self.speed_cap

    def to_dict(self) -> dict[str, bool]:
        return {n: getattr(self, n) for n in self.names()}

    def tag(self) -> str:
        """Short label of the switches that are on (for Function names), '' when all are off."""
        short = {"schedule": "S", "omega_limit": "W", "omega_rate_limit": "R", "anti_windup": "A", "speed_cap": "C"}
        return "".join(short[n] for n in self.names() if getattr(self, n))


@dataclass(frozen=True)
class RobustGains(ParamBlock):
    """The numbers of the robust torque layer (``[robust]``; used only where switched on).

    ``gamma_v``, ``gamma_w`` (m/s^2, rad/s^2) and ``eps_v``, ``eps_w`` replace the module's
    ``gamma`` and ``eps_*`` per channel (``per_channel``). ``rate_roll``, ``rate_turn`` are the
    adaptation rates Gamma of the resistance factors theta = (theta_roll, theta_turn)
    (``estimate_resistance``), projected onto ``[resistance_min, resistance_max]``.
    ``observer_bandwidth_hz`` is the bandwidth of the disturbance observer
    (``disturbance_observer``).
    """

    gamma_v: float = 2.1  # switching gain of the v channel, m/s^2
    gamma_w: float = 2.1  # switching gain of the omega channel, rad/s^2
    eps_v: float = 0.2  # boundary layer of the v channel, m/s
    eps_w: float = 0.2  # boundary layer of the omega channel, rad/s
    rate_roll: float = 1.0  # adaptation rate of theta_roll, 1 / (m/s * m/s^2 * s)
    rate_turn: float = 1.0  # adaptation rate of theta_turn, 1 / (rad/s * rad/s^2 * s)
    resistance_min: float = 0.5  # lower bound of the projection of theta
    resistance_max: float = 2.0  # upper bound of the projection of theta
    observer_bandwidth_hz: float = 1.0  # bandwidth of the disturbance observer, Hz

    _positive: ClassVar[frozenset[str]] = frozenset(
        {"gamma_v", "gamma_w", "eps_v", "eps_w", "rate_roll", "rate_turn", "resistance_min", "resistance_max",
         "observer_bandwidth_hz"})

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.resistance_min <= 1.0 <= self.resistance_max:
            raise ParamError(f"RobustGains.resistance_min, resistance_max: expected resistance_min <= 1 <= "
                             f"resistance_max (the nominal model is the start estimate), got "
                             f"[{self.resistance_min!r}, {self.resistance_max!r}]")


@dataclass(frozen=True)
class RobustOptions:
    """Switches of the robust torque layer (``[robust]`` booleans); all off = the paper's law.

    Parameters
    ----------
    per_channel : bool
        Per-channel switching gain and boundary layer (``RobustGains.gamma_v`` ... ``eps_w``)
        in place of the module's ``gamma``, ``eps_v``, ``eps_w``.
    estimate_resistance : bool
        Online estimates theta_roll, theta_turn of the factors of the nominal track-soil
        resistance fbar (eq (16)), in tau_eq, adapted by a projected gradient law
        (:func:`vrs_symbolic.symbolic.smc.resistance_adaptation`).
    disturbance_observer : bool
        A first-order observer of the lumped acceleration mismatch, compensated in tau_eq
        (:func:`vrs_symbolic.symbolic.smc.disturbance_observer_update`).
    reference_regressor : bool
        With ``estimate_resistance``: the resistance in tau_eq is theta_hat * fbar(V_c) and the
        adaptation's regressor is Mbar^-1 fbar(V_c), at the velocity command V_c, not at the
        measured V (desired compensation, Sadegh and Horowitz 1990; issue 20: the measured-V
        Coulomb term, sampled at the control rate, cancels the plant's own friction damping
        about omega = 0). Needs ``estimate_resistance``.
    """

    per_channel: bool = False
    estimate_resistance: bool = False
    disturbance_observer: bool = False
    reference_regressor: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (bool, np.bool_)):
                raise ParamError(f"robust.{f.name}: expected true or false, got {value!r}")
            object.__setattr__(self, f.name, bool(value))
        if self.reference_regressor and not self.estimate_resistance:
            raise ParamError("robust.reference_regressor: expected estimate_resistance = true with it (it is the "
                             "regressor of the resistance estimate), got estimate_resistance = false")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @property
    def any(self) -> bool:
        """Whether any switch changes the module controller."""
        return self.per_channel or self.estimate_resistance or self.disturbance_observer

    def to_dict(self) -> dict[str, bool]:
        return {n: getattr(self, n) for n in self.names()}

    def tag(self) -> str:
        """Short label of the switches that are on (for Function names), '' when all are off."""
        short = {"per_channel": "P", "estimate_resistance": "E", "disturbance_observer": "O", "reference_regressor": "Y"}
        return "".join(short[n] for n in self.names() if getattr(self, n))


@dataclass(frozen=True)
class NmpcGains(ParamBlock):
    """The weights of the per-module tracking NMPC (``[nmpc]``; :mod:`vrs_symbolic.symbolic.nmpc`).

    Stage cost: ``w_pos |p - p_r|^2 + w_th 2 (1 - cos(th - th_r)) + w_v (v - v_r)^2 +
    w_omega (omega - omega_r)^2 + w_tau |(tau - tau_ss) / tau_max|^2 + w_dtau |dtau / tau_max|^2``;
    the last node's state terms times ``w_terminal``. Chosen by a sweep on fig10
    (``python bench/bench_nmpc.py --sweep``).
    """

    w_pos: float = 20.0  # position error, 1/m^2
    w_th: float = 1.0  # heading error 2 (1 - cos e_th)
    w_v: float = 1.0  # speed error, s^2/m^2
    w_omega: float = 0.1  # yaw-rate error, s^2/rad^2
    w_tau: float = 0.01  # torque above the steady torque of V_r, per tau_max^2
    w_dtau: float = 0.1  # torque change between periods, per tau_max^2
    w_terminal: float = 5.0  # factor of the last node's state terms

    _nonnegative: ClassVar[frozenset[str]] = frozenset(
        {"w_pos", "w_th", "w_v", "w_omega", "w_tau", "w_dtau", "w_terminal"})


#: The NLP solvers of the NMPC: casadi's SQP with the qrqp active-set QP (code-generatable) or ipopt.
NMPC_SOLVERS = ("sqpmethod", "ipopt")


@dataclass(frozen=True)
class NmpcOptions:
    """The structure of the NMPC's OCP (``[nmpc]`` integers and the solver name): baked into its graph.

    Parameters
    ----------
    horizon : int
        Shooting intervals N, one control period each.
    substeps : int
        RK4 steps of the eq (15)-(16) model per interval.
    max_iter : int
        Iteration cap of the NLP solver per control period (a real-time bound).
    solver : {"sqpmethod", "ipopt"}
        The NLP solver (:data:`NMPC_SOLVERS`).
    """

    horizon: int = 5
    substeps: int = 4
    max_iter: int = 10
    solver: str = "sqpmethod"

    def __post_init__(self) -> None:
        for name in ("horizon", "substeps", "max_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ParamError(f"nmpc.{name}: expected a whole number >= 1, got {value!r}")
            object.__setattr__(self, name, int(value))
        if self.horizon > 200 or self.substeps > 50:
            raise ParamError(f"nmpc.horizon, nmpc.substeps: expected at most 200 and 50, got {self.horizon!r}, "
                             f"{self.substeps!r}")
        if self.solver not in NMPC_SOLVERS:
            raise ParamError(f"nmpc.solver: expected one of {NMPC_SOLVERS}, got {self.solver!r}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def to_dict(self) -> dict[str, Any]:
        return {n: getattr(self, n) for n in self.names()}

    def tag(self) -> str:
        """Short file-name-safe label (for Function names)."""
        return f"N{self.horizon}m{self.substeps}i{self.max_iter}{self.solver[:3]}"
