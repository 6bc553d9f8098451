"""CMA-ES (the ``cma`` package) on a :class:`~vrs_symbolic.tune.problem.Problem` (:class:`Cma`, a
strategy of :func:`vrs_symbolic.tune.core.minimize`): the box by ``cma``'s bound handling, the
constraints by a penalty that ranks every infeasible point behind the (feasible) start.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from vrs_symbolic.tune.problem import FEASIBILITY_TOL, Problem

__all__ = ["Cma"]


def _minimize_cma(problem: Problem, x0, tracker, value0, *, max_iter, tol, time_limit_s, progress, stop, target,
                  stall, sigma0, popsize, max_evaluations, seed):
    import cma

    # infeasible candidates rank behind the feasible start, and among themselves by violation
    reject_base = (value0 if math.isfinite(value0) else 0.0) + abs(value0 if math.isfinite(value0) else 1.0) + 1.0

    def penalised(x):
        x = np.asarray(x, float)
        v = problem.violation(x)
        if v > FEASIBILITY_TOL:  # not simulated, so not counted as an evaluation
            return reject_base + 1.0 + min(v, 1e6)
        value = tracker.record(x, np.asarray(problem.costs(x), float).ravel())
        return value if math.isfinite(value) else reject_base

    opts = {
        "bounds": [problem.lower.tolist(), problem.upper.tolist()],
        "seed": int(seed) + 1,  # cma treats seed 0 as "random"
        "verbose": -9,
        "tolx": 1e-6,
        "tolfun": tol,
        "tolflatfitness": 10,
        "maxiter": int(max_iter),
    }
    if popsize is not None:
        opts["popsize"] = int(popsize)
    if max_evaluations is not None:
        opts["maxfevals"] = int(max_evaluations)
    es = cma.CMAEvolutionStrategy(np.asarray(x0, float).tolist(), float(sigma0), opts)
    generation = 0
    status = "running"
    while True:
        stop_dict = es.stop()
        if stop_dict:
            status = "cma: " + ", ".join(f"{k}" for k in stop_dict)
            break
        candidates = es.ask()
        values = []
        for x in candidates:  # a large population takes minutes: a stop request ends it between candidates
            if stop.requested:
                break
            values.append(penalised(x))
        if len(values) < len(candidates):  # the partial generation is not told (the best so far is kept)
            status = f"cma: stopped ({stop.reason})"
            break
        es.tell(candidates, values)
        generation += 1
        progress.update(generation, float(np.min(values)), tracker.best_value,
                        problem.show(tracker.best_x if tracker.best_x is not None else es.result.xfavorite))
        if stop.requested:
            status = f"cma: stopped ({stop.reason})"
            break
        if target is not None and tracker.best_value <= target:
            status = "cma: target reached"
            break
        if time_limit_s is not None and time.perf_counter() - tracker.t0 > time_limit_s:
            status = "cma: time limit"
            break
        if stall.stalled(tracker.best_value):
            status = f"cma: no relative improvement > {stall.rel_tol:g} in {stall.patience} generations"
            break
    return status, generation


@dataclass(frozen=True)
class Cma:
    """CMA-ES on the aggregated objective, a strategy of :func:`~vrs_symbolic.tune.core.minimize`.

    Parameters
    ----------
    max_iter : int
        Generations.
    tol : float
        CMA-ES ``tolfun``.
    sigma0 : float
        Initial step, in the units of x.
    popsize : int, optional
        Population (cma's default when None).
    max_evaluations : int, optional
        Evaluation budget.
    seed : int
        Seed of the search (deterministic).
    """

    name: ClassVar[str] = "cma"
    #: it needs the costs only (no derivatives)
    gradients: ClassVar[bool] = False
    max_iter: int = 100
    tol: float = 1e-8
    sigma0: float = 0.3
    popsize: int | None = None
    max_evaluations: int | None = None
    seed: int = 0

    def check(self, problem: Problem) -> None:
        """CMA-ES takes every problem (numeric constraints by the penalty)."""

    def run(self, problem: Problem, x0, tracker, costs0, value0, *, time_limit_s, progress, stop, target,
            stall) -> tuple[str, int]:
        """Optimise from the feasible ``x0`` (already recorded in ``tracker``): ``(status, iterations)``."""
        return _minimize_cma(problem, x0, tracker, value0, max_iter=self.max_iter, tol=self.tol,
                             time_limit_s=time_limit_s, progress=progress, stop=stop, target=target, stall=stall,
                             sigma0=self.sigma0, popsize=self.popsize, max_evaluations=self.max_evaluations,
                             seed=self.seed)
