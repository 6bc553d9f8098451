"""The tuning objective: the formation's closed loop unrolled in CasADi, and the same figure
computed from an exact simulation.

A :class:`TuningCase` is one (scenario, noise seed) with everything the module loop is driven
by precomputed: the VRS motion does not depend on the module gains, so the VRS trajectory,
the measured-speed noise, the initial module states and the reference speeds are data.

The cost of a case (:class:`ObjectiveSpec`) over the control steps k in the window
``t_k >= settle_s`` (and ``t_k < horizon_s``), averaged over steps and modules::

    J = mean_k,i [ rho(|p_i(t_k) - p_i^d(t_k)|) + w_effort |tau_i,k|^2 / (2 tau_max^2)
                   + w_rate |(tau_i,k - tau_i,k-1) / T|^2 / (2 tau_max^2) ]

``rho`` is the guarded tracking loss: ``"squared"`` rho(e) = c^2 log(1 + e^2 / c^2) (equal to
e^2 to within 1 % for e < 0.14 c, growing only logarithmically once a loop diverges, so the
objective stays finite with a useful gradient), or ``"abs"`` rho(e) = c log(1 + |e|_d / c) with
|e|_d = sqrt(e^2 + d^2) - d, d = 1 mm (the figure the metrics report, mean |e|). ``c`` is
``error_cap_m``. tau is the applied (saturated) torque, per tau_max, so the effort term is
dimensionless and the rate term is in 1/s^2: w_effort is in m^2 and w_rate in m^2 s^2 with the
squared loss (m and m s^2 with the abs loss). With ``normalize`` every case's cost is divided
by its value at the start gains, so that cases of very different error levels count alike.

The optimisation evaluates the loop that runs: :func:`vrs_symbolic.symbolic.unrolled.unrolled_function`
accumulates over K periods (``mapaccum``, single shooting) the formation's period Function
that the simulator steps -- linked (connector forces, admittance eqs (9)-(10), one plant of
all modules and links) when the scenario runs its formation's links, the independent modules
otherwise -- with the case's law options (:func:`vrs_symbolic.sim.law_options`: the gain set's
rate-aware switches merged by ``LawOptions.with_rate_aware``) and the tuned gains as symbolic
inputs; the VRS motion and all other data are inputs, so one compiled Function serves every
case with the same structure. The same loop carries the forward sensitivities with respect to
the tuned gains, which give the exact gradient and a Gauss-Newton Hessian in one pass. The
optimisation may use a coarser plant (``substeps``) and the smooth surrogate tanh(x/w) of sgn
(``sign_width``); :func:`exact_case_cost` computes the same J from a
:func:`vrs_symbolic.sim.simulate` run with the exact laws and the scenario's own rates, which is
what every reported figure uses. With the scenario's substeps and the exact sgn the unrolled J
equals the simulation's to rounding (tests check it, linked and unlinked).

Truncated sensitivities (``sensitivity_window_s``, default 20 s). Near the edge of sampled-data
stability (fig9 at 10 Hz: module reference speeds up to 13 m/s) the closed loop is so
sensitive that J over the whole horizon is rugged: 0.5 % in one gain moves it by 10 % and
more (``vrs landscape``), and the exact gradient describes that wrinkle, not the trend. The
sensitivity S = dx/dg is therefore restarted from zero every window, as in truncated
back-propagation through time: the gradient becomes that of the sum of the windows' costs with
each window's initial state held at the simulated one. The trajectory and J themselves stay
exact (the line search judges real values); a window as long as the horizon, or None, gives
the exact gradient. The default window, 20 s, is about twice the slowest time constant of the
paper's closed loop (on the sliding surface the integral of eq (22) decays as exp(-k_s0 t),
1/k_s0 = 10 s), so a perturbation has mostly been forgotten by the end of a window;
``bench/bench_tune.py --sweep`` measures the choice against the exact gradient and other
windows on three tuning problems.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from vrs_symbolic.formation import Formation
from vrs_symbolic.params import GainSet, ModuleGains
from vrs_symbolic.scenarios import Scenario, load_scenario
from vrs_symbolic.sim import RunPlan, drive_inputs, loop_parameters, plan_run
from vrs_symbolic.sim.compiled import FastFunction, prepare
from vrs_symbolic.sim.modules import plant_parameters
from vrs_symbolic.symbolic.controllers import LawOptions
from vrs_symbolic.symbolic.layouts import VELOCITY
from vrs_symbolic.symbolic.loop import LOSSES, reference_trajectory_function, stage_cost_function
from vrs_symbolic.symbolic.unrolled import unrolled_function, unrolled_state_layouts

__all__ = [
    "LOSSES",
    "ObjectiveSpec",
    "TuningCase",
    "build_case",
    "CaseEvaluator",
    "exact_case_cost",
]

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
    normalize : bool
        Divide each case's cost by its value at the start gains.
    sensitivity_window_s : float or None
        Truncate the forward sensitivities every this many seconds (None: the exact gradient
        of the whole horizon). Default 20 s (module doc, "Truncated sensitivities").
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
    normalize: bool = False
    sensitivity_window_s: float | None = 20.0

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise ValueError(f"loss: expected one of {LOSSES}, got {self.loss!r}")
        if self.aggregate not in ("mean", "max"):
            raise ValueError(f"aggregate: expected 'mean' or 'max', got {self.aggregate!r}")
        for name in ("error_cap_m",):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive number, got {v!r}")
        for name in ("w_effort", "w_rate", "settle_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: expected a number >= 0, got {v!r}")
        if self.horizon_s is not None and not (math.isfinite(self.horizon_s) and self.horizon_s > self.settle_s):
            raise ValueError(f"horizon_s: expected a time > settle_s ({self.settle_s} s), got {self.horizon_s!r}")
        if self.substeps is not None and (int(self.substeps) != self.substeps or self.substeps < 1):
            raise ValueError(f"substeps: expected a positive integer, got {self.substeps!r}")
        if self.sign_width is not None and not (math.isfinite(self.sign_width) and self.sign_width > 0):
            raise ValueError(f"sign_width: expected a positive number, got {self.sign_width!r}")
        w = self.sensitivity_window_s
        if w is not None and not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0):
            raise ValueError(f"sensitivity_window_s: expected a positive number of seconds, or None for the exact "
                             f"gradient, got {w!r}")

    @property
    def loss_parameters(self) -> np.ndarray:
        return np.array([self.error_cap_m, self.w_effort, self.w_rate])

    def describe(self) -> str:
        rho = ("c^2 log(1 + e^2/c^2)" if self.loss == "squared" else "c log(1 + |e|/c)")
        return (f"{self.aggregate} over cases of mean_(t >= {self.settle_s:g} s, modules) [rho(e) + w_effort |tau/tau_max|^2/2 "
                f"+ w_rate |dtau/T|^2/(2 tau_max^2)], rho(e) = {rho}, c = {self.error_cap_m:g} m"
                + ("; each case divided by its value at the start gains" if self.normalize else ""))

    def sensitivity_keep(self, dt: float, n_steps: int) -> np.ndarray:
        """(1, K) factors of the sensitivity after each step: 0 where a window ends, else 1."""
        keep = np.ones((1, int(n_steps)))
        if self.sensitivity_window_s is not None:
            steps = max(1, int(round(self.sensitivity_window_s / dt)))
            keep[0, steps - 1::steps] = 0.0
        return keep


@dataclass
class TuningCase:
    """One (scenario, seed) with the module loop's inputs precomputed (module doc).

    Arrays (K control steps, N modules): ``vrs_pose`` (K, 3), ``vrs_velocity`` (K, 2),
    ``noise`` (K, N, 5) measurement errors of X, ``plant`` (K, N, 13) plant parameters of each module over each period
    (stick-slip ground varies them), ``X0`` (N, 5), ``slots`` (2, N), ``q_r`` (K, N, 3) and
    ``V_r`` (K, N, 2) module references without coupling force (eqs (7)-(14); they do not depend
    on the module gains; linked, the admittance adds a correction that does: the loop computes
    its own, these serve the stability constraint), ``t`` (K,). ``options``: the law options the
    simulator runs the case with (:func:`vrs_symbolic.sim.law_options`); ``links``: the
    formation's links when the case runs linked (else None), with ``force_noise`` ((K, N, 2) or
    None) and the eq (9) switch ``admittance_on``; ``plan``: the :class:`~vrs_symbolic.sim.RunPlan`
    they come from.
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
    plant: np.ndarray
    X0: np.ndarray
    slots: np.ndarray
    t: np.ndarray
    q_r: np.ndarray
    V_r: np.ndarray
    options: LawOptions = field(default_factory=LawOptions)
    links: Any = None  # vrs_symbolic.sim.linked.LinkedModules
    force_noise: np.ndarray | None = None
    admittance_on: bool = False
    path_override: Any = None
    formation_override: Any = None
    extra: dict = field(default_factory=dict)
    plan: RunPlan | None = None  # the run plan the case was built from (its law options, links, switches)

    @property
    def linked(self) -> bool:
        """Whether the case runs its formation's links (the tuner's loop is then the linked one)."""
        return self.links is not None

    @property
    def n_modules(self) -> int:
        return self.formation.n_modules

    @property
    def dt(self) -> float:
        return self.scenario.dt

    @property
    def reference_speed(self) -> np.ndarray:
        """(K, N) module reference speed v_r, m/s."""
        return self.V_r[:, :, VELOCITY.index("v")]

    @property
    def reference_yaw_rate(self) -> np.ndarray:
        """(K, N) module reference yaw rate omega_r, rad/s."""
        return self.V_r[:, :, VELOCITY.index("omega")]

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
            raise ValueError(f"case {self.label!r}: no control step after settle_s = {spec.settle_s} s within the horizon")
        w_rate = w.copy()
        w_rate[0] = 0.0  # no torque before the first step: no rate there
        return w / w.sum(), w_rate / max(w_rate.sum(), 1.0)


def build_case(scenario, *, seed: int | None = None, gains=None, path=None, formation=None,
               label: str | None = None, links: bool | None = None) -> TuningCase:
    """The drive inputs of one case, exactly as :func:`vrs_symbolic.sim.simulate` builds them.

    ``links``: as for :func:`~vrs_symbolic.sim.simulate` (None: the scenario's ``[links]
    enabled``; the case runs linked when that is on and the formation has links).

    Raises
    ------
    ValueError
        The scenario has no formation (VRS only), runs the baseline controller, or reads its state
        with a latency or through an estimator (the unrolled loop has neither).
    """
    from vrs_symbolic.schedule.run import refuse_passages

    if not isinstance(scenario, Scenario) and isinstance(scenario, str | os.PathLike):
        scenario = load_scenario(scenario)
    if isinstance(scenario, Scenario):
        refuse_passages(scenario, "the tuner")  # issue 21: the unrolled loop has fixed slots
    # the case's plan, as simulate makes it (its own duration, also on a path of one's own)
    plan = plan_run(scenario, gains=gains, path=path, formation=formation, seed=seed, links=links,
                    duration_s=scenario.duration_s if path is not None and isinstance(scenario, Scenario) else None)
    sc, gs, path_obj, fm = plan.scenario, plan.gains, plan.path, plan.formation
    if fm is None:
        raise ValueError(f"scenario {sc.name!r} has no formation (VRS only): there are no module gains to tune on it; "
                         "pick a coordinated-motion scenario (e.g. fig9, fig10)")
    if sc.controller != "vrs_asmc":
        raise ValueError(f"scenario {sc.name!r} runs the {sc.controller!r} baseline, not the module controller "
                         "whose gains are tuned; pick a scenario with controller = 'vrs_asmc' (the baseline's own "
                         "constants are tuned with --params bearing_blend_m,blend_exponent,derivative_filter_s: "
                         "vrs_symbolic.tune.baseline)")
    if sc.sensors.latency_periods:
        # the unrolled loop reads the present state: with a latency it would optimise another loop
        raise ValueError(f"scenario {sc.name!r}: sensors.latency_periods = {sc.sensors.latency_periods}: the tuner's "
                         "unrolled loop has no measurement latency; tune on a scenario without one")
    if sc.sensors.estimator != "none":
        # the unrolled loop feeds the controllers the readings: a filter in between would be another loop
        raise ValueError(f"scenario {sc.name!r}: sensors.estimator = {sc.sensors.estimator!r}: the tuner's unrolled "
                         "loop has no state estimator; tune on a scenario with estimator = 'none'")
    # the drive as simulate's, without the schedule's speed limit (the tuner refuses schedules) or a lap's stop
    drive = drive_inputs(sc, gs, path_obj, fm, custom_path=plan.custom_path, custom_formation=plan.custom_formation,
                         seed=plan.seed)
    vrs, X0, noise, seed = drive.vrs, drive.X0, drive.noise, drive.seed
    K, N = len(vrs), fm.n_modules
    plant = (np.tile(gs.plant_model.to_vector(), (K, N, 1)) if drive.resistance is None
             else plant_parameters(gs.plant_model, drive.resistance, K, N))
    vrs_velocity = drive.vrs_velocity
    options = plan.law_options  # the options the simulator runs this case with
    q_r, V_r = module_references(sc, gs, fm, drive, options)
    if label is None:
        label = sc.name + (f"-seed{seed}" if sc.speed_noise_mps > 0 else "")
    linked = plan.linked
    return TuningCase(label=label, scenario=sc, seed=seed, gains=gs, path=path_obj, formation=fm,
                      vrs_pose=vrs.pose, vrs_velocity=vrs_velocity, noise=noise, plant=plant, X0=X0, slots=fm.slots(),
                      t=np.asarray(vrs["t"], float), q_r=q_r, V_r=V_r, options=options, links=plan.links,
                      force_noise=drive.force_noise if linked else None,
                      admittance_on=plan.admittance_on if linked else False,
                      path_override=path, formation_override=formation, plan=plan)


def module_references(scenario, gains: GainSet, formation: Formation, drive, options: LawOptions
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(K, N, 3) poses ``q_r`` and (K, N, 2) velocities ``V_r`` of the module references (eqs (7)-(14))
    over a run's VRS motion ``drive`` (:func:`vrs_symbolic.sim.drive_inputs`), without coupling force.

    They do not depend on the module gains: the region a run visits (``vrs verify --scenario``,
    the tuner's stability constraint) is read from them.
    """
    vrs = drive.vrs
    K, N = len(vrs), formation.n_modules
    R0 = np.zeros((2, N))
    R0[0] = vrs.pose[0, 2]  # th_r held at the VRS heading, as simulate_modules
    ref = reference_trajectory_function(options.omega_r, N, K)
    q_r, V_r = (np.asarray(a, float).reshape(-1, N, K, order="F").transpose(2, 1, 0)
                for a in ref(R0.ravel(order="F"), vrs.pose.T, drive.vrs_velocity.T, formation.slots(),
                             gains.admittance.to_vector(), scenario.dt))
    return q_r, V_r


class CaseEvaluator:
    """J, its gradient and Gauss-Newton Hessian for one case, on compiled Functions.

    Parameters
    ----------
    case : TuningCase
    spec : ObjectiveSpec
    tuned : sequence of str
        Tuned ModuleGains names (the derivatives are with respect to these).
    backend : {"compiled", "vm"}
        ``compiled`` generates C and builds it (cached by graph); ``vm`` evaluates on casadi's
        virtual machine (no compiler needed, slower).
    derivatives : bool
        Also prepare the sensitivity Function (ipopt); CMA-ES needs only J.
    """

    def __init__(self, case: TuningCase, spec: ObjectiveSpec, tuned: Sequence[str], *, backend: str = "compiled",
                 derivatives: bool = True):
        self.case, self.spec = case, spec
        sc = case.scenario
        module_layout = ModuleGains.layout()
        unknown = [p for p in tuned if p not in module_layout]
        if unknown or not tuned:
            raise ValueError(f"tuned: expected ModuleGains names {list(module_layout)}, got {list(tuned)}")
        self.tuned_index = tuple(module_layout.index(p) for p in tuned)  # in the ModuleGains vector
        K = case.n_steps(spec)
        self.K = K
        substeps = sc.plant_substeps if spec.substeps is None else int(spec.substeps)
        # the loop the simulator runs (rate-aware switches merged), with the optimisation's sgn
        self.options = case.options.replace(sign_width=spec.sign_width)
        ctl_layout = self.options.controller.parameters
        # where each ModuleGains entry sits in the controller's parameter vector
        self._module_rows = np.array([ctl_layout.index(p) for p in module_layout])
        params = case.plan.loop_parameters if case.plan is not None else loop_parameters(sc, case.gains)
        self._controller_vector = params.controller_vector(self.options)
        links = case.links
        cost, gn = unrolled_function(case.n_modules, K, tuple(int(self._module_rows[i]) for i in self.tuned_index),
                                     self.options, substeps, spec.loss, None if links is None else links.pairs,
                                     () if links is None else links.zero_parameters)
        self._cost = FastFunction(prepare(cost, backend))
        self._gn = FastFunction(prepare(gn, backend)) if derivatives else None
        N = case.n_modules
        x_layout, c_layout, r_layout = unrolled_state_layouts(self.options, links is not None)
        X0 = np.zeros((x_layout.size, N))
        X0[:case.X0.shape[1]] = case.X0.T  # linked: no lateral slip at the start, as the simulator
        R0 = r_layout.zeros(N)
        R0[r_layout.index("th_r_prev")] = case.vrs_pose[0, 2]  # th_r held at the VRS heading, as the simulator
        w, w_rate = case.weights(spec, K)

        def cols(a):  # (K, N, d) -> (d N, K), module-major rows as the mapped Functions expect
            return a[:K].transpose(1, 2, 0).reshape(-1, K)

        gs = case.gains
        data = {"gains": self._controller_vector, "X0": X0, "C0": c_layout.zeros(N), "R0": R0,
                "q_F": case.vrs_pose[:K].T, "V_F": case.vrs_velocity[:K].T, "noise": cols(case.noise),
                "plant": cols(case.plant), "w": w[None, :], "w_rate": w_rate[None, :], "slots": case.slots,
                "model": gs.model.to_vector(), "admittance": gs.admittance.to_vector(), "dt": case.dt,
                "loss_par": spec.loss_parameters}
        if links is not None:
            force_noise = np.zeros((K, N, 2)) if case.force_noise is None else case.force_noise
            data.update(force_noise=cols(force_noise), admittance_on=float(bool(case.admittance_on)),
                        links=links.parameters)
        for f in (self._cost, self._gn):
            if f is not None:
                for name, value in data.items():
                    f.set(name, value)
        if self._gn is not None:
            self._gn.set("keep", spec.sensitivity_keep(case.dt, K))

    def set_sensitivity_window(self, window_s: float | None) -> None:
        """Another sensitivity window on the same compiled loop (None: the exact gradient)."""
        self.spec = dataclasses.replace(self.spec, sensitivity_window_s=window_s)
        if self._gn is not None:
            self._gn.set("keep", self.spec.sensitivity_keep(self.case.dt, self.K))

    def set_base_gains(self, gains_vector) -> None:
        """The untuned gain entries, a ModuleGains vector (default: the case's gain set)."""
        full = self._controller_vector.copy()
        full[self._module_rows] = np.asarray(gains_vector, float)
        for f in (self._cost, self._gn):
            if f is not None:
                f.set("gains", full)

    def _tuned(self, gains_vector) -> np.ndarray:
        return np.asarray(gains_vector, float)[list(self.tuned_index)]

    def _outputs(self, fast, gains_vector) -> dict:
        """The outputs of ``fast`` (the unrolled cost or its Gauss-Newton sensitivities) at the tuned
        gains, by their names (``UNROLLED_COST_OUTPUTS``, ``UNROLLED_GN_OUTPUTS``)."""
        outs = fast(self._tuned(gains_vector))
        return {fast.function.name_out(i): out for i, out in enumerate(outs)}

    def cost(self, gains_vector) -> float:
        return float(self._outputs(self._cost, gains_vector)["J"][0])

    def terms(self, gains_vector) -> np.ndarray:
        return np.array(self._outputs(self._cost, gains_vector)["terms"], float)

    def trajectory(self, gains_vector) -> tuple[np.ndarray, np.ndarray]:
        """The unrolled loop's plant states at t_k (K, N, 5) and applied torques (K, N, 2)."""
        out = self._outputs(self._cost, gains_vector)
        X, tau = out["X"], out["tau"]
        N, K = self.case.n_modules, self.K
        return (np.array(X, float).reshape(K, N, -1), np.array(tau, float).reshape(K, N, -1))

    def sensitivities(self, gains_vector) -> tuple[float, np.ndarray, np.ndarray]:
        """(J, dJ/dg, Gauss-Newton Hessian) with respect to the tuned gains g."""
        if self._gn is None:
            raise RuntimeError("CaseEvaluator was built without derivatives")
        out = self._outputs(self._gn, gains_vector)
        J, grad, H = out["J"], out["grad"], out["H"]
        n = len(self.tuned_index)
        return float(J[0]), np.array(grad, float), np.array(H, float).reshape(n, n, order="F")


def exact_case_cost(result, case: TuningCase, spec: ObjectiveSpec) -> dict[str, float]:
    """The objective of ``case`` from an exact :func:`vrs_symbolic.sim.simulate` result.

    Same formula as the unrolled loop (:func:`vrs_symbolic.symbolic.unrolled.unrolled_function`) on the same horizon. A run that diverged
    within the horizon has J = inf.
    """
    mods = result.modules
    K = case.n_steps(spec)
    if result.diverged and mods.k_end < K:
        return {"J": math.inf, "tracking": math.inf, "effort": math.inf, "rate": math.inf}
    w, w_rate = case.weights(spec, K)
    tau = mods.logs["tau"][:K]
    tau_prev = np.concatenate([np.zeros((1,) + tau.shape[1:]), tau[:-1]], axis=0)
    N = case.n_modules
    # the same integrand as the unrolled loop, evaluated on the simulated run (steps as columns)
    stage = stage_cost_function(N, spec.loss).map(K)

    def cols(a):  # (K, N, d) -> (d, N K): step k's modules side by side
        return a[:K].transpose(2, 0, 1).reshape(a.shape[2], -1)

    terms = np.asarray(stage(cols(mods.X), cols(mods.logs["q_r"]), cols(tau), cols(tau_prev), w[None, :],
                             w_rate[None, :], spec.loss_parameters, case.gains.model.tau_max, case.dt))
    tracking, eff, rt = (float(v) for v in terms.sum(axis=1))
    return {"J": tracking + eff + rt, "tracking": tracking, "effort": eff, "rate": rt}
