"""The generic core of the tuner: minimise costs over bounded parameters, with a strategy object.

A :class:`~vrs_symbolic.tune.problem.Problem` is ``min_x aggregate(costs(x))`` subject to
``lower <= x <= upper`` and ``constraints(x) >= 0``, where ``costs`` returns one value per case
(scenario and noise seed) and ``aggregate`` is their mean or their maximum (worst case). Nothing
here knows about robots: the gain tuner (:mod:`vrs_symbolic.tune.tuner`) and the known-optimum
tests build their problems from casadi Functions and hand them to :func:`minimize` with a
strategy:

* :class:`~vrs_symbolic.tune.ipopt.Ipopt`: interior point with exact gradients of the costs
  and a Gauss-Newton or limited-memory Hessian; optionally a deterministic Halton design about
  the start first (:mod:`vrs_symbolic.tune.design`);
* :class:`~vrs_symbolic.tune.cma_es.Cma`: CMA-ES on the same aggregated objective.

Both keep the best *feasible* point of every evaluation (:mod:`vrs_symbolic.tune.progress`), so
an interrupted run (Ctrl-C, see :class:`StopRequest`) or a time limit still returns the best
result so far. A command line maps its ``--method ipopt|cma`` and the other flags to a strategy
with :func:`strategy`.

The module keeps the names it had before the split (``Problem``, ``Progress``, ``start_design``, ...).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from vrs_symbolic.interrupts import StopRequest, interrupt_to_stop
from vrs_symbolic.tune.cma_es import Cma
from vrs_symbolic.tune.design import start_design
from vrs_symbolic.tune.ipopt import BARRIERS, HESSIANS, Ipopt
from vrs_symbolic.tune.problem import AGGREGATES, FEASIBILITY_TOL, InfeasibleBoundsError, Problem, project_into_feasible
from vrs_symbolic.tune.progress import OptimizationResult, Progress, Stall, Tracker

__all__ = [
    "METHODS",
    "AGGREGATES",
    "BARRIERS",
    "HESSIANS",
    "FEASIBILITY_TOL",
    "STRATEGIES",
    "Cma",
    "Ipopt",
    "InfeasibleBoundsError",
    "Problem",
    "OptimizationResult",
    "StopRequest",
    "Progress",
    "interrupt_to_stop",
    "project_into_feasible",
    "start_design",
    "strategy",
    "minimize",
]

#: The strategies by their command-line name (``vrs tune --method``).
STRATEGIES: dict[str, type[Ipopt] | type[Cma]] = {cls.name: cls for cls in (Ipopt, Cma)}
METHODS = tuple(STRATEGIES)


def strategy(method: str, **options) -> Ipopt | Cma:
    """The strategy named ``method`` (``"ipopt"`` or ``"cma"``) with those ``options`` it takes.

    Options of the other strategy are left out, so a command line can pass all its flags:
    ``strategy("cma", max_iter=30, seed=1, barrier="adaptive")`` is ``Cma(max_iter=30, seed=1)``.
    """
    if method not in STRATEGIES:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    cls = STRATEGIES[method]
    taken = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in options.items() if k in taken})


def minimize(problem: Problem, x0, method: Ipopt | Cma | None = None, *, time_limit_s: float | None = None,
             progress: Progress | bool = False, stop: StopRequest | None = None, target: float | None = None,
             stall_iterations: int | None = None, stall_tol: float = 1e-4) -> OptimizationResult:
    """Minimise ``problem`` from the feasible start ``x0`` with the strategy ``method``.

    Parameters
    ----------
    problem : Problem
    x0 : array-like
        Start; must be feasible (use ``project_into_feasible``).
    method : Ipopt or Cma, default Ipopt()
        The strategy and its options (iterations, tolerance, ...); :func:`strategy` builds one
        from a name.
    time_limit_s : float, optional
        Wall-time limit of the optimisation (the best point so far is returned).
    progress : Progress or bool
        Progress line on stderr (True: a default one).
    stop : StopRequest, optional
        Polled between iterations (Ctrl-C with ``interrupt_to_stop``).
    target : float, optional
        Stop as soon as the best objective is <= target (benchmarks "time to a value").
    stall_iterations, stall_tol
        Stop when the best value has not improved by ``stall_tol`` (relative) for
        ``stall_iterations`` iterations (None: never). Rough objectives (long closed-loop
        horizons) keep ipopt's line search busy long after the useful progress.

    Returns
    -------
    OptimizationResult
        The best feasible point evaluated (never worse than the start).
    """
    method = Ipopt() if method is None else method
    if not isinstance(method, (Ipopt, Cma)):
        raise TypeError(f"method: expected a strategy, Ipopt(...) or Cma(...) (see strategy()), got {method!r}")
    method.check(problem)
    x0 = np.asarray(x0, float).ravel()
    if not problem.is_feasible(x0):
        raise InfeasibleBoundsError(
            f"the start point is not feasible (violates: {'; '.join(problem.violated_labels(x0)[:3]) or 'the bounds'}); "
            "project it first with project_into_feasible")
    stop = stop or StopRequest()
    if isinstance(progress, bool):
        progress = Progress(method.name, enabled=progress)
    tracker = Tracker(problem)
    costs0 = np.asarray(problem.costs(x0), float).ravel()
    value0 = tracker.record(x0, costs0)
    try:
        status, iterations = method.run(problem, x0, tracker, costs0, value0, time_limit_s=time_limit_s,
                                        progress=progress, stop=stop, target=target,
                                        stall=Stall(stall_iterations, stall_tol))
    except KeyboardInterrupt:  # a second Ctrl-C: abort at once, still with the best point so far
        stop.request("interrupted (Ctrl-C twice, aborted)")
        status, iterations = "aborted", -1
    except RuntimeError as exc:  # an exception inside a casadi callback arrives as RuntimeError
        if "KeyboardInterrupt" not in str(exc) and not stop.requested:
            raise
        stop.request("interrupted (Ctrl-C, aborted inside the solver)")
        status, iterations = "aborted", -1
    finally:
        progress.close()
    best_x = tracker.best_x if tracker.best_x is not None else x0
    best_costs = tracker.best_costs if tracker.best_costs is not None else costs0
    return OptimizationResult(
        method=method.name, x=best_x, value=problem.aggregate_value(best_costs), costs=best_costs, x0=x0, value0=value0,
        costs0=costs0, status=status, iterations=iterations, n_evaluations=tracker.n_evaluations,
        n_gradients=tracker.n_gradients, wall_time_s=time.perf_counter() - tracker.t0,
        interrupted=stop.requested and stop.reason.startswith("interrupted"), history=list(tracker.history))
