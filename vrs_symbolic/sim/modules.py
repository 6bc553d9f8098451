"""The coordinated-motion loop of N modules, stepped numerically.

One control period of one module is :func:`vrs_symbolic.symbolic.loop.module_period_function`
(module reference eqs (1)-(14), the module controller strategy, the plant eqs (15)-(16) over the
period). It does not depend on the formation size: it is compiled once per
(:class:`~vrs_symbolic.symbolic.controllers.LawOptions`, plant substeps) and mapped over the
modules (``module_loop="map"``, one call per period), or called module by module from a Python
loop (``module_loop="python"``, the benchmark's reference and the hook for a foreign
controller such as the generated C, wrapped as a ``casadi.Callback`` in the same period).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from vrs_symbolic.params import (AdmittanceParams, GainSet, ModelParams, ModuleGains, NmpcGains, RateAwareGains,
                                 RobustGains)
from vrs_symbolic.sim.compiled import FastFunction, prepare_recipe
from vrs_symbolic.sim.estimation import column_estimators
from vrs_symbolic.symbolic.baseline import BaselinePidGains
from vrs_symbolic.symbolic.controllers import STEP_INPUTS, STEP_OUTPUTS, LawOptions
from vrs_symbolic.symbolic.follower import stretch_function
from vrs_symbolic.symbolic.layouts import FORCE, MEASUREMENT_NOISE, PLANT_STATE, REFERENCE_STATE, VELOCITY
from vrs_symbolic.symbolic.loop import (LOG_FIELDS, MODULE_PERIOD_OUTPUTS, V_HOLD,
                                        formation_step_function, module_period_function)

__all__ = ["MODULE_LOOPS", "LOG_FIELDS", "V_HOLD", "LoopParameters", "LinkLog", "ModuleTrajectory", "position_error",
           "plant_parameters", "plant_columns", "compiled_module_period", "simulate_modules"]

MODULE_LOOPS = ("map", "python")
_RESISTANCE = ("mu_roll", "mu_turn", "c_v", "c_w")  # the ModelParams entries a ground factor scales


@dataclass(frozen=True)
class LoopParameters:
    """The numbers the module loop runs with (everything else is data of the run or an option).

    Parameters
    ----------
    gains : ModuleGains
        The module controller's gains (eq (21), eqs (22)-(27)).
    model : ModelParams
        The nominal model the controller uses.
    plant : ModelParams
        The model the simulator integrates.
    admittance : AdmittanceParams
        Eq (9).
    baseline_pid : BaselinePidGains or None
        The PID gains of the ``individual_pid`` controller (ignored by the paper's).
    rate_aware : RateAwareGains
        The numbers of the rate-aware kinematic layer (used only when the options switch it on).
    robust : RobustGains
        The numbers of the robust torque layer (used only when the options switch it on).
    nmpc : NmpcGains
        The weights of the NMPC controller (used only by it).
    """

    gains: ModuleGains
    model: ModelParams
    plant: ModelParams
    admittance: AdmittanceParams = AdmittanceParams()
    baseline_pid: BaselinePidGains | None = None
    rate_aware: RateAwareGains = RateAwareGains()
    robust: RobustGains = RobustGains()
    nmpc: NmpcGains = NmpcGains()

    def __post_init__(self) -> None:
        for name, cls in (("gains", ModuleGains), ("model", ModelParams), ("plant", ModelParams),
                          ("admittance", AdmittanceParams), ("rate_aware", RateAwareGains),
                          ("robust", RobustGains), ("nmpc", NmpcGains)):
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"{name}: expected a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        if self.baseline_pid is not None and not isinstance(self.baseline_pid, BaselinePidGains):
            raise TypeError(f"baseline_pid: expected a BaselinePidGains or None, got {type(self.baseline_pid).__name__}")

    @classmethod
    def from_gain_set(cls, gains: GainSet, baseline_pid: BaselinePidGains | None = None) -> "LoopParameters":
        """The loop's numbers from a gain file (the plant is its nominal model with the mismatch)."""
        return cls(gains.module, gains.model, gains.plant_model, gains.admittance, baseline_pid, gains.rate_aware,
                   gains.robust, gains.nmpc)

    def controller_vector(self, options: LawOptions) -> np.ndarray:
        """The ``gains`` input of the module period for ``options``' controller."""
        controller = options.controller
        if controller.takes_nmpc_gains:
            return controller.parameter_vector(self.gains, nmpc=self.nmpc)
        return controller.parameter_vector(self.gains, self.baseline_pid if controller.takes_pid_gains else None,
                                           self.rate_aware, self.robust)


def check_module_loop(module_loop: str, module_step=None) -> None:
    """``module_loop`` one of :data:`MODULE_LOOPS`, and a replacement ``module_step`` only with the
    Python loop (else a ValueError naming the argument)."""
    if module_loop not in MODULE_LOOPS:
        raise ValueError(f"module_loop: expected one of {MODULE_LOOPS}, got {module_loop!r}")
    if module_step is not None and module_loop != "python":
        raise ValueError("module_step: a replacement controller needs module_loop='python'")


def check_latency(latency_periods) -> int:
    """``latency_periods`` as a whole number of control periods >= 0 (else a ValueError naming it)."""
    if isinstance(latency_periods, bool) or not isinstance(latency_periods, (int, np.integer)) or latency_periods < 0:
        raise ValueError(f"latency_periods: expected a whole number of control periods >= 0, got {latency_periods!r}")
    return int(latency_periods)


def measurement_error(noise_k: np.ndarray, X_log: np.ndarray, k: int, X: np.ndarray, latency_periods: int) -> np.ndarray:
    """(N, 5) what the controllers' reading of X differs by at step k: the sensor noise, plus, with
    a latency of L periods, the state of L periods ago against the present one (X_log[0] before
    that: the start). ``X`` is (5, N), ``X_log`` the states logged at the start of each period."""
    if latency_periods == 0:
        return noise_k
    return noise_k + (X_log[max(k - latency_periods, 0)] - X.T)


def checked_array(name: str, value, shape: tuple, default: float = 0.0) -> np.ndarray:
    """``value`` (None: ``default`` everywhere) as a finite float array of ``shape``, else a
    ValueError naming ``name``: a NaN reading would otherwise run on silently in the loop."""
    if value is None:
        return np.full(shape, float(default))
    arr = np.asarray(value, float)
    if arr.shape != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values, got {int(np.size(arr) - np.isfinite(arr).sum())} "
                         "NaN or infinite entries")
    return arr


class DivergenceWatch:
    """Whether and when each group of columns (one run, or a campaign's trials side by side)
    left the divergence bound, and its state then: each group as its own run would test it.

    A group ends at step k when its next plant or controller state is not finite, or a module's
    position error exceeds ``bound_m``; the others run on.
    """

    def __init__(self, members, n_steps: int, n_columns: int, bound_m: float):
        self.members = [np.asarray(m) for m in members]
        self.bound_m = float(bound_m)
        self.diverged = np.zeros(len(self.members), bool)
        self.k_end = np.full(len(self.members), int(n_steps))
        self.X_end = np.full((n_columns, PLANT_STATE.size), np.nan)

    def step(self, k: int, finite_columns: np.ndarray, pos_err: np.ndarray, X_next: np.ndarray) -> bool:
        """Test step k (``finite_columns``: per column, its next states are finite; ``X_next``
        (5, columns)); True when every group has ended."""
        if finite_columns.all() and not np.any(pos_err > self.bound_m):
            return False  # the usual step: no group in trouble
        for g in np.flatnonzero(~self.diverged):
            cols = self.members[g]
            if not finite_columns[cols].all() or np.max(pos_err[cols]) > self.bound_m:
                self.diverged[g], self.k_end[g] = True, k + 1
                self.X_end[cols] = X_next[:, cols].T
        return bool(self.diverged.all())

    def stretch(self, k: int, finite_columns: np.ndarray, pos_err: np.ndarray, X_next: np.ndarray) -> int | None:
        """:meth:`step` over the S periods of a stretch from step k, in order (``finite_columns``
        (S, columns), ``pos_err`` (S, columns), ``X_next`` (5, S, columns)): the period at which
        every group had ended, or None when some run on past it."""
        return next((j for j in range(len(finite_columns))
                     if self.step(k + j, finite_columns[j], pos_err[j], X_next[:, j])), None)

    def finish(self, X: np.ndarray) -> None:
        """The last state ``X`` (5, columns) of the groups that ran to the end."""
        for g in np.flatnonzero(~self.diverged):
            self.X_end[self.members[g]] = X[:, self.members[g]].T


def position_error(X: np.ndarray, q_r: np.ndarray) -> np.ndarray:
    """|p_i - p_i^d| from plant states and references with the entries on the last axis, m."""
    return np.hypot(X[..., 0] - q_r[..., 0], X[..., 1] - q_r[..., 1])


def plant_columns(plant, N: int) -> np.ndarray:
    """(13, N) plant parameter columns: one :class:`ModelParams` for every module, or an (N, 13)
    array of per-module plant vectors (``ModelParams.layout()`` order) as it is."""
    if isinstance(plant, ModelParams):
        return np.tile(plant.to_vector()[:, None], (1, N))
    rows = np.asarray(plant, float)
    if rows.shape != (N, ModelParams.size()) or not np.all(np.isfinite(rows)):
        raise ValueError(f"plant: expected a ModelParams or finite values of shape ({N}, {ModelParams.size()}), "
                         f"got shape {rows.shape}")
    return rows.T.copy()


def plant_parameters(plant, resistance_scale, K: int, N: int) -> np.ndarray:
    """(K, N, 13) plant parameter vectors: ``plant`` (a ModelParams, or (N, 13) per module) with
    each module's resistance (force and moment) multiplied by ``resistance_scale[k, i]`` over
    control period k."""
    scale = np.asarray(resistance_scale, float)
    if scale.shape != (K, N) or not np.all(np.isfinite(scale)) or np.any(scale < 0):
        raise ValueError(f"resistance_scale: expected finite values >= 0 of shape ({K}, {N}), got shape {scale.shape}")
    out = np.tile(plant_columns(plant, N).T, (K, 1, 1))
    rows = [ModelParams.layout().index(n) for n in _RESISTANCE]
    out[:, :, rows] *= scale[:, :, None]
    return out


@dataclass
class LinkLog:
    """Connector forces at the control instants (t_k, before step k) of a linked run."""

    labels: tuple[str, ...]  # "a-b" per link
    force: np.ndarray  # (K, L, 2) connector force on module a, world frame, N
    separation: np.ndarray  # (K, L, 2) separation d = P_b - P_a of the attachment points, m
    measured: np.ndarray  # (K, N, 2) what each module senses: (F_ext, phi), N and rad (world), noise included
    rest_length: np.ndarray  # (L,) connector rest lengths, m
    lateral_velocity: np.ndarray | None = None  # (K, N) sideways track slip v_lat of each module, m/s
    # breakaway (force_limit_n): per link, the control step at which |F| first exceeded its limit
    # (it carries no force from that period on), -1 while intact; None: no link has a limit
    break_step: np.ndarray | None = None  # (L,) int

    @property
    def broken(self) -> np.ndarray:
        """(L,) bool: the links that broke during the run (all False without force limits)."""
        if self.break_step is None:
            return np.zeros(len(self.labels), bool)
        return np.asarray(self.break_step) >= 0

    @property
    def force_magnitude(self) -> np.ndarray:
        """(K, L) |F| per link, N."""
        return np.hypot(self.force[..., 0], self.force[..., 1])

    @property
    def stretch(self) -> np.ndarray:
        """(K, L) elongation |d| - L0 of each connector (negative: compressed), m."""
        return np.hypot(self.separation[..., 0], self.separation[..., 1]) - self.rest_length


@dataclass
class ModuleTrajectory:
    """Module log at the control instants: arrays shaped (K, N, dim)."""

    X: np.ndarray  # (K, N, 5) plant state at t_k (PLANT_STATE)
    logs: dict[str, np.ndarray]  # name -> (K, N, dim), the commands and references of step k (LOG_FIELDS)
    diverged: bool
    k_end: int  # number of control steps simulated
    C: np.ndarray | None = None  # (K, N, n_ctrl) controller state at t_k, before step k (the strategy's layout)
    X_end: np.ndarray | None = None  # (N, 5) plant state after the last simulated step
    links: LinkLog | None = None  # connector forces, when the modules are linked
    # with ``groups`` (independent runs side by side): per group, whether and when it diverged
    group_diverged: np.ndarray | None = None  # (G,) bool
    group_k_end: np.ndarray | None = None  # (G,) steps simulated of each group (its own run's k_end)
    group_X_end: np.ndarray | None = None  # (N, 5) per column, the state after its group's last step
    reading_error: np.ndarray | None = None  # (K, N, 5) what the controllers read of X at t_k, minus X (sensors, latency, estimator)

    def signal_names(self) -> tuple[str, ...]:
        """The names :meth:`sample` knows: the plant state's entries and groups (``x``, ``p``, ``V``, ...),
        the logged commands and references (``q_r``, ``tau``, ...), ``X`` and ``C``, and, linked,
        ``link_force``, ``link_separation`` and ``link_measured``."""
        names = ["X", *PLANT_STATE.entries, *PLANT_STATE.groups, *self.logs]
        if self.C is not None:
            names.append("C")
        if self.links is not None:
            names += ["link_force", "link_separation", "link_measured"]
        return tuple(dict.fromkeys(names))

    def sample(self, name: str) -> np.ndarray:
        """The named signal at the control instants, (K, N, dim); a scalar entry of the plant state
        (``x``, ``v`` ...) (K, N); links (K, L, 2), ``link_measured`` (K, N, 2). A view, not a copy.
        An unknown name is a KeyError listing :meth:`signal_names`."""
        if not isinstance(name, str):
            raise TypeError(f"name: expected a signal name (str), got {type(name).__name__}")
        if name == "X":
            return self.X
        if name in PLANT_STATE.entries or name in PLANT_STATE.groups:
            return self.X[..., PLANT_STATE.slice(name) if name in PLANT_STATE.groups else PLANT_STATE.index(name)]
        if name in self.logs:
            return self.logs[name]
        if name == "C" and self.C is not None:
            return self.C
        if self.links is not None and name in ("link_force", "link_separation", "link_measured"):
            return getattr(self.links, {"link_force": "force", "link_separation": "separation",
                                        "link_measured": "measured"}[name])
        raise KeyError(f"name: no signal {name!r} in this run; known: {list(self.signal_names())}")

    def group(self, g: int, columns, link_columns=None) -> "ModuleTrajectory":
        """The trajectory of group ``g`` (its module ``columns`` and, linked, its ``link_columns``)
        alone, as its own run would log it."""
        if self.group_k_end is None:
            raise ValueError("group: this trajectory was simulated without groups")
        k_end = int(self.group_k_end[g])
        cols = np.asarray(columns)

        def take(a, c=cols):  # C order, as a run's own log: reductions over it then sum in the same order
            return None if a is None else np.ascontiguousarray(a[:k_end, c])

        links = None
        if self.links is not None:
            lk, lc = self.links, np.asarray(link_columns)
            links = LinkLog(tuple(lk.labels[i] for i in lc), take(lk.force, lc), take(lk.separation, lc),
                            take(lk.measured), lk.rest_length[lc].copy(), take(lk.lateral_velocity),
                            None if lk.break_step is None else np.where(lk.break_step[lc] < k_end, lk.break_step[lc], -1))
        return ModuleTrajectory(take(self.X), {k: take(v) for k, v in self.logs.items()},
                                bool(self.group_diverged[g]), k_end, take(self.C), self.group_X_end[cols].copy(),
                                links, reading_error=take(self.reading_error))

    @property
    def position_error(self) -> np.ndarray:
        """(K, N) |p_i - p_i^d| at t_k, m."""
        return position_error(self.X, self.logs["q_r"])

    @property
    def sensed_position_error(self) -> np.ndarray:
        """(K, N) |p_i read - p_i^d| at t_k, m: the position error as the controllers read it (the
        sensed or estimated position against the desired one). Without a sensor model, latency or
        estimator the reading is the true position and this equals :attr:`position_error`."""
        if self.reading_error is None:
            return self.position_error
        return position_error(self.X + self.reading_error, self.logs["q_r"])

    @property
    def speed_error(self) -> np.ndarray:
        """(K, N) v_i - v_r,i at t_k, m/s."""
        return self.X[:, :, PLANT_STATE.index("v")] - self.logs["V_r"][:, :, VELOCITY.index("v")]


@functools.lru_cache(maxsize=None)
def compiled_module_period(options: LawOptions, substeps: int, backend: str = "compiled",
                           moving_slots: bool = False) -> ca.Function:
    """The module period on ``backend``: compiled once, shared by every formation size
    (``moving_slots``: the period of moving slots, ``slots[6]``, a slot schedule's)."""
    return prepare_recipe(*module_period_recipe(options, substeps, moving_slots), backend)


def module_period_recipe(options: LawOptions, substeps: int, moving_slots: bool = False):
    """``(recipe, build)`` of the module period (:func:`vrs_symbolic.sim.compiled.prepare_recipe`)."""
    if moving_slots:  # a separate recipe: the fixed period's (and its cached build) stays as it was
        return (f"module_period_function({options!r}, {substeps!r}, moving_slots=True)",
                lambda: module_period_function(options, substeps, moving_slots=True))
    return f"module_period_function({options!r}, {substeps!r})", lambda: module_period_function(options, substeps)


class _ForeignController(ca.Callback):
    """A Python callable with ``module_step``'s signature as a casadi Function (e.g. the generated C)."""

    def __init__(self, module_step, options: LawOptions):
        ca.Callback.__init__(self)
        self._step = module_step
        ref = options.controller_function()
        self._in = [ref.sparsity_in(i) for i in range(ref.n_in())]
        self._out = [ref.sparsity_out(i) for i in range(ref.n_out())]
        self.construct("foreign_module_step", {"enable_fd": False})

    def get_n_in(self):
        return len(STEP_INPUTS)

    def get_n_out(self):
        return len(STEP_OUTPUTS)

    def get_name_in(self, i):
        return STEP_INPUTS[i]

    def get_name_out(self, i):
        return STEP_OUTPUTS[i]

    def get_sparsity_in(self, i):
        return self._in[i]

    def get_sparsity_out(self, i):
        return self._out[i]

    def eval(self, arg):
        args = [np.asarray(a, float).ravel() for a in arg]
        args[-1] = float(args[-1][0])
        return [ca.DM(np.asarray(o, float).ravel()) for o in self._step(*args)]


#: Control periods per call of the mapped module period in :func:`simulate_modules` (``stretch_periods``).
MODULE_STRETCH = 64
_PER_PERIOD = ("q_F", "V_F", "force", "noise", "slots", "plant")  # the stretch's inputs that change per period


@functools.lru_cache(maxsize=8)
def _module_stretch(step: ca.Function, n_periods: int) -> ca.Function:
    """The mapped module period accumulated over ``n_periods`` periods on (X, C, R) (on the VM around it)."""
    return stretch_function(step, n_periods, 3, _PER_PERIOD, f"module_stretch{n_periods}")


def _blocks(a: np.ndarray) -> np.ndarray:
    """(S, cols, rows) per-period arrays as one (rows, S cols) input, period-major blocks."""
    return np.transpose(a, (2, 0, 1)).reshape(a.shape[2], -1)


def simulate_modules(vrs_pose, vrs_velocity, slots, X0, parameters: LoopParameters, *, dt: float, substeps: int,
                     options: LawOptions = LawOptions(), noise=None, force=None, resistance_scale=None, th_r0=None,
                     latency_periods: int = 0,
                     divergence_bound_m: float = 50.0, module_loop: str = "map", backend: str = "compiled",
                     module_step=None, plant=None, groups=None, estimator=None,
                     stretch_periods: int = MODULE_STRETCH) -> ModuleTrajectory:
    """Simulate N modules tracking the VRS motion given at the control instants.

    Parameters
    ----------
    vrs_pose : (K, 3) VRS pose q_F at t_k
    vrs_velocity : (K, 2) VRS (v_F, omega_F) commanded over step k
    slots : (2, N) slots (l_i, th_iF); or (K, 6, N) moving slots, per control period the rows of
        ``frames.MOVING_SLOT_ROWS`` (a slot schedule's, ``schedule.run.moving_slots_along``), run
        by the moving-slot module period (``module_period_function(..., moving_slots=True)``)
    X0 : (N, 5) initial module states (x, y, th, v, omega)
    parameters : LoopParameters
        Gains, nominal model, plant, admittance (and the baseline's PID gains).
    dt : control period, s
    substeps : plant RK4 steps per control period
    options : LawOptions
        The law variants and the module controller strategy.
    noise : (K, N, 5) or None; the sensor error added to each module's state X (x, y, th, v, omega)
        to give what its controller reads
    latency_periods : int
        The controllers read the state of this many control periods ago (plus ``noise``).
    force : (K, N, 2) or None; measured coupling force (F_ext, phi) for the admittance eq (9)
    resistance_scale : (K, N) or None; multiplies each module's plant resistance (force and
        moment) over control period k, e.g. a stick-slip ground (piecewise-constant random).
    th_r0 : (N,) initial held reference headings (default: the VRS heading)
    divergence_bound_m : position error beyond which the run stops as diverged
    module_loop : "map" (the module period mapped, one call per period) or "python"
    backend : "compiled" or "vm" (:func:`vrs_symbolic.sim.compiled.prepare`)
    module_step : a callable with the signature of the controller step replacing the casadi
        controller in the same module period (only with ``module_loop="python"``), e.g. the
        generated C.
    plant : (N, 13) or None
        Per-module plant parameter vectors (``ModelParams.layout()`` order) replacing
        ``parameters.plant`` (which every module gets by default).
    groups : (N,) integers 0..G-1 or None
        Columns that belong to independent runs simulated side by side (a campaign's trials x
        modules): a group that diverges stops being checked, and is logged up to its own
        divergence step, while the others run on (``group_k_end``, ``group_diverged``,
        ``group_X_end``; see :meth:`ModuleTrajectory.group`). The run ends when every group
        has diverged. Without groups, the first divergence ends the run.
    estimator : EstimatorParams or None
        Each module's controller reads the position of its Kalman filter
        (:class:`vrs_symbolic.sim.estimation.ColumnEstimators`) fed with the readings, instead
        of the raw reading; None: the raw reading.
    stretch_periods : int, default MODULE_STRETCH
        Periods per call with ``module_loop="map"``: the period accumulated over that many periods
        (``mapaccum`` around the same Function: the numbers of one call per period), the divergence
        checks after each call for each of its periods in order. 1, the Python loop, filters and a
        latency step period by period, as does the tail shorter than a stretch.
    """
    if isinstance(stretch_periods, bool) or not isinstance(stretch_periods, (int, np.integer)) or stretch_periods < 1:
        raise ValueError(f"stretch_periods: expected an integer >= 1, got {stretch_periods!r}")
    check_module_loop(module_loop, module_step)
    if not isinstance(options, LawOptions):
        raise TypeError(f"options: expected a LawOptions, got {type(options).__name__}")
    if not isinstance(parameters, LoopParameters):
        raise TypeError(f"parameters: expected a LoopParameters, got {type(parameters).__name__}")
    vrs_pose = np.asarray(vrs_pose, float)
    vrs_velocity = np.asarray(vrs_velocity, float)
    slots = np.asarray(slots, float)
    moving = slots.ndim == 3
    if not ((slots.ndim == 2 and slots.shape[0] == 2) or (moving and slots.shape[1] == 6 and len(slots) == len(vrs_pose))):
        raise ValueError(f"slots: expected shape (2, N) or ({len(vrs_pose)}, 6, N) (moving slots per period), got {slots.shape}")
    if moving and not np.all(np.isfinite(slots)):
        raise ValueError("slots: expected finite values")
    K, N = len(vrs_pose), slots.shape[-1]
    X0 = np.asarray(X0, float)
    if X0.shape != (N, PLANT_STATE.size):
        raise ValueError(f"X0: expected shape ({N}, {PLANT_STATE.size}) for {N} modules, got {X0.shape}")
    noise = checked_array("noise", noise, (K, N, MEASUREMENT_NOISE.size))  # errors of X
    latency_periods = check_latency(latency_periods)
    force = checked_array("force", force, (K, N, FORCE.size))
    state_layout = options.controller.state
    X = X0.T.copy()  # (5, N)
    C = state_layout.zeros(N)
    R = REFERENCE_STATE.zeros(N)
    R[REFERENCE_STATE.index("th_r_prev")] = checked_array("th_r0", th_r0, (N,), default=vrs_pose[0, 2])
    X_log = np.full((K, N, PLANT_STATE.size), np.nan)
    C_log = np.full((K, N, state_layout.size), np.nan)
    read_log = np.full((K, N, MEASUREMENT_NOISE.size), np.nan)
    logs = {k: np.full((K, N, d), np.nan) for k, d in LOG_FIELDS.items()}
    plant = parameters.plant if plant is None else plant
    plant_cols = plant_columns(plant, N)  # (13, N)
    plant_steps = None if resistance_scale is None else plant_parameters(plant, resistance_scale, K, N)
    if groups is None:
        members = [np.arange(N)]
    else:
        groups = np.asarray(groups)
        if (groups.shape != (N,) or not np.issubdtype(groups.dtype, np.integer) or groups.min() < 0
                or set(np.unique(groups)) != set(range(int(groups.max()) + 1))):
            raise ValueError(f"groups: expected {N} integers numbering the groups 0..G-1, got {groups!r}")
        members = [np.flatnonzero(groups == g) for g in range(int(groups.max()) + 1)]
    watch = DivergenceWatch(members, K, N, divergence_bound_m)
    fixed = {"slots": slots[0] if moving else slots, "gains": parameters.controller_vector(options),
             "model": parameters.model.to_vector(),
             "plant": plant_cols, "admittance": parameters.admittance.to_vector(), "dt": dt}

    if module_loop == "map":
        period = compiled_module_period(options, int(substeps), backend, moving)
        columns = N
    elif module_step is None:
        period, columns = compiled_module_period(options, int(substeps), backend, moving), 1
    else:
        # a casadi Function goes in as it is; a Python callable as a Callback, which casadi holds
        # by a raw pointer: `foreign` keeps it alive for the run
        foreign = module_step if isinstance(module_step, ca.Function) else _ForeignController(module_step, options)
        period, columns = module_period_function(options, int(substeps), controller=foreign, moving_slots=moving), 1
    f = FastFunction(formation_step_function(columns, options, substeps, period=period) if columns > 1 else period)

    def set_fixed(cols):
        for name, value in fixed.items():
            f.set(name, value if np.ndim(value) < 2 else value[:, cols])

    if module_loop == "map":
        set_fixed(slice(None))

    def period_map(k, X, C, R, error):
        if plant_steps is not None:
            f.set("plant", plant_steps[k].T)
        if moving:
            f.set("slots", slots[k])
        out = f(X, C, R, vrs_pose[k], vrs_velocity[k], force[k].T, error.T)
        shaped = [o.reshape((-1, N), order="F") for o in out]
        return shaped[0].copy(), shaped[1].copy(), shaped[2].copy(), [s.copy() for s in shaped[3:]]

    def period_python(k, X, C, R, error):
        outs = [np.empty((f.function.nnz_out(j), N)) for j in range(len(MODULE_PERIOD_OUTPUTS))]
        for i in range(N):
            set_fixed(slice(i, i + 1))
            if plant_steps is not None:
                f.set("plant", plant_steps[k, i])
            if moving:
                f.set("slots", slots[k][:, i])
            res = f(X[:, i], C[:, i], R[:, i], vrs_pose[k], vrs_velocity[k], force[k, i], error[i])
            for j, r in enumerate(res):
                outs[j][:, i] = r
        return outs[0], outs[1], outs[2], outs[3:]

    step = period_map if module_loop == "map" else period_python
    estimators = column_estimators(estimator, N, dt=dt, backend=backend)
    k_end = K
    S = int(stretch_periods) if module_loop == "map" and estimators is None and latency_periods == 0 else 1
    sf = FastFunction(_module_stretch(f.function, S)) if 1 < S <= K else None
    if sf is not None:
        for name, value in fixed.items():
            if name not in _PER_PERIOD:
                sf.set(name, value)
        names_out = [sf.function.name_out(j) for j in range(sf.function.n_out())]
    k = 0
    while k < K:
        if sf is not None and K - k >= S:
            # S periods in one call of the same period Function (the numbers of one call per period)
            sl = slice(k, k + S)
            sf.set("slots", np.concatenate(list(slots[sl]), axis=1) if moving else np.tile(fixed["slots"], (1, S)))
            sf.set("plant", np.tile(plant_cols, (1, S)) if plant_steps is None else _blocks(plant_steps[sl]))
            out = sf(X, C, R, vrs_pose[sl].T, vrs_velocity[sl].T, _blocks(force[sl]), _blocks(noise[sl]))
            res = {name: out[j].reshape((sf.function.size1_out(j), -1, S), order="F").transpose(0, 2, 1)
                   for j, name in enumerate(names_out)}  # (rows, S, N)
            X_log[sl] = np.concatenate([X[:, None], res["X_next"][:, :-1]], axis=1).transpose(1, 2, 0)
            C_log[sl] = np.concatenate([C[:, None], res["C_next"][:, :-1]], axis=1).transpose(1, 2, 0)
            read_log[sl] = noise[sl]
            for name in LOG_FIELDS:
                logs[name][sl] = res[name].transpose(1, 2, 0)
            pos_err = position_error(X_log[sl], logs["q_r"][sl])
            finite = np.isfinite(res["X_next"]).all(axis=0) & np.isfinite(res["C_next"]).all(axis=0)
            ended = watch.stretch(k, finite, pos_err, res["X_next"])
            last = S - 1 if ended is None else ended
            X, C, R = (res[n][:, last].copy() for n in ("X_next", "C_next", "R_next"))
            if ended is not None:
                k_end = k + ended + 1
                break
            k += S
            continue
        X_log[k], C_log[k] = X.T, C.T
        error = measurement_error(noise[k], X_log, k, X, latency_periods)
        if estimators is not None:
            error = estimators.reading_error(error, X)
        read_log[k] = error
        X_next, C, R, log = step(k, X, C, R, error)
        for name, val in zip(LOG_FIELDS, log):
            logs[name][k] = val.T
        pos_err = position_error(X.T, logs["q_r"][k])
        X = X_next
        if watch.step(k, np.isfinite(X_next).all(axis=0) & np.isfinite(C).all(axis=0), pos_err, X_next):
            k_end = k + 1
            break
        k += 1
    watch.finish(X)
    logs = {k: v[:k_end] for k, v in logs.items()}
    out = ModuleTrajectory(X_log[:k_end], logs, bool(watch.diverged.all()), k_end, C_log[:k_end], X.T.copy(),
                           reading_error=read_log[:k_end])
    if groups is not None:
        out.group_diverged, out.group_k_end, out.group_X_end = watch.diverged, watch.k_end, watch.X_end
    return out
