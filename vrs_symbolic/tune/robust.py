"""Robust tuning: gains optimised over N drawn plants with common random numbers (issue 20, point 4).

``vrs tune --robust --vary SPEC --trials N`` minimises, over the tuned module gains, a statistic of
the N trials that ``vrs campaign SCENARIO --vary SPEC --seed S --trials N`` would run with those
gains: trial k's draws come from (S, k) alone (:func:`vrs_symbolic.campaign.variations.draw_trial`,
link-consistent starts), and the same N draws are used at every iterate (common random numbers:
the plant, ground, offsets and noise of trial k do not change with the gains, so two iterates are
compared on the same plants). The N trials of an iterate run batched, as a campaign chunk does
(:func:`vrs_symbolic.campaign.trials.simulate_trials`: one compiled call per period steps trials x
modules), with the exact laws -- the same Functions the simulator, the campaign and the C export
evaluate.

The objective (:class:`RobustSpec`):

* ``"p90"``: the ``quantile`` (default 0.9) of the per-trial mean module position error after
  5 s (``mean_pos_err_after_5s_m``), a diverged trial counting as an infinite error, the
  quantile as ``vrs campaign``'s summary computes it (linear interpolation,
  :func:`vrs_symbolic.campaign.statistics.quantile`);
* ``"bounded"``: the fraction of trials *not* bounded (the campaign's definition: not diverged,
  largest error after 5 s below ``threshold_m``, no link broken), ties broken by the quantile:
  ``(1 - bounded fraction) + min(q, threshold) / threshold / (10 N)``, a term below a tenth of
  one trial, so that CMA-ES is not left on a plateau.

Both are piecewise constant or kinked in the gains (a quantile switches trials; the bounded
count is an integer), so the robust tuner runs CMA-ES on the exact statistic (``--method cma``);
no smooth surrogate is built for ipopt.

The uncertainty check (:func:`vrs_symbolic.verify.uncertainty.uncertainty_check`, what ``vrs
verify --uncertainty SPEC --scenario NAME`` computes: worst plant-minus-model acceleration per
channel over the set, against gamma and the condition at the rate) is a constraint when the
switching authority is among the tuned gains (:data:`AUTHORITY_PARAMS`): every candidate must
cover SPEC in both channels (margin ``min(gamma, 2 eps / (T D_max) - gamma) - mismatch >= 0``).
Otherwise it cannot change during the tuning: it is evaluated once, and a set that does not
cover SPEC is reported (a warning and the provenance's verdict), not refused.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from vrs_symbolic.campaign.statistics import quantile as campaign_quantile
from vrs_symbolic.campaign.variations import (VariationSpec, apply_draw, draw_trial, link_consistent_draw,
                                              parse_variations)
from vrs_symbolic.params import GainSet, ParamError

__all__ = ["ROBUST_OBJECTIVES", "AUTHORITY_PARAMS", "DEFAULT_ROBUST_VARY", "RobustSpec", "TrialOutcomes",
           "RobustTrials", "robust_value", "outcomes_from_metrics", "UncertaintyConstraint",
           "UncoveredUncertaintyWarning", "RobustContext", "prepare_robust_tuning", "robust_report",
           "robust_provenance"]

#: ``"p90"``: the quantile of the per-trial mean error after 5 s; ``"bounded"``: the unbounded fraction
ROBUST_OBJECTIVES = ("p90", "bounded")
#: tuned names that change the switching authority of the sliding mode (the uncertainty check is then a
#: constraint); the per-channel entries of a ``[robust]`` table are matched by name when they can be tuned
AUTHORITY_PARAMS = ("gamma", "eps_v", "eps_w", "k_s1", "gamma_v", "gamma_w")
#: the plant variations of issue 14's fig10 campaign, without the start offsets
DEFAULT_ROBUST_VARY = "mass=0.3,inertia=0.3,resistance=0.4"
#: the tie-break of the bounded objective is below 1 / (TIE_BREAK_SHARE x N), a tenth of one trial
TIE_BREAK_SHARE = 10.0


class UncoveredUncertaintyWarning(UserWarning):
    """The gains do not cover the uncertainty set and the tuning cannot change that (no authority tuned)."""


@dataclass(frozen=True)
class RobustSpec:
    """What the robust tuner minimises over the drawn plants (module doc).

    Parameters
    ----------
    vary : str, mapping or VariationSpec
        The variations, in the syntax of ``vrs campaign --vary`` (default the plant's mass,
        inertia and resistance +-30/30/40 %).
    trials : int
        N: trials 0 .. N - 1 of the campaign's stream.
    campaign_seed : int
        The campaign seed the draws come from (``vrs campaign --seed``).
    quantile : float
        The quantile of the ``"p90"`` objective, in (0, 1].
    objective : {"p90", "bounded"}
    threshold_m : float
        "Bounded": largest module error after 5 s below this (``vrs campaign --threshold``).
    duration_s : float or None
        Simulated time of each trial in the optimisation (None: the scenario's); the reported
        before/after figures use the scenario's own duration.
    check_samples : int
        Uniform samples of the uncertainty check per candidate (the final verdict uses the
        check's default, as ``vrs verify --uncertainty``).
    """

    vary: Any = DEFAULT_ROBUST_VARY
    trials: int = 16
    campaign_seed: int = 0
    quantile: float = 0.9
    objective: str = "p90"
    threshold_m: float = 0.5
    duration_s: float | None = None
    check_samples: int = 20_000

    def __post_init__(self) -> None:
        object.__setattr__(self, "vary", parse_variations(self.vary))
        for name in ("trials", "check_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ParamError(f"{name}: expected an integer >= 1, got {v!r}")
        s = self.campaign_seed
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ParamError(f"campaign_seed: expected an integer >= 0 (vrs campaign --seed), got {s!r}")
        q = self.quantile
        if isinstance(q, bool) or not isinstance(q, (int, float)) or not (0 < q <= 1):
            raise ParamError(f"quantile: expected a number in (0, 1], got {q!r}")
        if self.objective not in ROBUST_OBJECTIVES:
            raise ParamError(f"objective: expected one of {ROBUST_OBJECTIVES}, got {self.objective!r}")
        t = self.threshold_m
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t <= 0:
            raise ParamError(f"threshold_m: expected a positive number of metres, got {t!r}")
        d = self.duration_s
        if d is not None and (isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d <= 5.0):
            raise ParamError(f"duration_s: expected a number of seconds > 5 (the errors are taken after 5 s) or "
                             f"None, got {d!r}")

    @property
    def quantile_label(self) -> str:
        return f"p{100 * self.quantile:g}"

    def describe(self) -> str:
        stat = (f"{self.quantile_label} over the trials of the mean module position error after 5 s (diverged: "
                "infinite)" if self.objective == "p90" else
                f"fraction of trials not bounded (max error after 5 s >= {self.threshold_m:g} m, diverged or a link "
                f"broken), ties broken by the {self.quantile_label} error")
        return (f"robust: {stat}; {self.trials} trials of vrs campaign --vary {self.vary.to_text()} --seed {self.campaign_seed} "
                "(common random numbers: the same draws at every iterate), exact simulation, batched")


@dataclass(frozen=True)
class TrialOutcomes:
    """Per trial: ``mean_err`` (mean module error after 5 s, m; inf when diverged), ``max_err``,
    ``diverged``, ``broken`` (a link broke) and ``bounded`` (the campaign's definition)."""

    mean_err: np.ndarray
    max_err: np.ndarray
    diverged: np.ndarray
    broken: np.ndarray
    bounded: np.ndarray

    @property
    def bounded_fraction(self) -> float:
        return float(np.mean(self.bounded))

    def quantile(self, q: float) -> float:
        return campaign_quantile(self.mean_err, q)


def robust_value(outcomes: TrialOutcomes, spec: RobustSpec) -> float:
    """The objective of :class:`RobustSpec` for the trials' outcomes (module doc); lower is better."""
    q = outcomes.quantile(spec.quantile)
    if spec.objective == "p90":
        return q
    n = len(outcomes.bounded)
    tie = min(q, spec.threshold_m) / spec.threshold_m / (TIE_BREAK_SHARE * n)
    return (1.0 - outcomes.bounded_fraction) + tie


def outcomes_from_metrics(metrics: Sequence[dict], threshold_m: float) -> TrialOutcomes:
    """:class:`TrialOutcomes` from the ``metrics.json`` dicts of the trials (bounded: as ``vrs campaign``)."""
    from vrs_symbolic.campaign.trials import trial_metric

    diverged = np.array([bool(m["diverged"]) for m in metrics])
    mean_err = np.array([math.inf if d or m["mean_pos_err_after_5s_m"] is None else float(m["mean_pos_err_after_5s_m"])
                         for m, d in zip(metrics, diverged)])
    max_err = np.array([math.inf if d or m["max_pos_err_after_5s_m"] is None else float(m["max_pos_err_after_5s_m"])
                        for m, d in zip(metrics, diverged)])
    broken = np.array([(trial_metric(m, "n_links_broken") or 0) > 0 for m in metrics])
    bounded = ~diverged & np.isfinite(max_err) & (max_err < threshold_m) & ~broken
    return TrialOutcomes(mean_err, max_err, diverged, broken, bounded)


class RobustTrials:
    """The N trials of a campaign on one scenario, for any gains: drawn once, simulated batched.

    Parameters
    ----------
    scenario : str, Scenario or TOML path
        The scenario (with a formation), as ``vrs campaign`` takes it.
    base_gains : GainSet
        The gains the draws are made with (absolute mass/inertia spreads read its plant); the
        tuned gains differ only in their ``[module]`` entries, so the draws are the same for all.
    spec : RobustSpec
    """

    def __init__(self, scenario, base_gains: GainSet, spec: RobustSpec):
        from vrs_symbolic.sim import initial_module_states, plan_loop

        plan = plan_loop(scenario, gains=base_gains)
        sc, gs, fm = plan.scenario, plan.gains, plan.formation
        if fm is None:
            raise ParamError(f"scenario: robust tuning needs a scenario with a formation, got {sc.name!r} (VRS only)")
        self.spec = spec
        self.scenario, self.formation = sc, fm
        self.base_poses = initial_module_states(sc, fm, np.asarray(sc.initial_pose, float))[:, :3]
        vary: VariationSpec = spec.vary
        self.draws = []
        for k in range(spec.trials):  # as campaign.trials.trial_inputs: draw, then link-consistent starts
            draw = draw_trial(vary, spec.campaign_seed, k, fm.n_modules, gs)
            self.draws.append(link_consistent_draw(draw, vary, sc, fm, self.base_poses))

    def runs(self, gains: GainSet, duration_s: float | None = None) -> list[tuple[Any, GainSet]]:
        """``(scenario, gains)`` of each trial with ``gains`` (``simulate(*run)`` is its exact run)."""
        sc = self.scenario if duration_s is None else self.scenario.replace(duration_s=float(duration_s))
        return [apply_draw(d, sc, gains, self.formation, self.base_poses) for d in self.draws]

    def outcomes(self, gains: GainSet, duration_s: float | None = None) -> TrialOutcomes:
        """Simulate the N trials with ``gains`` (batched) and summarise them."""
        from vrs_symbolic.campaign.trials import simulate_trials
        from vrs_symbolic.metrics import compute_metrics

        with warnings.catch_warnings():  # the scenario's overrides warning is printed once by the caller
            warnings.simplefilter("ignore")
            results = simulate_trials(self.runs(gains, duration_s))
            metrics = [compute_metrics(r) for r in results]
        return outcomes_from_metrics(metrics, self.spec.threshold_m)


def _channel_names(params: Sequence[str]) -> dict[str, tuple[str | None, str | None]]:
    """Per channel, the tuned names of its gamma and its eps (None where not tuned)."""
    gamma = {"v": next((p for p in ("gamma_v", "gamma") if p in params), None),
             "omega": next((p for p in ("gamma_w", "gamma") if p in params), None)}
    return {"v": (gamma["v"], "eps_v" if "eps_v" in params else None),
            "omega": (gamma["omega"], "eps_w" if "eps_w" in params else None)}


class UncertaintyConstraint:
    """The uncertainty check as a constraint of the tuned gains: ``h(theta) >= 0`` per channel.

    ``h_ch = min(gamma_ch, 2 eps_ch / (T D_max) - gamma_ch) - mismatch_ch`` (the check's
    ``margin``; negative also when D_min <= 0), from
    :func:`~vrs_symbolic.verify.uncertainty.uncertainty_check` with the scenario (its overrides
    and ground) at its control rate over the region its run visits (what ``vrs verify
    --uncertainty SPEC --scenario NAME`` checks). Values are cached by point.
    """

    def __init__(self, gain_set_of, scenario_name, spec: RobustSpec, rate_hz: float, region, n_samples: int):
        self.gain_set_of, self.scenario, self.spec = gain_set_of, scenario_name, spec
        self.rate_hz, self.region, self.n_samples = float(rate_hz), region, int(n_samples)
        self._cache: dict[bytes, np.ndarray] = {}
        self.labels = [f"uncertainty {spec.vary.to_text()}: channel {ch} covered" for ch in ("v", "omega")]

    def check(self, gains: GainSet, final: bool = False):
        """The uncertainty check of ``gains``: small search per candidate, ``vrs verify``'s for the verdict."""
        from vrs_symbolic.verify.uncertainty import uncertainty_check

        search = {} if final else dict(n_samples=self.n_samples, n_starts=2, n_refine=2)
        return uncertainty_check(gains, self.spec.vary, region=self.region, rate_hz=self.rate_hz,
                                 scenario=self.scenario, **search)

    @staticmethod
    def margins(result) -> np.ndarray:
        out = []
        for ch in ("v", "omega"):
            c = result.channels[ch]
            m = float(c["margin"])
            out.append(m if c["covered"] or m < 0 else -1e-6)  # covered decides (D_min > 0, strict d < gamma)
        return np.array(out)

    def __call__(self, theta) -> np.ndarray:
        theta = np.asarray(theta, float)
        key = theta.tobytes()
        if key not in self._cache:
            self._cache[key] = self.margins(self.check(self.gain_set_of(theta)))
        return self._cache[key]

    def project(self, theta, params: Sequence[str], lower, upper, iterations: int = 30) -> np.ndarray:
        """The start moved until the set is covered: the tuned gamma above the mismatch and each tuned
        eps up to the rate condition (``T D_max (gamma + d) <= 2 eps``), 10 % margins, in log gains.

        Raises
        ------
        vrs_symbolic.tune.core.InfeasibleBoundsError
            When the bounds (or the names tuned) do not let the authority cover the set.
        """
        from vrs_symbolic.tune.core import InfeasibleBoundsError

        theta = np.clip(np.asarray(theta, float).copy(), lower, upper)
        names = _channel_names(params)
        index = {p: i for i, p in enumerate(params)}
        for _ in range(iterations):
            res = self.check(self.gain_set_of(theta))
            if res.ok:
                return theta
            D_max, T = res.D_range[1], 1.0 / self.rate_hz
            new = np.exp(theta)
            for ch in res.runs_out:
                c = res.channels[ch]
                g_name, e_name = names[ch]
                d = float(c["residual_mismatch"])
                gamma = float(c["gamma"])
                if g_name is not None and d >= gamma:
                    gamma = 1.1 * d
                    new[index[g_name]] = max(new[index[g_name]], gamma)
                if e_name is not None:
                    new[index[e_name]] = max(new[index[e_name]], 1.1 * T * D_max * (gamma + 1.1 * d) / 2.0)
            moved = np.clip(np.log(new), lower, upper)
            if np.allclose(moved, theta):
                break
            theta = moved
        res = self.check(self.gain_set_of(theta))
        if res.ok:
            return theta
        reasons = "; ".join(f"{ch}: {', '.join(res.channels[ch]['reasons'])}" for ch in res.runs_out)
        raise InfeasibleBoundsError(
            f"uncertainty: no start within the bounds covers --vary {self.spec.vary.to_text()} (the tuned authority "
            f"{[p for p in params if p in AUTHORITY_PARAMS]} moved as far as the bounds allow): {reasons}; widen the "
            "bounds of gamma / eps_v / eps_w or tune the missing ones")


@dataclass
class RobustContext:
    """What :func:`~vrs_symbolic.tune.tuner.run_tuning` needs of a robust tuning (``setup.options["robust"]``)."""

    spec: RobustSpec
    trials: RobustTrials
    constraint: UncertaintyConstraint
    constrained: bool  # the uncertainty check is a constraint (the authority is tuned)
    start_check: Any  # UncertaintyResult of the initial gains (final search)
    outcomes: dict = dataclasses.field(default_factory=dict)  # per evaluated point (theta bytes): TrialOutcomes

    def report(self, initial: GainSet, tuned: GainSet) -> dict[str, Any]:
        """:func:`robust_report` of this tuning."""
        return robust_report(self, initial, tuned)

    def provenance(self, report: dict[str, Any] | None) -> dict[str, Any]:
        """:func:`robust_provenance` of this tuning."""
        return robust_provenance(self, report)


def prepare_robust_tuning(scenario, params=None, *, robust: RobustSpec | None = None, gains=None, bounds=None,
                          spec=None, speed_quantile: float = 1.0, speed_margin: float = 0.02, omega_r_max: float = 1.0):
    """The robust tuning problem (module doc) as a :class:`~vrs_symbolic.tune.tuner.TuningSetup` for CMA-ES.

    The stability constraints and the start are those of
    :func:`~vrs_symbolic.tune.tuner.prepare_tuning` on the scenario's nominal run; the objective
    is :func:`robust_value` of the N trials; with the authority tuned the uncertainty check is a
    numeric constraint and the start is moved until it covers the set
    (:meth:`UncertaintyConstraint.project`).

    Parameters
    ----------
    scenario : str
        A scenario name or TOML file (as ``vrs campaign`` takes it).
    params : str or sequence of str
        Tuned ModuleGains names (default :data:`~vrs_symbolic.tune.tuner.DEFAULT_PARAMS`).
    robust : RobustSpec
    gains, bounds, spec, speed_quantile, speed_margin, omega_r_max
        As for :func:`~vrs_symbolic.tune.tuner.prepare_tuning` (``spec`` only serves the exact
        re-simulation of the nominal case).

    Raises
    ------
    ValueError
        Bad names, bounds or spec; ``InfeasibleBoundsError`` when the bounds exclude every stable
        gain, or (authority tuned) every gain that covers the set.
    """
    import time

    from vrs_symbolic.params import load_gains
    from vrs_symbolic.scenarios import load_scenario
    from vrs_symbolic.tune import core
    from vrs_symbolic.tune.evaluate import reference_region, safe_key
    from vrs_symbolic.tune.objective import ObjectiveSpec, build_case
    from vrs_symbolic.tune.tuner import (DEFAULT_PARAMS, TuningSetup, _scenario_stability_spec, parse_bounds,
                                         parse_params, stability_problem)
    from vrs_symbolic.verify.inputs import OperatingRegion

    t0 = time.perf_counter()
    robust = robust if robust is not None else RobustSpec()
    if not isinstance(robust, RobustSpec):
        raise TypeError(f"robust: expected a RobustSpec, got {type(robust).__name__}")
    spec = spec or ObjectiveSpec()
    params = parse_params(DEFAULT_PARAMS if params is None else params)
    bounds = parse_bounds(bounds, params)
    if not isinstance(scenario, str):
        raise TypeError(f"scenario: expected a scenario name or TOML file (as vrs campaign takes it), got "
                        f"{type(scenario).__name__}")
    sc = load_scenario(scenario)
    base = gains if isinstance(gains, GainSet) else load_gains(gains if gains is not None else sc.gains)
    overridden = sorted(set(sc.overrides.get("module", {})) & set(params))
    if overridden:
        raise ValueError(f"scenario {sc.name!r} overrides the tuned gain(s) {overridden} itself; tuning them on it "
                         "would have no effect")
    label = safe_key(sc.name)
    case = build_case(sc, gains=base, label=label)  # the nominal run: stability region, exact re-simulation
    case.weights(spec)
    stab = [_scenario_stability_spec(label, [case], speed_quantile=speed_quantile, speed_margin=speed_margin,
                                     omega_r_max=omega_r_max)]
    sp = stability_problem(base, params, bounds, stab)

    def gain_set_of(theta) -> GainSet:
        return base.with_module_gains(**dict(zip(params, np.exp(np.asarray(theta, float)).tolist())))

    trials = RobustTrials(scenario, base, robust)
    seen = reference_region(scenario, base, omega_r_max=omega_r_max)
    region = OperatingRegion(vr_max=seen.vr_max_mps, omega_r_max=max(seen.omega_r_max_radps, 1e-3))
    constraint = UncertaintyConstraint(gain_set_of, sc, robust, seen.rate_hz, region, robust.check_samples)
    constrained = any(p in AUTHORITY_PARAMS for p in params)
    start_check = constraint.check(base, final=True)
    theta_start = sp.theta_start
    if constrained:
        theta_start = constraint.project(theta_start, params, sp.lower, sp.upper)
        probe = core.Problem(names=params, lower=sp.lower, upper=sp.upper, costs=lambda th: np.zeros(1),
                             constraints=sp.constraints, constraint_labels=sp.labels)
        if not probe.is_feasible(theta_start):
            raise core.InfeasibleBoundsError(
                f"uncertainty: the start that covers --vary {robust.vary.to_text()} violates the stability "
                f"constraints ({'; '.join(probe.violated_labels(theta_start)[:3])})")
    elif not start_check.ok:
        warnings.warn(f"uncertainty: the gains do not cover --vary {robust.vary.to_text()} (runs out: "
                      f"{', '.join(start_check.runs_out)}) and none of {', '.join(AUTHORITY_PARAMS[:4])} is tuned, so "
                      "the tuning cannot change that; tune gamma (and eps_v, eps_w) to impose it",
                      UncoveredUncertaintyWarning, stacklevel=2)
    context = RobustContext(robust, trials, constraint, constrained, start_check)

    def costs(theta):
        outcome = trials.outcomes(gain_set_of(theta), robust.duration_s)
        context.outcomes[np.asarray(theta, float).tobytes()] = outcome
        return np.array([robust_value(outcome, robust)])

    problem = core.Problem(names=params, lower=sp.lower, upper=sp.upper, costs=costs, constraints=sp.constraints,
                           constraint_labels=sp.labels, aggregate="mean", display=sp.show,
                           case_labels=[f"{label} robust ({robust.trials} trials)"],
                           numeric_constraints=constraint if constrained else None,
                           numeric_constraint_labels=constraint.labels if constrained else None)
    options = dict(speed_quantile=speed_quantile, speed_margin=speed_margin, omega_r_max=omega_r_max,
                   backend="exact simulation (batched trials)", seeds=None, case_scale=[1.0], robust=context)
    timings = dict(cases_s=0.0, projection_s=sp.projection_s, compile_s=0.0, setup_s=time.perf_counter() - t0)
    return TuningSetup(params=params, base_gains=base, case_names=[label], cases=[case], spec=spec,
                       stability=sp.stability, stability_source=sp.source, bounds=bounds, problem=problem,
                       theta_initial=sp.theta_initial, theta_start=theta_start, evaluators=[], timings=timings,
                       options=options, prepare_args={})


def robust_report(context: RobustContext, initial: GainSet, tuned: GainSet) -> dict[str, Any]:
    """Exact figures of the initial and the tuned gains on the same N trials at the scenario's own
    duration, and the uncertainty check of the tuned set (``vrs verify --uncertainty``'s search)."""
    rows = {key: context.trials.outcomes(gs) for key, gs in (("initial", initial), ("tuned", tuned))}
    check = context.constraint.check(tuned, final=True)
    return {"outcomes": rows, "check": check}


def robust_provenance(context: RobustContext, report: dict[str, Any] | None) -> dict[str, Any]:
    """The provenance entries of a robust tuning (flat, one nesting)."""
    spec = context.spec
    out: dict[str, Any] = {
        "objective": spec.describe(),
        "robust_vary": spec.vary.to_text(),
        "robust_trials": int(spec.trials),
        "robust_campaign_seed": int(spec.campaign_seed),
        "robust_quantile": float(spec.quantile),
        "robust_objective": spec.objective,
        "robust_threshold_m": float(spec.threshold_m),
        "robust_optimisation_duration_s": "scenario" if spec.duration_s is None else float(spec.duration_s),
        "uncertainty_constraint": ("imposed on every candidate (the authority is tuned)" if context.constrained else
                                   "not imposed (no authority tuned: it cannot change)"),
        "uncertainty_initial": "covered" if context.start_check.ok else f"runs out: {', '.join(context.start_check.runs_out)}",
    }
    if report is not None:
        for key, o in report["outcomes"].items():
            out[f"robust_{key}"] = {spec.quantile_label.replace(".", "_") + "_mean_pos_err_after_5s_m": _finite(o.quantile(spec.quantile)),
                                    "bounded_fraction": o.bounded_fraction, "diverged": int(np.sum(o.diverged)),
                                    "links_broken": int(np.sum(o.broken))}
        check = report["check"]
        out["uncertainty_verdict"] = "covered" if check.ok else f"runs out: {', '.join(check.runs_out)}"
        out["uncertainty_margin"] = {ch: float(check.channels[ch]["margin"]) for ch in ("v", "omega")}
    return out


def _finite(x: float) -> float | str:
    return float(x) if math.isfinite(x) else "inf"
