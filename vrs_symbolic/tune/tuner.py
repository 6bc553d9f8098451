"""Module-gain tuning over simulated trajectories: set-up, optimisation, exact re-evaluation.

:func:`~vrs_symbolic.tune.tuner.prepare_tuning` turns scenario names, gain names and options into a
:class:`TuningSetup`: the cases (scenario x noise seed), the compiled unrolled objectives, the
stability constraints at each scenario's control rate and reference speeds, the bounds, and a
feasible start (the initial gains projected into the stable set). :func:`~vrs_symbolic.tune.tuner.run_tuning` optimises
it with ipopt or CMA-ES (:mod:`vrs_symbolic.tune.core`) and re-simulates the result with the
exact laws; :func:`tune` does both.

Decision variables are the logarithms of the tuned gains: gains stay positive, and a step
means the same relative change for a gain of 0.01 and one of 10.
"""

from __future__ import annotations

import dataclasses
import math
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.params import GainSet, ModuleGains, display_path, load_gains, save_gains
from vrs_symbolic.tune import core
from vrs_symbolic.tune.evaluate import (CaseComparison, ReferenceRegion, reference_region, region_from_speeds, resolve_case, safe_key,
                                        verify_summary)
from vrs_symbolic.tune.objective import CaseEvaluator, ObjectiveSpec, TuningCase, build_case, exact_case_cost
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

#: The gains tuned unless told otherwise: the kinematic gains of eq (21).
DEFAULT_PARAMS = "K_x,K_y,K_th"
#: ipopt iterations or CMA-ES generations when ``max_iter`` is None.
DEFAULT_MAX_ITER = {"ipopt": 100, "cma": 300}
#: Default search box of each ModuleGains entry (the tuner works on log gains, so > 0).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "K_x": (0.01, 20.0),
    "K_y": (0.01, 50.0),
    "K_th": (0.01, 20.0),
    "k_s0": (1e-4, 10.0),
    "k_s1": (1e-5, 1.0),
    "gamma": (1e-3, 50.0),
    "eps_v": (1e-3, 5.0),
    "eps_w": (1e-3, 5.0),
}
#: Iterations (ipopt) or generations (CMA-ES) without a relative improvement of 1e-4 that end a run.
STALL_ITERATIONS = {"ipopt": 10, "cma": 30}
#: The start is projected into the set that stays stable up to (1 + START_SPEED_MARGIN) x the peak
#: reference speed: a start on the edge of the linear stability region can still diverge in the
#: nonlinear loop (fig9), and the optimiser may move back towards the edge if that pays.
START_SPEED_MARGIN = 0.25


def parse_params(params) -> tuple[str, ...]:
    """Tuned gain names from ``"K_x,K_y,K_th"`` or a sequence; checked against ModuleGains.

    Raises
    ------
    ValueError
        Empty, unknown (the known names are listed) or repeated names.
    """
    if isinstance(params, str):
        names = [p.strip() for p in params.split(",") if p.strip()]
    else:
        names = [str(p).strip() for p in (params or [])]
    known = ModuleGains.layout()
    if not names:
        raise ValueError(f"params: no gain named in {params!r}; choose among the ModuleGains fields {', '.join(known)}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"params: unknown gain name(s) {', '.join(unknown)}; known ModuleGains fields: {', '.join(known)}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"params: repeated gain name(s) {', '.join(dup)}")
    return tuple(names)


def parse_bounds(text, params: Sequence[str]) -> dict[str, tuple[float, float]]:
    """Bounds of the tuned gains: the defaults, updated by ``"K_th=0.1:3,K_y=0.5:10"`` or a dict.

    Raises
    ------
    ValueError
        Malformed entry, a name not being tuned, non-positive or empty interval.
    """
    bounds = {p: DEFAULT_BOUNDS[p] for p in params}
    if text is None or text == "":
        items = {}
    elif isinstance(text, Mapping):
        items = dict(text)
    else:
        items = {}
        for part in str(text).split(","):
            part = part.strip()
            if not part:
                continue
            if "=" not in part or ":" not in part.split("=", 1)[1]:
                raise ValueError(f"bounds: expected NAME=LOW:HIGH entries separated by commas, got {part!r}")
            name, rng = part.split("=", 1)
            lo, hi = rng.split(":", 1)
            try:
                items[name.strip()] = (float(lo), float(hi))
            except ValueError:
                raise ValueError(f"bounds: expected LOW and HIGH to be numbers, got {part!r}") from None
    for name, (lo, hi) in items.items():
        if name not in params:
            raise ValueError(f"bounds: expected only tuned gains (params {','.join(params)}), got {name!r}")
        lo, hi = float(lo), float(hi)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"bounds: {name}: expected 0 < LOW < HIGH (the tuner keeps gains positive), got {lo}:{hi}")
        bounds[name] = (lo, hi)
    return bounds


def parse_seeds(text) -> list[int] | None:
    """``"1,2,3"`` -> [1, 2, 3]; None or "" -> None (each scenario's own seed)."""
    if text is None or text == "":
        return None
    if isinstance(text, (list, tuple)):
        return [int(s) for s in text]
    try:
        return [int(s) for s in str(text).split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"seeds: expected comma-separated integers, got {text!r}") from None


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


def _versions() -> dict[str, str]:
    import cma

    from vrs_symbolic import __version__

    return {"vrs_symbolic": __version__, "casadi": ca.__version__, "numpy": np.__version__, "cma": cma.__version__,
            "python": platform.python_version()}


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


def _aggregate(setup: TuningSetup, values: Sequence[float]) -> float:
    values = np.asarray(values, float) / np.asarray(setup.options["case_scale"], float)
    if not np.all(np.isfinite(values)):
        return math.inf
    return float(values.mean() if setup.spec.aggregate == "mean" else values.max())


def _num(x) -> float | str:
    if x is None:
        return "none"
    return float(x)


def build_provenance(setup: TuningSetup, opt: core.OptimizationResult, method: str, *, exact=None,
                     heldout: Sequence[str] = (), verify_results: Mapping[str, Any] | None = None,
                     started: str = "", wall_time_s: float = 0.0, command: str = "",
                     heldout_rows: Sequence[CaseComparison] = ()) -> dict[str, Any]:
    """The ``[provenance]`` table of a tuned gain file (strings, numbers, flat lists, one nesting)."""
    spec = setup.spec
    prov: dict[str, Any] = {
        "tool": "vrs tune",
        "command": command,
        "started": started,
        "method": method,
        "params": list(setup.params),
        "cases": list(setup.case_names),
        "case_runs": [c.label for c in setup.cases],
        # the loop the objective unrolled for each case (older tuned files, without this key, optimised independent modules)
        "loop": {safe_key(c.label): (f"linked ({c.n_modules} modules, {len(c.links.pairs)} links, admittance "
                                     f"{'on' if c.admittance_on else 'off'})" if c.linked else "independent modules")
                 for c in setup.cases},
        "seeds": sorted({c.seed for c in setup.cases}),
        "heldout": list(heldout),
        "base_gains": display_path(setup.base_gains.source),
        "base_gains_digest": setup.base_gains.digest(),
        "objective": spec.describe(),
        "loss": spec.loss,
        "error_cap_m": spec.error_cap_m,
        "w_effort": spec.w_effort,
        "w_rate": spec.w_rate,
        "aggregate": spec.aggregate,
        "normalize": bool(spec.normalize),
        "case_scale": {safe_key(c.label): float(v) for c, v in zip(setup.cases, setup.options["case_scale"])},
        "settle_s": spec.settle_s,
        "horizon_s": _num(spec.horizon_s),
        "optimisation_plant_substeps": int(spec.substeps) if spec.substeps else "scenario",
        "optimisation_sign_width": _num(spec.sign_width),
        "sensitivity_window_s": ("not used (no gradients)" if method != "ipopt" else _num(spec.sensitivity_window_s)
                                 if spec.sensitivity_window_s else "none (exact gradient)"),
        "stability_constraint": f"Jury conditions of the linearised sampled kinematic loop ({setup.stability_source}) "
                                f"at {setup.stability[0].n_speeds} reference speeds up to the scenario's "
                                f"{setup.options['speed_quantile']:g}-quantile module reference speed "
                                f"x (1 + {setup.options['speed_margin']:g}), omega_r in {{0, +-min({setup.options['omega_r_max']:g}, "
                                "scenario max)}; sliding-mode gamma T/eps < 2, k_s0 T < 2 when tuned",
        "stability_vr_max_mps": {s.label: s.v_max for s in setup.stability},
        "stability_omega_r_max_radps": {s.label: s.omega_max for s in setup.stability},
        "stability_rate_hz": {s.label: 1.0 / s.dt for s in setup.stability},
        "bounds": {p: [lo, hi] for p, (lo, hi) in setup.bounds.items()},
        "initial_gains": {p: float(getattr(setup.base_gains.module, p)) for p in setup.params},
        "start_gains": setup.gains_dict(setup.theta_start),
        "objective_before": float(opt.value0),
        "objective_after": float(opt.value),
        "objective_note": "objective_before/after: the optimisation's unrolled model at the projected start and the "
                          "result; *_exact: re-simulated with the exact laws and the scenarios' own rates",
        "status": opt.status,
        "interrupted": bool(opt.interrupted),
        "iterations": int(opt.iterations),
        "evaluations": int(opt.n_evaluations),
        "gradient_evaluations": int(opt.n_gradients),
        "optimisation_wall_time_s": round(float(opt.wall_time_s), 3),
        "multi_start_design_points": int(setup.options.get("n_starts", 0)) if method == "ipopt" else 0,
        "ipopt_barrier": str(setup.options.get("barrier", "adaptive")) if method == "ipopt" else "none",
        "setup_wall_time_s": round(float(setup.timings.get("setup_s", 0.0)), 3),
        "wall_time_s": round(float(wall_time_s), 3),
        "versions": _versions(),
    }
    if exact is not None:
        for key, tag in (("initial", "initial"), ("start", "start"), ("tuned", "after")):
            js = [row[key]["J"] for row in exact]
            prov[f"objective_{tag}_exact" if tag != "initial" else "objective_initial_gains_exact"] = _aggregate(setup, js)
        prov["objective_before_exact"] = prov["objective_start_exact"]
        for key in ("initial", "tuned"):
            prov[f"mean_pos_err_after_5s_m_{key}"] = {safe_key(r["case"]): _num(r[key]["mean_pos_err_after_5s_m"])
                                                     for r in exact}
            prov[f"diverged_{key}"] = {safe_key(r["case"]): bool(r[key]["diverged"]) for r in exact}
    else:
        prov["exact_evaluation"] = "pending (interrupted before the re-simulation)"
    if heldout_rows:
        prov["heldout_mean_pos_err_after_5s_m"] = {safe_key(r.case): [_num(r.paper), _num(r.tuned)]
                                                   for r in heldout_rows}
        prov["heldout_diverged"] = {safe_key(r.case): [r.paper_diverged, r.tuned_diverged] for r in heldout_rows}
        prov["heldout_note"] = "[initial gains, tuned gains], exact simulation"
    if verify_results:
        if "verdict" in verify_results:  # vrs verify on the tuned set over every region: "pass" or "fail: ..."
            prov["verification"] = str(verify_results["verdict"])
        prov["verify"] = {safe_key(k): (v if isinstance(v, (bool, int, float, str)) else str(v))
                          for k, v in verify_results.items()}
    return prov


@dataclass(frozen=True)
class TunedVerification:
    """``vrs verify`` (:func:`vrs_symbolic.verify.checks.verify`, every check) on a tuned gain set,
    once per region: each training scenario's (the control rate and module reference speeds the
    tuner constrained) and each held-out case's (:func:`~vrs_symbolic.tune.evaluate.reference_region`).

    ``failed`` lists ``"LABEL: CHECK"`` for each violated check; ``ok`` is True when it is empty.
    """

    regions: tuple[ReferenceRegion, ...]
    summaries: tuple[Any, ...]  # VerifySummary per region
    heldout: tuple[str, ...] = ()

    @property
    def failed(self) -> list[str]:
        return [f"{r.label}: {check}" for r, v in zip(self.regions, self.summaries) for check in v.violated_checks]

    @property
    def ok(self) -> bool:
        return not self.failed

    @property
    def verdict(self) -> str:
        """``"pass"`` or ``"fail: LABEL: CHECK; ..."``."""
        return "pass" if self.ok else "fail: " + "; ".join(self.failed)

    def provenance(self) -> dict[str, Any]:
        """Flat entries of the provenance's ``[verify]`` table (per region, and the verdict)."""
        out: dict[str, Any] = {"verdict": self.verdict}
        for r, v in zip(self.regions, self.summaries):
            key = ("heldout_" if r.label in self.heldout else "") + safe_key(r.label)
            out[f"{key}_rate_hz"] = r.rate_hz
            out[f"{key}_region_vr_max_mps"] = r.vr_max_mps
            out[f"{key}_region_omega_r_max_radps"] = r.omega_r_max_radps
            out[f"{key}_linearised_stable"] = v.linear_ok
            out[f"{key}_all_checks_pass"] = v.ok
            out[f"{key}_max_stable_vr_mps"] = v.max_stable_vr_mps
            out[f"{key}_violated_checks"] = ",".join(v.violated_checks) or "none"
            for j, msg in enumerate(v.violations[:2]):
                out[f"{key}_violation_{j + 1}"] = msg
        return out


def verify_tuned(gains: GainSet, regions: Sequence[ReferenceRegion], *, heldout: Sequence[str] = ()) -> TunedVerification:
    """Run :func:`~vrs_symbolic.tune.evaluate.verify_summary` on ``gains`` over each region."""
    summaries = tuple(verify_summary(gains, r.rate_hz, r.vr_max_mps, r.omega_r_max_radps if r.omega_r_max_radps > 0
                                     else 1.0) for r in regions)
    return TunedVerification(tuple(regions), summaries, tuple(heldout))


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


def run_tuning(setup: TuningSetup, *, method: str = "ipopt", max_iter: int | None = None, tol: float | None = None,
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
    """
    if method not in core.METHODS:  # checked here: the per-method defaults below are looked up by it
        raise ValueError(f"method: expected one of {core.METHODS}, got {method!r}")
    robust = setup.options.get("robust")  # a RobustContext (prepare_robust_tuning) or None
    if robust is not None and method != "cma":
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
        tol = 1e-8 if method == "ipopt" else 1e-9
    if stall_iterations == "default":
        stall_iterations = STALL_ITERATIONS[method]
    if isinstance(progress, bool):
        progress = core.Progress(method, enabled=progress, total=max_iter if method == "cma" or not n_starts else None)
    problem, executor = setup.problem, None
    if method == "ipopt" and n_starts > 0 and (workers > 1 or dask is not None):
        import dataclasses

        from vrs_symbolic.campaign.executors import open_executor

        executor = open_executor(workers, dask)
        problem = dataclasses.replace(problem, costs_many=_executor_costs(setup, executor))
    try:
        strategy = core.strategy(method, max_iter=max_iter, tol=tol, sigma0=sigma0, popsize=popsize,
                                 max_evaluations=max_evaluations, seed=seed, hessian=hessian, n_starts=n_starts,
                                 start_radius=start_radius, barrier=barrier)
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
        exact = _exact_evaluation(setup, {"initial": initial, "start": start, "tuned": tuned})
        verify_results = {}
        if run_verify:
            regions = [ReferenceRegion(s.label, 1.0 / s.dt, s.v_max, s.omega_max, s.omega_max,
                                       float(setup.options["omega_r_max"]), float(setup.options["speed_quantile"]))
                       for s in setup.stability]
            regions += [reference_region(h, tuned, omega_r_max=float(setup.options["omega_r_max"])) for h in heldout]
            verification = verify_tuned(tuned, regions, heldout=[r.label for r in regions[len(setup.stability):]])
            verify_results = verification.provenance()
        if heldout:
            from vrs_symbolic.tune.evaluate import tuning_report_rows

            heldout_rows = tuning_report_rows(initial, tuned, [], heldout)
        if robust is not None:
            robust_figures = robust.report(initial, tuned)
        prov = build_provenance(setup, opt, method, exact=exact, heldout=heldout, verify_results=verify_results,
                                started=started, wall_time_s=time.perf_counter() - t0 + setup.timings.get("setup_s", 0.0),
                                command=command, heldout_rows=heldout_rows)
        if robust is not None:
            prov.update(robust.provenance(robust_figures))
        tuned = setup.gain_set(opt.x, prov, source=str(out) if out else "vrs tune")
        if out is not None:
            save_gains(tuned, out)
    return TuneResult(setup=setup, optimization=opt, gains=tuned, exact=exact, heldout_rows=heldout_rows,
                      wall_time_s=time.perf_counter() - t0 + setup.timings.get("setup_s", 0.0),
                      verification=verification, robust=robust_figures)
