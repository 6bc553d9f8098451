"""Tuning the ref. [4] baseline's own constants: a fair reconstruction (issue 27).

The Fig. 11 baseline (:mod:`vrs_symbolic.symbolic.baseline`) is a reconstruction: the paper
gives its PID gains, and the reconstruction chose the rest (d_0 of the bearing / heading
blend, the blend exponent, the derivative filter, the heading-channel scale). Those choices
are runtime inputs of its Function; here they are tuned, as the paper's gains were chosen for
its own method, on the baseline's own objective:

    J(c) = mean over the training seeds s of  mean_pos_err_after_5s_m(fig11 with constants c, seed s)

the metric the paper's "about 10 %" claim compares (inf where a run diverges). The search is
CMA-ES (:class:`~vrs_symbolic.tune.cma_es.Cma` through :func:`~vrs_symbolic.tune.core.minimize`)
on exact simulations (the unrolled tuner runs the paper's controller only), within
:data:`~vrs_symbolic.symbolic.baseline.BASELINE_CONSTANT_BOUNDS`, in coordinates scaled to
[0, 1] per constant: logarithmic for d_0 and s_phi (ratios matter), linear for n and T_f (T_f
starts at 0). The paper's k_p, k_i, k_d stay as given. The training seeds are not the
scenario's own seed, nor the report's repeats (seeds drawn by ``SeedSequence``), so the report
judges the tuned constants on runs they were not tuned on.

The result ships as data: a scenario derived from the tuned one (``base = "fig11"``) with the
tuned ``[baseline]`` and a ``[provenance]`` table (:func:`baseline_scenario_toml`);
``vrs tune --scenario fig11 --params bearing_blend_m,...`` writes it.
"""

from __future__ import annotations

import math
import platform
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from vrs_symbolic.params import ParamError, atomic_write_text
from vrs_symbolic.symbolic.baseline import BASELINE_CONSTANT_BOUNDS, BaselinePidGains
from vrs_symbolic.tune.core import Cma, OptimizationResult, Problem, minimize

__all__ = ["BASELINE_PARAMS", "TRAINING_SEEDS", "LOG_SCALED", "BaselineTuning", "baseline_costs", "baseline_problem",
           "tune_baseline", "baseline_scenario_toml", "write_baseline_scenario"]

#: The constants tuned by default: every number the reconstruction chose.
BASELINE_PARAMS = tuple(BASELINE_CONSTANT_BOUNDS)
#: Noise seeds of the objective: neither fig11's own (1) nor the report's repeats (SeedSequence draws).
TRAINING_SEEDS = (2, 3, 4)
#: Constants searched on a log scale (the others linearly).
LOG_SCALED = frozenset({"bearing_blend_m", "heading_gain_scale"})
#: The metric of the objective (the one the "about 10 %" claim compares).
METRIC = "mean_pos_err_after_5s_m"


def _scenario(scenario):
    from vrs_symbolic.scenarios import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if sc.controller_pid is None:
        raise ParamError(f"scenario: the baseline's constants are tuned on a scenario that runs it (controller = "
                         f"'individual_pid', e.g. fig11), got {sc.name!r} with controller {sc.controller!r}")
    return sc


def baseline_costs(scenario, pid: BaselinePidGains, seeds: Sequence[int]) -> np.ndarray:
    """The metric :data:`METRIC` of ``scenario`` run with the baseline parameters ``pid``, one per seed
    (inf where the run diverges); the runs are batched (``campaign.trials.simulate_trials``)."""
    from vrs_symbolic.campaign.trials import simulate_trials
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import plan_loop

    sc = _scenario(scenario).replace(baseline_pid=pid)
    gs = plan_loop(sc).gains
    results = simulate_trials([(sc.replace(seed=int(s)), gs) for s in seeds])
    out = []
    for res in results:
        m = compute_metrics(res)
        value = m.get(METRIC)
        out.append(math.inf if m["diverged"] or value is None or not math.isfinite(value) else float(value))
    return np.array(out)


def _bounds(params: Sequence[str], bounds) -> dict[str, tuple[float, float]]:
    box = {}
    extra = dict(bounds or {})
    unknown = sorted(set(extra) - set(params))
    if unknown:
        raise ParamError(f"bounds: only the tuned constants {list(params)} take bounds, got {unknown}")
    for name in params:
        lo, hi = extra.get(name, BASELINE_CONSTANT_BOUNDS[name])
        dlo, dhi = BASELINE_CONSTANT_BOUNDS[name]
        if not (math.isfinite(lo) and math.isfinite(hi) and dlo <= lo < hi <= dhi):
            raise ParamError(f"bounds: {name} must lie in its documented range [{dlo:g}, {dhi:g}] with lower < upper, "
                             f"got [{lo!r}, {hi!r}]")
        box[name] = (float(lo), float(hi))
    return box


@dataclass(frozen=True)
class BaselineTuning:
    """The problem of :func:`baseline_problem`: its coordinates and the map back to the parameters."""

    scenario: object
    params: tuple[str, ...]
    box: dict
    start: BaselinePidGains
    seeds: tuple[int, ...]

    def to_x(self, pid: BaselinePidGains) -> np.ndarray:
        """The search coordinates (each constant scaled into [0, 1] over its box) of ``pid``."""
        x = []
        for name in self.params:
            lo, hi = self.box[name]
            v = min(max(getattr(pid, name), lo), hi)
            x.append((math.log(v / lo) / math.log(hi / lo)) if name in LOG_SCALED else (v - lo) / (hi - lo))
        return np.array(x)

    def to_pid(self, x) -> BaselinePidGains:
        """The baseline parameters at the coordinates ``x`` (the untuned ones from the start)."""
        values = {}
        for name, xi in zip(self.params, np.clip(np.asarray(x, float), 0.0, 1.0)):
            lo, hi = self.box[name]
            values[name] = lo * (hi / lo) ** xi if name in LOG_SCALED else lo + (hi - lo) * xi
        return self.start.replace(**values)


def baseline_problem(scenario, params: Sequence[str] = BASELINE_PARAMS, *, seeds: Sequence[int] = TRAINING_SEEDS,
                     bounds=None) -> tuple[Problem, BaselineTuning]:
    """The :class:`~vrs_symbolic.tune.problem.Problem` of the module doc (costs: one per seed, their mean)."""
    sc = _scenario(scenario)
    params = tuple(params)
    bad = sorted(set(params) - set(BASELINE_PARAMS))
    if not params or bad or len(set(params)) != len(params):
        raise ParamError(f"params: expected distinct constants of the baseline among {list(BASELINE_PARAMS)}, got "
                         f"{list(params)}")
    seeds = tuple(int(s) for s in seeds)
    if not seeds or any(s < 0 for s in seeds):
        raise ParamError(f"seeds: expected at least one seed >= 0, got {list(seeds)}")
    tuning = BaselineTuning(sc, params, _bounds(params, bounds), sc.baseline_pid, seeds)
    problem = Problem(names=tuple(f"x_{n}" for n in params), lower=np.zeros(len(params)), upper=np.ones(len(params)),
                      costs=lambda x: baseline_costs(sc, tuning.to_pid(x), seeds),
                      display=lambda x: {n: getattr(tuning.to_pid(x), n) for n in params},
                      case_labels=[f"{sc.name}-seed{s}" for s in seeds])
    return problem, tuning


def tune_baseline(scenario="fig11", params: Sequence[str] = BASELINE_PARAMS, *, seeds: Sequence[int] = TRAINING_SEEDS,
                  bounds=None, max_iter: int = 12, popsize: int | None = 8, sigma0: float = 0.25, seed: int = 0,
                  time_limit_s: float | None = None, progress: bool = False,
                  command: str = "") -> tuple[BaselinePidGains, OptimizationResult, dict]:
    """Tune the baseline's constants (module doc): ``(tuned parameters, optimisation, provenance)``.

    The start is the scenario's own ``[baseline]``; the result is never worse than it on the
    training seeds (the start is evaluated first and kept when nothing beats it).
    """
    if len(tuple(params)) < 2:
        raise ParamError(f"params: CMA-ES searches two constants or more, got {list(params)} (run a sweep for one)")
    problem, tuning = baseline_problem(scenario, params, seeds=seeds, bounds=bounds)
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    x0 = tuning.to_x(tuning.start)
    result = minimize(problem, x0, Cma(max_iter=max_iter, popsize=popsize, sigma0=sigma0, seed=seed),
                      time_limit_s=time_limit_s, progress=progress)
    tuned = tuning.start if np.array_equal(result.x, x0) else tuning.to_pid(result.x)
    tuned = tuned.replace(**{n: float(f"{getattr(tuned, n):.4g}") for n in params})  # a readable file
    import casadi as ca
    import cma

    from vrs_symbolic import __version__

    provenance = {
        "tool": "vrs tune (vrs_symbolic.tune.baseline.tune_baseline)",
        "command": command,
        "started": started,
        "method": "cma (CMA-ES on exact simulations; coordinates in [0, 1] per constant, log for "
                  + ", ".join(sorted(LOG_SCALED & set(params))) + ")",
        "scenario": tuning.scenario.name,
        "params": list(params),
        "bounds": [f"{n} {lo:g}:{hi:g}" for n, (lo, hi) in tuning.box.items()],
        "objective": f"{METRIC} of the scenario, mean over the training seeds (inf when a run diverges)",
        "training_seeds": list(tuning.seeds),
        "start": [f"{n} = {getattr(tuning.start, n):g}" for n in params],
        "objective_start": float(result.value0),
        "objective_tuned_rounded": float(np.mean(baseline_costs(tuning.scenario, tuned, tuning.seeds))),
        "objective_tuned": float(result.value),
        "cma": f"max_iter {max_iter}, popsize {popsize}, sigma0 {sigma0:g}, seed {seed}; {result.status}; "
               f"{result.iterations} generations, {result.n_evaluations} evaluations, {result.wall_time_s:.0f} s",
        "versions": f"vrs_symbolic {__version__}, casadi {ca.__version__}, cma {cma.__version__}, "
                    f"python {platform.python_version()}",
        "note": "the paper's k_p, k_i, k_d are kept; the values are rounded to 4 significant digits "
                "(objective_tuned_rounded is the objective at the written values)",
    }
    return tuned, result, provenance


def baseline_scenario_toml(base: str, name: str, pid: BaselinePidGains, provenance: dict) -> str:
    """The TOML of a scenario that is ``base`` with the baseline parameters ``pid`` (and a ``[provenance]``)."""
    from vrs_symbolic.params import _toml_value, dumps_toml

    objective = provenance.get("objective_tuned_rounded", provenance.get("objective_tuned"))
    values = ", ".join(f"{n} = {getattr(pid, n):g}" for n in provenance.get("params", ()))
    seeds = provenance.get("training_seeds")
    description = (f"{base} with the reconstruction constants of ref. [4] tuned by CMA-ES on its own mean position "
                   f"error after 5 s (seeds {seeds}): {values}"
                   + (f"; objective {objective:.4g} m" if isinstance(objective, float) else ""))
    title = f"{base} under the ref. [4] baseline with its own constants tuned (fair reconstruction)"
    head = [
        f"# {name}: {base} with the ref. [4] baseline's constants tuned on its own objective (issue 27):",
        "# written by vrs_symbolic.tune.baseline (see [provenance]); the [baseline] numbers are data, not edited.",
        f"name = {_toml_value(name)}",
        f"base = {_toml_value(base)}",
        f"title = {_toml_value(title)}",
        f"description = {_toml_value(description)}",
        "",
    ]
    return "\n".join(head) + dumps_toml({"baseline": pid.to_dict(), "provenance": provenance})


def write_baseline_scenario(path, base: str, name: str, pid: BaselinePidGains, provenance: dict) -> None:
    """Write :func:`baseline_scenario_toml` atomically to ``path``."""
    atomic_write_text(path, baseline_scenario_toml(base, name, pid, provenance))
