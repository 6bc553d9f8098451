"""The tuning objective: the formation's closed loop unrolled in CasADi, and the same figure
computed from an exact simulation.

A :class:`TuningCase` is one (scenario, noise seed) with everything the module loop is driven
by precomputed: the VRS motion does not depend on the module gains, so the VRS trajectory,
the measured-speed noise, the initial module states and the reference speeds are data.

The cost of a case (:class:`ObjectiveSpec`) over the control steps k in the window
``t_k >= settle_s`` (and ``t_k < horizon_s``), averaged over steps and modules::

    J = mean_k,i [ rho(|p_i(t_k) - p_i^d(t_k)|) + w_effort |tau_i,k|^2 / (2 tau_max^2)
                   + w_rate |tau_i,k - tau_i,k-1|^2 / (2 (tau_max / T)^2) ]

``rho`` is the guarded tracking loss: ``"squared"`` rho(e) = c^2 log(1 + e^2 / c^2) (equal to
e^2 to within 1 % for e < 0.14 c, growing only logarithmically once a loop diverges, so the
objective stays finite with a useful gradient), or ``"abs"`` rho(e) = c log(1 + |e|_d / c) with
|e|_d = sqrt(e^2 + d^2) - d, d = 1 mm (the figure the metrics report, mean |e|). ``c`` is
``error_cap_m``. tau is the applied (saturated) torque; the effort and rate terms are
dimensionless per tau_max, so the weights are in m^2 (squared loss) or m (abs loss).

:func:`trajectory_cost_function` unrolls ``formation_step`` (one control period of N modules,
:func:`vrs_symbolic.sim.modules.formation_step_function`) with ``mapaccum`` over K periods:
single shooting, all data as inputs so one compiled Function serves every case with the same
(N, K, readings). The optimisation may use a coarser plant (``substeps``) and the smooth
surrogate tanh(x/w) of sgn (``sign_width``); :func:`exact_case_cost` computes the same J from
a :func:`vrs_symbolic.sim.simulate` run with the exact laws and the scenario's own rates,
which is what every reported figure uses.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from vrs_symbolic.formation import Formation
from vrs_symbolic.params import AdmittanceParams, GainSet, ModelParams, ModuleGains
from vrs_symbolic.scenarios import Scenario
from vrs_symbolic.sim import initial_module_states, resolve_inputs
from vrs_symbolic.sim.compiled import FastFunction, prepare
from vrs_symbolic.sim.modules import V_HOLD, formation_step_function
from vrs_symbolic.sim.vrs import simulate_vrs
from vrs_symbolic.symbolic.frames import module_reference_function
from vrs_symbolic.symbolic.smc import CTRL_STATE_SIZE

__all__ = [
    "LOSSES",
    "ObjectiveSpec",
    "TuningCase",
    "build_case",
    "trajectory_cost_function",
    "CaseEvaluator",
    "exact_case_cost",
]

LOSSES = ("squared", "abs")
ABS_SMOOTHING_M = 1e-3  # d of the smooth |e|
STATE_ROWS = 5 + CTRL_STATE_SIZE + 2 + 2  # plant X, controller C, reference R, previous torque


@dataclass(frozen=True)
class ObjectiveSpec:
    """What the tuner minimises, and how the closed loop is unrolled for the gradients.

    Parameters
    ----------
    loss : {"squared", "abs"}
        Tracking loss rho (module doc).
    error_cap_m : float
        c of the guarded loss, m.
    w_effort : float
        Weight of the mean normalised squared torque.
    w_rate : float
        Weight of the mean normalised squared torque rate.
    settle_s : float
        Steps before this time are not counted (the metrics' "after 5 s").
    horizon_s : float or None
        Only the steps before this time are simulated in the optimisation (None: the whole
        scenario).
    substeps : int or None
        Plant RK4 substeps per control period in the optimisation (None: the scenario's).
    sign_width : float or None
        Width of the tanh surrogate of sgn in the optimisation (None: exact sgn).
    aggregate : {"mean", "max"}
        Mean or worst case over the cases (scenarios x seeds).
    """

    loss: str = "squared"
    error_cap_m: float = 1.0
    w_effort: float = 1e-3
    w_rate: float = 1e-4
    settle_s: float = 5.0
    horizon_s: float | None = None
    substeps: int | None = 10
    sign_width: float | None = 0.02
    aggregate: str = "mean"

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise ValueError(f"--loss: expected one of {LOSSES}, got {self.loss!r}")
        if self.aggregate not in ("mean", "max"):
            raise ValueError(f"--aggregate: expected 'mean' or 'max', got {self.aggregate!r}")
        for name in ("error_cap_m",):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive number, got {v!r}")
        for name in ("w_effort", "w_rate", "settle_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: expected a number >= 0, got {v!r}")
        if self.horizon_s is not None and not (math.isfinite(self.horizon_s) and self.horizon_s > self.settle_s):
            raise ValueError(f"--horizon: expected a time > --settle ({self.settle_s} s), got {self.horizon_s!r}")
        if self.substeps is not None and (int(self.substeps) != self.substeps or self.substeps < 1):
            raise ValueError(f"--substeps: expected a positive integer, got {self.substeps!r}")
        if self.sign_width is not None and not (math.isfinite(self.sign_width) and self.sign_width > 0):
            raise ValueError(f"--sign-width: expected a positive number, got {self.sign_width!r}")

    @property
    def loss_parameters(self) -> np.ndarray:
        return np.array([self.error_cap_m, self.w_effort, self.w_rate])

    def describe(self) -> str:
        rho = ("c^2 log(1 + e^2/c^2)" if self.loss == "squared" else "c log(1 + |e|/c)")
        return (f"{self.aggregate} over cases of mean_(t >= {self.settle_s:g} s, modules) [rho(e) + w_effort |tau/tau_max|^2/2 "
                f"+ w_rate |dtau/(tau_max T)|^2/2], rho(e) = {rho}, c = {self.error_cap_m:g} m")


@dataclass
class TuningCase:
    """One (scenario, seed) with the module loop's inputs precomputed (module doc).

    Arrays: ``vrs_pose`` (K, 3), ``vrs_velocity`` (K, 2), ``noise`` (K, N, 2), ``X0`` (N, 5),
    ``slots`` (2, N), ``reference_speed`` and ``reference_yaw_rate`` (K, N), ``t`` (K,).
    """

    label: str
    scenario: Scenario
    seed: int
    gains: GainSet  # base gains with the scenario's overrides applied
    path: Any
    formation: Formation
    vrs_pose: np.ndarray
    vrs_velocity: np.ndarray
    noise: np.ndarray
    X0: np.ndarray
    slots: np.ndarray
    t: np.ndarray
    reference_speed: np.ndarray
    reference_yaw_rate: np.ndarray
    path_override: Any = None
    formation_override: Any = None
    extra: dict = field(default_factory=dict)

    @property
    def n_modules(self) -> int:
        return self.formation.n_modules

    @property
    def dt(self) -> float:
        return self.scenario.dt

    def n_steps(self, spec: ObjectiveSpec) -> int:
        """Control steps in the optimisation horizon."""
        K = len(self.t)
        if spec.horizon_s is None:
            return K
        return int(min(K, math.floor(spec.horizon_s / self.dt + 1e-9)))

    def weights(self, spec: ObjectiveSpec, K: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per-step weights (tracking/effort, torque rate), each summing to 1 over the window."""
        K = self.n_steps(spec) if K is None else K
        t = self.t[:K]
        w = (t >= spec.settle_s - 1e-9).astype(float)
        if w.sum() == 0:
            raise ValueError(f"case {self.label!r}: no control step after --settle {spec.settle_s} s within the horizon")
        w_rate = w.copy()
        w_rate[0] = 0.0  # no torque before the first step: no rate there
        return w / w.sum(), w_rate / max(w_rate.sum(), 1.0)


def _reference_motion(sc: Scenario, gs: GainSet, fm: Formation, vrs_pose, vrs_velocity):
    """(K, N) module reference speed and yaw rate, from ``module_reference`` (eqs (7)-(14))."""
    K = len(vrs_pose)
    ref = module_reference_function(sc.omega_r).map(K)
    speeds, rates = np.zeros((K, fm.n_modules)), np.zeros((K, fm.n_modules))
    slots = fm.slots()
    for i in range(fm.n_modules):
        _, V_r, _ = ref(vrs_pose.T, vrs_velocity.T, slots[:, i], np.zeros(2), np.zeros((2, K)),
                        gs.admittance.to_vector(), sc.dt, V_HOLD)
        V_r = np.asarray(V_r)
        speeds[:, i], rates[:, i] = V_r[0], V_r[1]
    return speeds, rates


def build_case(scenario, *, seed: int | None = None, gains=None, path=None, formation=None,
               label: str | None = None) -> TuningCase:
    """The drive inputs of one case, exactly as :func:`vrs_symbolic.sim.simulate` builds them.

    Raises
    ------
    ValueError
        The scenario has no formation (VRS only) or does not run the VRS controller.
    """
    sc, gs, path_obj, fm = resolve_inputs(scenario, gains=gains, path=path, formation=formation)
    if fm is None:
        raise ValueError(f"scenario {sc.name!r} has no formation (VRS only): there are no module gains to tune on it; "
                         "pick a coordinated-motion scenario (e.g. fig9, fig10)")
    controller = getattr(sc, "controller", "vrs_asmc")
    if controller != "vrs_asmc":
        raise ValueError(f"scenario {sc.name!r} runs the {controller!r} baseline, not the module controller "
                         "whose gains are tuned")
    custom_start = path is not None
    if custom_start:
        q_F0, v0 = np.array([*path_obj.point_at(0.0), path_obj.heading_at(0.0)]), 0.0
    else:
        q_F0, v0 = np.asarray(sc.initial_pose, float), sc.initial_speed
    # mirrors vrs_symbolic.sim.simulate: same VRS run, same module start, same noise draw
    vrs = simulate_vrs(path_obj, gs.pursuit, initial_pose=q_F0, initial_speed=v0, dt=sc.dt, duration=sc.duration_s,
                       substeps=sc.vrs_substeps, lookahead=sc.lookahead, reading=sc.reading)
    X0 = initial_module_states(sc, fm, q_F0, use_listed=not custom_start and formation is None)
    K, N = len(vrs), fm.n_modules
    seed = sc.seed if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    noise = np.zeros((K, N, 2))
    if sc.speed_noise_mps > 0:
        noise[:, :, 0] = rng.uniform(-sc.speed_noise_mps, sc.speed_noise_mps, size=(K, N))
    vrs_velocity = np.column_stack([vrs["v"], vrs["omega"]])
    speeds, rates = _reference_motion(sc, gs, fm, vrs.pose, vrs_velocity)
    if label is None:
        label = sc.name + (f"#seed{seed}" if sc.speed_noise_mps > 0 else "")
    return TuningCase(label=label, scenario=sc, seed=seed, gains=gs, path=path_obj, formation=fm,
                      vrs_pose=vrs.pose, vrs_velocity=vrs_velocity, noise=noise, X0=X0, slots=fm.slots(),
                      t=np.asarray(vrs["t"], float), reference_speed=speeds, reference_yaw_rate=rates,
                      path_override=path, formation_override=formation)


@functools.lru_cache(maxsize=None)
def trajectory_cost_function(n_modules: int, n_steps: int, omega_r: str = "vrs", resolution: str = "exact",
                             mapping: str = "model", substeps: int = 10, sign_width: float | None = 0.02,
                             loss: str = "squared") -> tuple[ca.Function, ca.Function]:
    """The unrolled closed loop of one case as two casadi Functions of the gains.

    ``trajectory_cost(gains[8], x0[16N], q_F[3xK], V_F[2xK], noise[2NxK], w[1xK], w_rate[1xK],
    slots[2xN], model[13], plant[13], admittance[2], dt, loss_par[3]) -> (J, terms[3])`` with
    ``terms = (tracking, effort, rate)`` and ``trajectory_cost_grad`` with the same inputs
    ``-> (J, dJ/dgains[8])`` (reverse-mode AD through the ``mapaccum``).

    ``x0`` stacks vec(X) (5xN plant states), vec(C) (7xN controller states), vec(R) (2xN
    reference states) and vec(tau_prev) (2xN). ``noise`` rows are (v, omega) of module 0,
    then module 1, ... ``loss_par = (error_cap_m, w_effort, w_rate)``.
    """
    if loss not in LOSSES:
        raise ValueError(f"loss: expected one of {LOSSES}, got {loss!r}")
    N, K = int(n_modules), int(n_steps)
    F = formation_step_function(N, omega_r, resolution, mapping, int(substeps), sign_width)
    x = ca.MX.sym("x", STATE_ROWS * N)
    q_F, V_F, noise = ca.MX.sym("q_F", 3), ca.MX.sym("V_F", 2), ca.MX.sym("noise", 2 * N)
    w, w_rate = ca.MX.sym("w"), ca.MX.sym("w_rate")
    gains = ca.MX.sym("gains", ModuleGains.size())
    slots, model = ca.MX.sym("slots", 2, N), ca.MX.sym("model", ModelParams.size())
    plant, adm, dt = ca.MX.sym("plant", ModelParams.size()), ca.MX.sym("admittance", AdmittanceParams.size()), ca.MX.sym("dt")
    loss_par = ca.MX.sym("loss_par", 3)
    c_cap, w_eff, w_rt = loss_par[0], loss_par[1], loss_par[2]
    o1, o2, o3 = 5 * N, (5 + CTRL_STATE_SIZE) * N, (7 + CTRL_STATE_SIZE) * N
    X = ca.reshape(x[0:o1], 5, N)
    C = ca.reshape(x[o1:o2], CTRL_STATE_SIZE, N)
    R = ca.reshape(x[o2:o3], 2, N)
    tau_prev = ca.reshape(x[o3:], 2, N)
    X_next, C_next, R_next, q_r, V_r, e, V_c, s, tau, tau_cmd = F(
        X, C, R, q_F, V_F, ca.MX.zeros(2, N), ca.reshape(noise, 2, N), slots, gains, model, plant, adm, dt)
    err2 = ca.sum1((X[0:2, :] - q_r[0:2, :]) ** 2)  # |p_i - p_i^d|^2 at t_k, as ModuleTrajectory.position_error
    if loss == "squared":
        rho = c_cap**2 * ca.log1p(err2 / c_cap**2)
    else:
        rho = c_cap * ca.log1p((ca.sqrt(err2 + ABS_SMOOTHING_M**2) - ABS_SMOOTHING_M) / c_cap)
    tau_max = model[ModelParams.layout().index("tau_max")]
    effort = ca.sum1(tau**2) / (2 * tau_max**2)
    rate = ca.sum1((tau - tau_prev) ** 2) / (2 * (tau_max / dt) ** 2)
    tracking_k = w * ca.sum2(rho) / N
    effort_k = w * w_eff * ca.sum2(effort) / N
    rate_k = w_rate * w_rt * ca.sum2(rate) / N
    x_next = ca.vertcat(ca.vec(X_next), ca.vec(C_next), ca.vec(R_next), ca.vec(tau))
    step = ca.Function("tuning_step", [x, q_F, V_F, noise, w, w_rate, gains, slots, model, plant, adm, dt, loss_par],
                       [x_next, ca.vertcat(tracking_k, effort_k, rate_k)])
    unrolled = step.mapaccum("tuning_unrolled", K)
    ins = [ca.MX.sym("x0", STATE_ROWS * N), ca.MX.sym("q_F", 3, K), ca.MX.sym("V_F", 2, K), ca.MX.sym("noise", 2 * N, K),
           ca.MX.sym("w", 1, K), ca.MX.sym("w_rate", 1, K)]
    consts = [gains, slots, model, plant, adm, dt, loss_par]
    _, terms_k = unrolled(*ins, gains, slots, model, plant, adm, dt, loss_par)
    terms = ca.sum2(terms_k)
    J = ca.sum1(terms)
    names = ["gains", "x0", "q_F", "V_F", "noise", "w", "w_rate", "slots", "model", "plant", "admittance", "dt", "loss_par"]
    args = [gains, *ins, *consts[1:]]
    tag = f"n{N}_k{K}_s{int(substeps)}_{loss}"
    cost = ca.Function(f"trajectory_cost_{tag}", args, [J, terms], names, ["J", "terms"])
    grad = ca.Function(f"trajectory_cost_grad_{tag}", args, [J, ca.gradient(J, gains)], names, ["J", "dJ_dgains"])
    return cost, grad


class CaseEvaluator:
    """J(gains) and dJ/dgains of one case, on compiled Functions with the data pre-bound.

    Parameters
    ----------
    case : TuningCase
    spec : ObjectiveSpec
    backend : {"compiled", "vm"}
        ``compiled`` generates C and builds it (cached by graph); ``vm`` evaluates on casadi's
        virtual machine (no compiler needed, slower).
    gradients : bool
        Also prepare the gradient Function (ipopt); CMA-ES needs only J.
    """

    def __init__(self, case: TuningCase, spec: ObjectiveSpec, *, backend: str = "compiled", gradients: bool = True):
        self.case, self.spec = case, spec
        sc = case.scenario
        K = case.n_steps(spec)
        self.K = K
        substeps = sc.plant_substeps if spec.substeps is None else int(spec.substeps)
        cost, grad = trajectory_cost_function(case.n_modules, K, sc.omega_r, sc.resolution, sc.mapping, substeps,
                                              spec.sign_width, spec.loss)
        self._cost = FastFunction(prepare(cost, backend))
        self._grad = FastFunction(prepare(grad, backend)) if gradients else None
        N = case.n_modules
        R0 = np.zeros((2, N))
        R0[0] = case.vrs_pose[0, 2]  # th_r held at the VRS heading, as simulate_modules
        x0 = np.concatenate([case.X0.T.ravel(order="F"), np.zeros(CTRL_STATE_SIZE * N), R0.ravel(order="F"),
                             np.zeros(2 * N)])
        w, w_rate = case.weights(spec, K)
        noise = case.noise[:K].transpose(1, 2, 0).reshape(2 * N, K)  # rows: (v, omega) of module 0, 1, ...
        gs = case.gains
        data = [x0, case.vrs_pose[:K].T, case.vrs_velocity[:K].T, noise, w[None, :], w_rate[None, :], case.slots,
                gs.model.to_vector(), gs.plant_model.to_vector(), gs.admittance.to_vector(), case.dt, spec.loss_parameters]
        for f in (self._cost, self._grad):
            if f is not None:
                for i, value in enumerate(data, start=1):
                    f.set(i, value)

    def cost(self, gains_vector) -> float:
        return float(self._cost(np.asarray(gains_vector, float))[0][0])

    def terms(self, gains_vector) -> np.ndarray:
        return np.array(self._cost(np.asarray(gains_vector, float))[1], float)

    def cost_and_gradient(self, gains_vector) -> tuple[float, np.ndarray]:
        if self._grad is None:
            raise RuntimeError("CaseEvaluator was built without gradients")
        J, dJ = self._grad(np.asarray(gains_vector, float))
        return float(J[0]), np.array(dJ, float)


def exact_case_cost(result, case: TuningCase, spec: ObjectiveSpec) -> dict[str, float]:
    """The objective of ``case`` from an exact :func:`vrs_symbolic.sim.simulate` result.

    Same formula as :func:`trajectory_cost_function` on the same horizon. A run that diverged
    within the horizon has J = inf.
    """
    mods = result.modules
    K = case.n_steps(spec)
    if result.diverged and mods.k_end < K:
        return {"J": math.inf, "tracking": math.inf, "effort": math.inf, "rate": math.inf}
    w, w_rate = case.weights(spec, K)
    err = mods.position_error[:K]
    c = spec.error_cap_m
    if spec.loss == "squared":
        rho = c**2 * np.log1p(err**2 / c**2)
    else:
        rho = c * np.log1p((np.sqrt(err**2 + ABS_SMOOTHING_M**2) - ABS_SMOOTHING_M) / c)
    tau = mods.logs["tau"][:K]
    tau_prev = np.concatenate([np.zeros((1,) + tau.shape[1:]), tau[:-1]], axis=0)
    tau_max = case.gains.model.tau_max
    effort = np.sum(tau**2, axis=2) / (2 * tau_max**2)
    rate = np.sum((tau - tau_prev) ** 2, axis=2) / (2 * (tau_max / case.dt) ** 2)
    tracking = float(np.sum(w[:, None] * rho) / case.n_modules)
    eff = float(spec.w_effort * np.sum(w[:, None] * effort) / case.n_modules)
    rt = float(spec.w_rate * np.sum(w_rate[:, None] * rate) / case.n_modules)
    return {"J": tracking + eff + rt, "tracking": tracking, "effort": eff, "rate": rt}


def with_spec(spec: ObjectiveSpec, **changes) -> ObjectiveSpec:
    return replace(spec, **changes)
