"""Module-gain tuning over simulated trajectories: set-up, optimisation, exact re-evaluation.

:func:`~vrs_symbolic.tune.tuner.prepare_tuning` turns scenario names, gain names and options into a
:class:`TuningSetup`: the cases (scenario x noise seed), the compiled unrolled objectives, the
stability constraints at each scenario's control rate and reference speeds, the bounds, and a
feasible start (the initial gains projected into the stable set). :func:`~vrs_symbolic.tune.tuner.run_tuning` optimises
it with ipopt or CMA-ES (a strategy of :func:`vrs_symbolic.tune.core.minimize`) and re-simulates the result with the
exact laws; :func:`tune` does both.

Decision variables are the logarithms of the tuned gains: gains stay positive, and a step
means the same relative change for a gain of 0.01 and one of 10.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.params import GainSet, ModuleGains, load_gains, save_gains
from vrs_symbolic.progress import Phases
from vrs_symbolic.tune import core
from vrs_symbolic.tune.evaluate import (
    CaseComparison,
    ReferenceRegion,
    reference_region,
    region_from_speeds,
    resolve_case,
)
from vrs_symbolic.tune.objective import CaseEvaluator, ObjectiveSpec, TuningCase, build_case, exact_case_cost
from vrs_symbolic.tune.parsing import DEFAULT_BOUNDS, DEFAULT_PARAMS, parse_bounds, parse_params, parse_seeds
from vrs_symbolic.tune.provenance import TunedVerification, build_provenance, verify_tuned
from vrs_symbolic.tune.stability import StabilitySpec, stability_constraints

__all__ = [
    "DEFAULT_PARAMS",
    "DEFAULT_MAX_ITER",
    "DEFAULT_BOUNDS",
    "parse_params",
    "parse_bounds",
    "parse_seeds",
    "TuningSetup",
    "TuneResult",
    "TunedVerification",
    "verify_tuned",
    "prepare_tuning",
    "run_tuning",
]

#: the phases of :func:`run_tuning`, each announced on stderr as it starts (``vrs_symbolic.progress.Phases``)
TUNE_PHASES = ("optimisation", "exact re-simulation", "verification", "held-out cases", "robust trials", "write gains")
#: ipopt iterations or CMA-ES generations when ``max_iter`` is None.
DEFAULT_MAX_ITER = {"ipopt": 100, "cma": 300}
#: Iterations (ipopt) or generations (CMA-ES) without a relative improvement of 1e-4 that end a run.
STALL_ITERATIONS = {"ipopt": 10, "cma": 30}
#: The convergence tolerance when ``tol`` is None (ipopt's tol, CMA-ES' tolfun).
DEFAULT_TOL = {"ipopt": 1e-8, "cma": 1e-9}
#: The start is projected into the set that stays stable up to (1 + START_SPEED_MARGIN) x the peak
#: reference speed: a start on the edge of the linear stability region can still diverge in the
#: nonlinear loop (fig9), and the optimiser may move back towards the edge if that pays.
START_SPEED_MARGIN = 0.25


@dataclass
class TuningSetup:
    """Everything :func:`~vrs_symbolic.tune.tuner.run_tuning` needs, built once (the benchmark runs both methods on it)."""

    params: tuple[str, ...]
    base_gains: GainSet
    case_names: list[str]
    cases: list[TuningCase]
    spec: ObjectiveSpec
    stability: list[StabilitySpec]
    stability_source: str
    bounds: dict[str, tuple[float, float]]
    problem: core.Problem
    theta_initial: np.ndarray  # log of the initial gains (clipped into the bounds)
    theta_start: np.ndarray  # projected into the stable set
    evaluators: list[CaseEvaluator]
    timings: dict[str, float] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)
    prepare_args: dict[str, Any] = field(default_factory=dict)  # what rebuilds it (in a worker process)

    def gains_vector(self, theta) -> np.ndarray:
        full = self.base_gains.module.to_vector()
        full[[ModuleGains.layout().index(p) for p in self.params]] = np.exp(np.asarray(theta, float))
        return full

    def gains_dict(self, theta) -> dict[str, float]:
        return dict(zip(self.params, np.exp(np.asarray(theta, float)).tolist()))

    def gain_set(self, theta, provenance: Mapping[str, Any] | None = None, source: str = "vrs tune") -> GainSet:
        import dataclasses

        gs = self.base_gains.with_module_gains(**self.gains_dict(theta))
        return dataclasses.replace(gs, provenance=dict(provenance or {}), source=source)


@dataclass
class TuneResult:
    """Outcome of :func:`~vrs_symbolic.tune.tuner.run_tuning`: tuned gains, the optimisation and the exact figures.

    Attributes
    ----------
    setup : TuningSetup
        The prepared problem (cases, objective, constraints).
    optimization : OptimizationResult
        What the optimiser did: value, iterations, status, history.
    gains : GainSet
        The tuned gains, with their provenance.
    exact : list of dict
        Per case: label, objective and metrics of exact simulations with the initial, start and
        tuned gains.
    heldout_rows : list of dict
        The same for the held-out scenarios.
    wall_time_s : float
        Wall time of the tuning, s.
    verification : TunedVerification or None
        ``vrs verify`` on the tuned gains over the region of each training scenario and held-out
        case (``vrs_symbolic.tune.tuner.TunedVerification``: ``ok``, ``failed``, ``verdict``);
        None when not run (``run_verify=False``, or interrupted before the exact evaluation).
    robust : dict or None
        A robust tuning's ``vrs_symbolic.tune.robust.robust_report``: the N trials with the
        initial and the tuned gains at the scenario's duration, and the uncertainty check.
    """

    setup: TuningSetup
    optimization: core.OptimizationResult
    gains: GainSet  # tuned gains with provenance
    exact: list[dict[str, Any]]  # per case: label, J and metrics for the initial, start and tuned gains
    heldout_rows: list[CaseComparison]  # tuning_report_rows(initial gains, tuned gains, [], heldout)
    wall_time_s: float
    verification: "TunedVerification | None" = None  # vrs verify on the tuned set (None: not run)
    robust: dict[str, Any] | None = None  # robust tuning: robust_report (the N trials, initial and tuned; the check)

    @property
    def interrupted(self) -> bool:
        """bool: the optimisation was stopped early (Ctrl-C); the best gains so far are kept."""
        return self.optimization.interrupted


def _scenario_stability_spec(label: str, cases: Sequence[TuningCase], *, speed_quantile: float, speed_margin: float,
                             omega_r_max: float) -> StabilitySpec:
    region = region_from_speeds(label, cases[0].dt, np.concatenate([c.reference_speed.ravel() for c in cases]),
                                np.concatenate([c.reference_yaw_rate.ravel() for c in cases]),
                                speed_quantile=speed_quantile, omega_r_max=omega_r_max)
    return StabilitySpec(label=label, dt=cases[0].dt, v_max=region.vr_max_mps, omega_max=region.omega_r_max_radps,
                         speed_margin=speed_margin)


@dataclass
class StabilityProblem:
    """The stability constraints of a tuning as a Function of the log gains, and the feasible start."""

    stability: list[StabilitySpec]
    constraints: ca.Function | None
    labels: list[str]
    source: str
    lower: np.ndarray
    upper: np.ndarray
    theta_initial: np.ndarray
    theta_start: np.ndarray
    show: Any
    projection_s: float


def stability_problem(base: GainSet, params: Sequence[str], bounds, stab: Sequence[StabilitySpec]) -> StabilityProblem:
    """The sampled-data stability constraints at each scenario's rate and reference speeds (``vrs verify``'s
    condition, :func:`~vrs_symbolic.tune.stability.stability_constraints`) and the initial gains projected
    into the stable set (with the start's speed margin when possible).

    Raises
    ------
    InfeasibleBoundsError
        The bounds exclude every gain that keeps the loop stable.
    """
    stab = list(stab)
    if base.rate_aware_options.schedule:
        # with the speed schedule the map at v_r >= schedule_vT / T is the paper law's at schedule_vT / T
        # (straight motion, vrs_symbolic.verify.schedule): the conditions are imposed up to there
        stab = [dataclasses.replace(s, v_max=min(s.v_max, base.rate_aware.schedule_vT / s.dt)) for s in stab]
    # constraints as a casadi Function of the log gains
    theta = ca.SX.sym("log_gains", len(params))
    full = ca.SX(base.module.to_vector())
    layout = ModuleGains.layout()
    for j, p in enumerate(params):
        full[layout.index(p)] = ca.exp(theta[j])
    lag = base.rate_aware_options.kinematic  # the rate-aware law is certified on the ASMC-lag map too
    g_expr, g_labels, source = stability_constraints(full, stab, params, asmc_lag=lag)
    constraints = ca.Function("stability", [theta], [g_expr]) if g_expr.numel() else None
    robust = [dataclasses.replace(s, speed_margin=max(s.speed_margin, START_SPEED_MARGIN)) for s in stab]
    g_robust, robust_labels, _ = stability_constraints(full, robust, params, asmc_lag=lag)
    start_constraints = ca.Function("stability_start", [theta], [g_robust]) if g_robust.numel() else None
    lower = np.log([bounds[p][0] for p in params])
    upper = np.log([bounds[p][1] for p in params])
    initial = np.array([getattr(base.module, p) for p in params], float)
    theta_initial = np.clip(np.log(np.maximum(initial, bounds_lower_floor(bounds, params))), lower, upper)

    def show(th):
        return dict(zip(params, np.exp(np.asarray(th, float)).tolist()))

    # the feasibility problem first: it is cheap and decides whether optimising makes sense
    probe = core.Problem(names=params, lower=lower, upper=upper, costs=lambda th: np.zeros(1), constraints=constraints,
                         constraint_labels=g_labels, display=show)
    probe_robust = core.Problem(names=params, lower=lower, upper=upper, costs=lambda th: np.zeros(1),
                                constraints=start_constraints, constraint_labels=robust_labels, display=show)
    t1 = time.perf_counter()
    theta_start = _project_start(probe, probe_robust, theta_initial, stab, bounds, params)
    t_projection = time.perf_counter() - t1
    return StabilityProblem(stab, constraints, list(g_labels), source, lower, upper, theta_initial, theta_start, show,
                            t_projection)


def prepare_tuning(scenarios: Sequence, params=DEFAULT_PARAMS, *, gains=None, seeds=None, bounds=None,
                   spec: ObjectiveSpec | None = None, speed_quantile: float = 1.0, speed_margin: float = 0.02,
                   omega_r_max: float = 1.0, backend: str = "compiled", gradients: bool = True) -> TuningSetup:
    """Build the tuning problem (module doc). Checks the input before any expensive step.

    Parameters
    ----------
    scenarios : sequence of str or EvaluationCase
        Training cases: scenario names or held-out labels (``resolve_case``).
    params : str or sequence of str
        Tuned ModuleGains names (default :data:`DEFAULT_PARAMS`).
    gains : GainSet or gain-file name, optional
        Initial gains and everything not tuned (default: the first scenario's gain set).
    seeds : sequence of int, optional
        Noise seeds for scenarios with noise (default: each scenario's own).
    bounds : str or mapping, optional
        See :func:`parse_bounds`.
    spec : ObjectiveSpec
    speed_quantile : float
        The stability conditions are imposed up to this quantile of the module reference speeds
        (1: the largest) of each scenario.
    speed_margin : float
        ... times (1 + speed_margin).
    omega_r_max : float
        ... and at the reference yaw rates 0 and +-min(omega_r_max, the scenario's largest).
    backend : {"compiled", "vm"}
    gradients : bool
        Prepare the gradient Functions (ipopt).

    Raises
    ------
    ValueError
        Empty scenario list, unknown names, VRS-only scenarios, bad bounds, and
        ``InfeasibleBoundsError`` when the bounds exclude every
        gain that keeps the loop stable.
    """
    t0 = time.perf_counter()
    spec = spec or ObjectiveSpec()
    names = list(scenarios or [])
    if not names:
        raise ValueError(f"scenarios: no scenario given (got {scenarios!r}); expected at least one "
                         "coordinated-motion scenario, e.g. fig9, fig10")
    params = parse_params(params)
    bounds = parse_bounds(bounds, params)
    if not (0 < speed_quantile <= 1):
        raise ValueError(f"speed_quantile: expected a number in (0, 1], got {speed_quantile!r}")
    if not (speed_margin >= 0 and math.isfinite(speed_margin)):
        raise ValueError(f"speed_margin: expected a number >= 0, got {speed_margin!r}")
    seeds = parse_seeds(seeds)
    eval_cases = [resolve_case(n) for n in names]
    labels = [c.label for c in eval_cases]
    dup = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dup:
        raise ValueError(f"scenarios: expected each case once, got {dup} repeated")
    if gains is None:
        gains = load_scenario_gains(eval_cases[0])
    base = gains if isinstance(gains, GainSet) else load_gains(gains)
    # cases: one per scenario, times the seeds for scenarios with noise
    cases: list[TuningCase] = []
    per_scenario: dict[str, list[TuningCase]] = {}
    for ec in eval_cases:
        sc, path, fm = ec.load()
        if sc.formation is None and fm is None:
            raise ValueError(f"scenario {sc.name!r} has no formation (VRS only): there are no module gains to tune "
                             "on it; pick a coordinated-motion scenario (e.g. fig9, fig10)")
        overridden = sorted(set(sc.overrides.get("module", {})) & set(params))
        if overridden:
            raise ValueError(f"scenario {sc.name!r} overrides the tuned gain(s) {overridden} itself; tuning them on it "
                             "would have no effect")
        case_seeds = (seeds or [sc.seed]) if sc.speed_noise_mps > 0 else [sc.seed]
        per_scenario[ec.label] = []
        for s in case_seeds:
            label = ec.label + (f"-seed{s}" if sc.speed_noise_mps > 0 else "")
            case = build_case(sc, seed=s, gains=base, path=path, formation=fm, label=label)
            cases.append(case)
            per_scenario[ec.label].append(case)
    for case in cases:
        case.weights(spec)  # fails early if the horizon has no step after the settling time
    t_cases = time.perf_counter() - t0
    stab = [_scenario_stability_spec(lab, cs, speed_quantile=speed_quantile, speed_margin=speed_margin,
                                     omega_r_max=omega_r_max) for lab, cs in per_scenario.items()]
    sp = stability_problem(base, params, bounds, stab)
    stab, constraints, g_labels, source = sp.stability, sp.constraints, sp.labels, sp.source
    lower, upper, theta_initial, theta_start, show = sp.lower, sp.upper, sp.theta_initial, sp.theta_start, sp.show
    t_projection = sp.projection_s
    layout = ModuleGains.layout()
    # the unrolled objectives (compiled; cached by graph, so a second run starts at once)
    t2 = time.perf_counter()
    evaluators = [CaseEvaluator(c, spec, params, backend=backend, derivatives=gradients) for c in cases]
    t_compile = time.perf_counter() - t2
    idx = [layout.index(p) for p in params]
    base_vec = base.module.to_vector()

    def gains_vec(th):
        v = base_vec.copy()
        v[idx] = np.exp(np.asarray(th, float))
        return v

    def costs(th):
        g = gains_vec(th)
        return np.array([ev.cost(g) for ev in evaluators])

    def sensitivities(th):
        g = gains_vec(th)
        gt = g[idx]
        values, rows, hessians = [], [], []
        for ev in evaluators:
            J, grad, H = ev.sensitivities(g)
            values.append(J)
            # chain rule through gain = exp(theta): the residual sensitivities scale by diag(gain)
            rows.append(grad * gt)
            hessians.append(gt[:, None] * H * gt[None, :])
        return np.array(values), np.vstack(rows), np.stack(hessians)

    if spec.normalize:  # each case relative to its value at the start
        scale = np.array([ev.cost(gains_vec(theta_start)) for ev in evaluators])
        if not np.all(np.isfinite(scale) & (scale > 0)):
            raise ValueError(f"normalize: expected every case's cost at the start gains to be a positive finite number, "
                             f"got {scale.tolist()}")
        raw_costs, raw_sens = costs, sensitivities

        def costs(th):
            return raw_costs(th) / scale

        def sensitivities(th):
            c, J, H = raw_sens(th)
            return c / scale, J / scale[:, None], H / scale[:, None, None]
    else:
        scale = np.ones(len(evaluators))

    problem = core.Problem(names=params, lower=lower, upper=upper, costs=costs,
                           costs_sensitivities=sensitivities if gradients else None, constraints=constraints,
                           constraint_labels=g_labels, aggregate=spec.aggregate, display=show,
                           case_labels=[c.label for c in cases])
    timings = dict(cases_s=t_cases, projection_s=t_projection, compile_s=t_compile, setup_s=time.perf_counter() - t0)
    options = dict(speed_quantile=speed_quantile, speed_margin=speed_margin, omega_r_max=omega_r_max, backend=backend,
                   seeds=seeds, case_scale=scale.tolist())
    prepare_args = dict(scenarios=list(scenarios), params=params, gains=base, seeds=seeds, bounds=bounds, spec=spec,
                        speed_quantile=speed_quantile, speed_margin=speed_margin, omega_r_max=omega_r_max,
                        backend=backend, gradients=gradients)
    return TuningSetup(params=params, base_gains=base, case_names=labels, cases=cases, spec=spec, stability=stab,
                       stability_source=source, bounds=bounds, problem=problem, theta_initial=theta_initial,
                       theta_start=theta_start, evaluators=evaluators, timings=timings, options=options,
                       prepare_args=prepare_args)


def bounds_lower_floor(bounds, params) -> np.ndarray:
    return np.array([bounds[p][0] for p in params], float)


def load_scenario_gains(case) -> GainSet:
    sc, _, _ = case.load()
    return load_gains(sc.gains)


def _project_start(probe: core.Problem, probe_robust: core.Problem, theta_initial, stab, bounds, params) -> np.ndarray:
    """Initial log gains moved into the stable set, with the start's speed margin if possible."""
    if probe.constraints is None:
        return theta_initial
    try:
        plain = core.project_into_feasible(probe, theta_initial, margin=1e-6, n_random_starts=8)
    except core.InfeasibleBoundsError as exc:
        where = "; ".join(f"{s.label}: T = {s.dt:g} s, reference speeds up to {s.v_max:.4g} m/s (+{100 * s.speed_margin:g} %)"
                          + (f", |omega_r| up to {s.omega_max:.3g} rad/s" if s.omega_max > 0 else "") for s in stab)
        box = ", ".join(f"{p} in [{bounds[p][0]:g}, {bounds[p][1]:g}]" for p in params)
        raise core.InfeasibleBoundsError(
            f"the bounds exclude every stable gain: no gains with {box} keep the sampled loop stable ({where}); "
            f"about straight motion vrs verify's condition is K_x T < 2 and v_r T < min(2 K_th / K_y, 2 / K_th). "
            f"{str(exc).split(': ', 1)[-1]}") from None
    try:
        return core.project_into_feasible(probe_robust, theta_initial, margin=1e-6, n_random_starts=8)
    except core.InfeasibleBoundsError:
        return plain


def _exact_evaluation(setup: TuningSetup, gain_sets: Mapping[str, GainSet]) -> list[dict[str, Any]]:
    """Exact simulation of every case with each named gain set: J and the headline metrics."""
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import simulate

    rows = []
    for case in setup.cases:
        row: dict[str, Any] = {"case": case.label}
        for key, gs in gain_sets.items():
            # linked as the case (and its unrolled objective) runs: the scenario's links where the formation has some
            res = simulate(case.scenario, gains=gs, path=case.path_override, formation=case.formation_override,
                           seed=case.seed, links=case.linked)
            m = compute_metrics(res)
            J = exact_case_cost(res, case, setup.spec)
            row[key] = {"J": J["J"], "tracking": J["tracking"], "effort": J["effort"], "rate": J["rate"],
                        "mean_pos_err_after_5s_m": m["mean_pos_err_after_5s_m"],
                        "max_pos_err_after_5s_m": m["max_pos_err_after_5s_m"], "diverged": bool(m["diverged"]),
                        "t_end_s": m["duration_s"]}
        rows.append(row)
    return rows


_WORKER_SETUPS: dict[bytes, TuningSetup] = {}


def _design_costs(prepare_args: dict, points) -> list[np.ndarray]:
    """The costs at ``points`` of the problem ``prepare_args`` builds (in a worker; built once there)."""
    import pickle

    key = pickle.dumps(prepare_args)
    if key not in _WORKER_SETUPS:
        _WORKER_SETUPS.clear()
        _WORKER_SETUPS[key] = prepare_tuning(**prepare_args)
    problem = _WORKER_SETUPS[key].problem
    return [np.asarray(problem.costs(p), float) for p in points]


def _executor_costs(setup: TuningSetup, executor):
    """``costs_many`` of ``setup.problem`` on ``executor``: chunks of points, results in order."""

    def costs_many(points):
        points = np.atleast_2d(points)
        size = max(1, -(-len(points) // executor.n_workers))
        futures = [executor.submit(_design_costs, setup.prepare_args, points[i:i + size])
                   for i in range(0, len(points), size)]
        return [c for f in futures for c in f.result()]

    return costs_many


def check_tuning_budget(*, max_iter=None, time_limit_s=None, popsize=None) -> None:
    """Refuse a tuning budget that cannot run (before any work): ValueError naming the argument."""
    if max_iter is not None and (isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1):
        raise ValueError(f"max_iter: expected an integer >= 1, got {max_iter!r}")
    if time_limit_s is not None and not (isinstance(time_limit_s, (int, float)) and math.isfinite(time_limit_s)
                                         and time_limit_s > 0):
        raise ValueError(f"time_limit_s: expected a finite number > 0, got {time_limit_s!r}")
    if popsize is not None and (isinstance(popsize, bool) or not isinstance(popsize, int) or popsize < 2):
        raise ValueError(f"popsize: expected an integer >= 2, got {popsize!r}")


def run_tuning(setup: TuningSetup, *, method: str | core.Ipopt | core.Cma = "ipopt", max_iter: int | None = None, tol: float | None = None,
               time_limit_s: float | None = None, progress: bool | core.Progress = True, stop: core.StopRequest | None = None,
               target: float | None = None, sigma0: float = 0.3, popsize: int | None = None,
               max_evaluations: int | None = None, seed: int = 0, out: str | FsPath | None = None,
               heldout: Sequence[str] = (), evaluate_exact: bool = True, run_verify: bool = True,
               command: str = "", stall_iterations: int | None | str = "default", stall_tol: float = 1e-4,
               hessian: str = "gauss-newton", n_starts: int = 0, start_radius: float = 0.3,
               barrier: str = "adaptive", workers: int = 1, dask: str | None = None) -> TuneResult:
    """Optimise the prepared problem, re-simulate exactly, and (with ``out``) write the gain file.

    With ``out`` the file is written atomically right after the optimisation (so a Ctrl-C during
    the re-simulation still leaves the best gains on disk) and again with the exact figures.
    ``workers`` / ``dask``: the multi-start design (``n_starts``) is evaluated on the campaign
    executor (``open_executor``), each worker building the
    problem once; the result is the serial one.

    ``method``: a strategy object (``Ipopt(...)`` or ``Cma(...)`` of ``vrs_symbolic.tune.core``),
    which then carries every option of the search (``max_iter``, ``tol``, ``sigma0``, ``popsize``,
    ``max_evaluations``, ``seed``, ``hessian``, ``n_starts``, ``start_radius``, ``barrier`` are
    not to be given beside it); or its name, ``"ipopt"`` or ``"cma"``, with those keywords.
    """
    given = None
    if not isinstance(method, str):
        if not isinstance(method, (core.Ipopt, core.Cma)):
            raise TypeError(f"method: expected an Ipopt(...) or a Cma(...) strategy, or one of {core.METHODS}, got "
                            f"{type(method).__name__}: {method!r:.60}")
        clash = [k for k, v, default in (("max_iter", max_iter, None), ("tol", tol, None), ("sigma0", sigma0, 0.3),
                                         ("popsize", popsize, None), ("max_evaluations", max_evaluations, None),
                                         ("seed", seed, 0), ("hessian", hessian, "gauss-newton"),
                                         ("n_starts", n_starts, 0), ("start_radius", start_radius, 0.3),
                                         ("barrier", barrier, "adaptive")) if v != default]
        if clash:
            raise ValueError(f"method: a {type(method).__name__} strategy carries its own options; {', '.join(clash)} "
                             "given beside it (set them on the strategy)")
        given, method = method, method.name
        max_iter, tol = given.max_iter, given.tol
        popsize = getattr(given, "popsize", None)
        n_starts, barrier = getattr(given, "n_starts", 0), getattr(given, "barrier", "adaptive")
    if method not in core.METHODS:  # checked here: the per-method defaults below are looked up by it
        raise ValueError(f"method: expected one of {core.METHODS}, got {method!r}")
    robust = setup.options.get("robust")  # a RobustContext (prepare_robust_tuning) or None
    if robust is not None and core.STRATEGIES[method].gradients:
        raise ValueError(f"method: the robust objective (a quantile or a fraction of drawn trials, exact simulation) "
                         f"is optimised by CMA-ES; expected 'cma', got {method!r}")
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    setup.options["n_starts"] = int(n_starts)
    setup.options["barrier"] = barrier
    if max_iter is None:
        max_iter = DEFAULT_MAX_ITER[method]
    check_tuning_budget(max_iter=max_iter, time_limit_s=time_limit_s, popsize=popsize)
    if tol is None:
        tol = DEFAULT_TOL[method]
    if stall_iterations == "default":
        stall_iterations = STALL_ITERATIONS[method]
    strategy = given if given is not None else core.strategy(
        method, max_iter=max_iter, tol=tol, sigma0=sigma0, popsize=popsize, max_evaluations=max_evaluations, seed=seed,
        hessian=hessian, n_starts=n_starts, start_radius=start_radius, barrier=barrier)
    design = getattr(strategy, "n_starts", 0)  # points of a multi-start design (ipopt's), evaluated first
    if isinstance(progress, bool):
        progress = core.Progress(method, enabled=progress, total=max_iter if not design else None)
    # the phases after the optimisation have no bar of their own: one line each on stderr
    phases = Phases(TUNE_PHASES, "vrs tune", stream=progress.stream, enabled=progress.enabled)
    phases.start("optimisation", method)
    problem, executor = setup.problem, None
    if design > 0 and (workers > 1 or dask is not None):
        import dataclasses

        from vrs_symbolic.campaign.executors import open_executor

        executor = open_executor(workers, dask)
        problem = dataclasses.replace(problem, costs_many=_executor_costs(setup, executor))
    try:
        opt = core.minimize(problem, setup.theta_start, strategy, time_limit_s=time_limit_s, progress=progress,
                            stop=stop, target=target, stall_iterations=stall_iterations, stall_tol=stall_tol)
    finally:
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)
    prov = build_provenance(setup, opt, method, heldout=heldout, started=started,
                            wall_time_s=time.perf_counter() - t0 + setup.timings.get("setup_s", 0.0), command=command)
    if robust is not None:
        prov.update(robust.provenance(None))
    tuned = setup.gain_set(opt.x, prov, source=str(out) if out else "vrs tune")
    if out is not None:
        save_gains(tuned, out)
    exact: list[dict[str, Any]] = []
    heldout_rows: list[CaseComparison] = []
    verification = None
    robust_figures = None
    # after Ctrl-C or SIGTERM the gains are on disk: the re-simulations and checks would put the exit off for long
    if evaluate_exact and not (stop is not None and stop.requested):
        initial = setup.base_gains
        start = setup.gain_set(setup.theta_start)
        phases.start("exact re-simulation", "initial, start and tuned gains")
        exact = _exact_evaluation(setup, {"initial": initial, "start": start, "tuned": tuned})
        verify_results = {}
        if run_verify:
            regions = [ReferenceRegion(s.label, 1.0 / s.dt, s.v_max, s.omega_max, s.omega_max,
                                       float(setup.options["omega_r_max"]), float(setup.options["speed_quantile"]))
                       for s in setup.stability]
            phases.start("verification", "vrs verify on the tuned set over the training and held-out regions")
            regions += [reference_region(h, tuned, omega_r_max=float(setup.options["omega_r_max"])) for h in heldout]
            verification = verify_tuned(tuned, regions, heldout=[r.label for r in regions[len(setup.stability):]])
            verify_results = verification.provenance()
        if heldout:
            from vrs_symbolic.tune.evaluate import tuning_report_rows

            phases.start("held-out cases", ", ".join(heldout))
            heldout_rows = tuning_report_rows(initial, tuned, [], heldout)
        if robust is not None:
            phases.start("robust trials", "the campaign's trials with the initial and the tuned gains")
            robust_figures = robust.report(initial, tuned)
        prov = build_provenance(setup, opt, method, exact=exact, heldout=heldout, verify_results=verify_results,
                                started=started, wall_time_s=time.perf_counter() - t0 + setup.timings.get("setup_s", 0.0),
                                command=command, heldout_rows=heldout_rows)
        if robust is not None:
            prov.update(robust.provenance(robust_figures))
        tuned = setup.gain_set(opt.x, prov, source=str(out) if out else "vrs tune")
        if out is not None:
            phases.start("write gains", str(out))
            save_gains(tuned, out)
        phases.close()
    return TuneResult(setup=setup, optimization=opt, gains=tuned, exact=exact, heldout_rows=heldout_rows,
                      wall_time_s=time.perf_counter() - t0 + setup.timings.get("setup_s", 0.0),
                      verification=verification, robust=robust_figures)
