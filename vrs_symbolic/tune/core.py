"""The generic core of the tuner: minimise costs over bounded parameters, ipopt or CMA-ES.

A :class:`Problem` is ``min_x aggregate(costs(x))`` subject to ``lower <= x <= upper`` and
``constraints(x) >= 0``, where ``costs`` returns one value per case (scenario and noise seed)
and ``aggregate`` is their mean or their maximum (worst case). Nothing here knows about
robots: the gain tuner (:mod:`vrs_symbolic.tune.tuner`) and the known-optimum tests build their
problems from casadi Functions and hand them to :func:`minimize`.

* ``method="ipopt"``: interior point with exact gradients of the costs (supplied by the
  problem, e.g. reverse-mode AD through the unrolled closed loop) and a limited-memory
  Hessian; the worst case is handled by the epigraph form ``min t s.t. t >= cost_i``.
  Optionally (``n_starts``) a deterministic Halton design about the start is evaluated first
  and ipopt runs from its best point(s); the design's time and evaluations count.
* ``method="cma"``: CMA-ES (the ``cma`` package) on the same aggregated objective, the box by
  ``cma``'s bound handling and the constraints by a penalty that ranks every infeasible point
  behind the (feasible) start.

Both keep the best *feasible* point of every evaluation, so an interrupted run (Ctrl-C, see
:class:`StopRequest`) or a time limit still returns the best result so far.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.interrupts import StopRequest, interrupt_to_stop

__all__ = [
    "METHODS",
    "AGGREGATES",
    "InfeasibleBoundsError",
    "Problem",
    "OptimizationResult",
    "StopRequest",
    "Progress",
    "interrupt_to_stop",
    "project_into_feasible",
    "minimize",
]

METHODS = ("ipopt", "cma")
BARRIERS = ("adaptive", "monotone")
AGGREGATES = ("mean", "max")
FEASIBILITY_TOL = 1e-9  # a constraint value >= -FEASIBILITY_TOL counts as satisfied


class InfeasibleBoundsError(ValueError):
    """No point within the bounds satisfies the constraints (raised before optimising)."""


# --------------------------------------------------------------------------------------------
# the problem
# --------------------------------------------------------------------------------------------


@dataclass
class Problem:
    """``min_x aggregate(costs(x))`` over ``lower <= x <= upper`` with ``constraints(x) >= 0``.

    Parameters
    ----------
    names : sequence of str
        One name per decision variable (progress line, messages).
    lower, upper : array-like
        Finite box bounds, ``lower < upper``.
    costs : callable
        ``costs(x) -> (m,)`` array, one cost per case. May return non-finite values where
        the model breaks down; such points are never "best" and ipopt backtracks from them.
    costs_and_jacobian : callable, optional
        ``costs_and_jacobian(x) -> ((m,), (m, n))``: the costs and their exact Jacobian.
        ``method="ipopt"`` needs it or ``costs_sensitivities``.
    costs_sensitivities : callable, optional
        ``costs_sensitivities(x) -> ((m,), (m, n), (m, n, n))``: costs, exact Jacobian and a
        positive semi-definite Hessian approximation of each cost (Gauss-Newton for costs
        that are sums of squared residuals). With it ipopt runs with this Hessian instead of
        a limited-memory quasi-Newton one.
    constraints : casadi.Function, optional
        ``g(x[n]) -> [ng]``, feasible iff every entry is >= 0. Evaluated symbolically by
        ipopt (exact Jacobian) and numerically elsewhere.
    constraint_labels : sequence of str, optional
        One label per constraint entry, for messages.
    aggregate : {"mean", "max"}
        How the per-case costs combine into the objective.
    display : callable, optional
        ``display(x) -> {name: value}`` shown on the progress line (e.g. gains from log gains).
    case_labels : sequence of str, optional
        One label per case.
    costs_many : callable, optional
        The costs at many points at once (rows of an (m, n) array), e.g. on an executor.
    numeric_constraints : callable, optional
        ``h(x) -> (nh,)``, feasible iff every entry is >= 0, evaluated numerically only (a
        search per point, such as the uncertainty check of the robust tuner). CMA-ES only.
    numeric_constraint_labels : sequence of str, optional
        One label per entry of ``h``.
    """

    names: Sequence[str]
    lower: np.ndarray
    upper: np.ndarray
    costs: Callable[[np.ndarray], np.ndarray]
    costs_and_jacobian: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    costs_sensitivities: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
    constraints: ca.Function | None = None
    constraint_labels: Sequence[str] | None = None
    aggregate: str = "mean"
    display: Callable[[np.ndarray], dict[str, float]] | None = None
    case_labels: Sequence[str] | None = None
    # the costs at many points at once (rows of an (m, n) array), e.g. on an executor; the
    # multi-start design uses it. None: one point after the other with ``costs``.
    costs_many: Callable[[np.ndarray], Sequence[np.ndarray]] | None = None
    # constraints evaluated numerically only, ``h(x) -> (nh,)``, feasible iff every entry >= 0 (e.g. the
    # uncertainty check of the robust tuner, a search per point); CMA-ES only: ipopt needs g symbolic
    numeric_constraints: Callable[[np.ndarray], np.ndarray] | None = None
    numeric_constraint_labels: Sequence[str] | None = None

    def __post_init__(self) -> None:
        self.names = tuple(self.names)
        self.lower = np.asarray(self.lower, float).ravel()
        self.upper = np.asarray(self.upper, float).ravel()
        n = len(self.names)
        if n == 0:
            raise ValueError("problem: no decision variables")
        if self.lower.size != n or self.upper.size != n:
            raise ValueError(f"problem: expected {n} lower and upper bounds, got {self.lower.size} and {self.upper.size}")
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            raise ValueError("problem: bounds must be finite")
        bad = [nm for nm, lo, hi in zip(self.names, self.lower, self.upper) if not lo < hi]
        if bad:
            raise ValueError(f"problem: lower bound must be below the upper bound for {bad}")
        if self.aggregate not in AGGREGATES:
            raise ValueError(f"aggregate: expected one of {AGGREGATES}, got {self.aggregate!r}")
        if self.constraints is not None:
            if self.constraints.n_in() != 1 or self.constraints.nnz_in(0) != n:
                raise ValueError(f"problem: constraints must be a Function of one input of size {n}")
            if self.constraint_labels is None:
                self.constraint_labels = [f"g[{i}]" for i in range(self.constraints.nnz_out(0))]
        if self.costs_and_jacobian is None and self.costs_sensitivities is not None:
            sens = self.costs_sensitivities
            self.costs_and_jacobian = lambda x: sens(x)[:2]

    @property
    def n(self) -> int:
        return len(self.names)

    @classmethod
    def from_casadi(cls, costs: ca.Function, names, lower, upper, *, residuals: ca.Function | None = None,
                    **kwargs) -> "Problem":
        """Problem whose costs are a casadi Function ``costs(x[n]) -> c[m]`` (derivatives by AD).

        With ``residuals(x) -> r[m x R]`` such that ``c_i = sum_j r_ij^2``, the Gauss-Newton
        Hessians ``2 J_i^T J_i`` are supplied too (ipopt then uses them).
        """
        x = ca.MX.sym("x", costs.nnz_in(0))
        c = costs(x)
        both = ca.Function("costs_and_jacobian", [x], [c, ca.jacobian(c, x)])
        n = costs.nnz_in(0)

        def f(xv):
            return np.asarray(costs(xv), float).ravel()

        def fj(xv):
            cv, jv = both(xv)
            return np.asarray(cv, float).ravel(), np.asarray(jv, float).reshape(cv.numel(), -1)

        sens = None
        if residuals is not None:
            r = residuals(x)
            rows = [ca.jacobian(r[i, :].T, x) for i in range(r.shape[0])]
            gn = ca.Function("gauss_newton", [x], [ca.vertcat(*[2 * ca.mtimes(J.T, J) for J in rows])])

            def sens(xv):
                cv, jv = fj(xv)
                H = np.asarray(gn(xv), float).reshape(cv.size, n, n)
                return cv, jv, H

        return cls(names=names, lower=lower, upper=upper, costs=f, costs_and_jacobian=None if sens else fj,
                   costs_sensitivities=sens, **kwargs)

    def aggregate_value(self, costs: np.ndarray) -> float:
        costs = np.asarray(costs, float)
        if costs.size == 0 or not np.all(np.isfinite(costs)):
            return math.inf
        return float(np.mean(costs) if self.aggregate == "mean" else np.max(costs))

    def constraint_values(self, x) -> np.ndarray:
        """Numeric ``g(x)`` (empty without constraints)."""
        g = (np.zeros(0) if self.constraints is None
             else np.asarray(self.constraints(np.asarray(x, float)), float).ravel())
        if self.numeric_constraints is not None:
            g = np.concatenate([g, np.asarray(self.numeric_constraints(np.asarray(x, float)), float).ravel()])
        return g

    def violation(self, x) -> float:
        """Sum of the constraint violations plus the bound violations (0 when feasible)."""
        x = np.asarray(x, float)
        g = self.constraint_values(x)
        v = float(np.sum(np.maximum(0.0, -g[np.isfinite(g)]))) + (math.inf if not np.all(np.isfinite(g)) else 0.0)
        v += float(np.sum(np.maximum(0.0, self.lower - x)) + np.sum(np.maximum(0.0, x - self.upper)))
        return v

    def is_feasible(self, x) -> bool:
        x = np.asarray(x, float)
        g = self.constraint_values(x)
        return bool(np.all(np.isfinite(g)) and np.all(g >= -FEASIBILITY_TOL)
                    and np.all(x >= self.lower - 1e-12) and np.all(x <= self.upper + 1e-12))

    def violated_labels(self, x) -> list[str]:
        g = self.constraint_values(x)
        labels = list(self.constraint_labels or []) + list(self.numeric_constraint_labels or [])
        return [lab for lab, gi in zip(labels, g) if not gi >= -FEASIBILITY_TOL]

    def show(self, x) -> dict[str, float]:
        x = np.asarray(x, float)
        return self.display(x) if self.display is not None else dict(zip(self.names, x.tolist()))


# --------------------------------------------------------------------------------------------
# progress (stopping: vrs_symbolic.interrupts, shared with the campaigns)
# --------------------------------------------------------------------------------------------


class Progress:
    """Progress of an optimisation on stderr: method, iteration, objective, best, the variables.

    On an interactive terminal (:func:`vrs_symbolic.progress.interactive`) a tqdm bar counts the
    iterations (out of ``total`` when known) with the objective after it; otherwise one line is
    printed every ``every`` updates so logs stay short.

    Parameters
    ----------
    method : str
        Label of the lines (``"ipopt"``, ``"cma"``).
    enabled : bool, default True
        Report at all.
    stream : file-like, optional
        Default ``sys.stderr``.
    every : int, default 10
        Without a terminal, print every ``every``-th update.
    total : int, optional
        Expected number of updates (the bar's end); unknown by default.
    """

    def __init__(self, method: str, *, enabled: bool = True, stream=None, every: int = 10, total: int | None = None):
        from vrs_symbolic.progress import ProgressBar, interactive

        self.method = method
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(enabled) and interactive(self.stream)
        self.every = max(1, int(every))
        self.count = 0
        self.t0 = time.perf_counter()
        self._bar = ProgressBar(total, f"[{method}]", stream=self.stream, unit="it", enabled=True) if self.tty else None

    def update(self, iteration: int, value: float, best: float, shown: dict[str, float], extra: str = "") -> None:
        """Report one iteration.

        Parameters
        ----------
        iteration : int
            Iteration number.
        value, best : float
            Objective at this iteration, and the best so far.
        shown : dict of str to float
            Variables to show (gain values).
        extra : str, optional
            More text at the end of the line.
        """
        if not self.enabled:
            return
        self.count += 1
        gains = " ".join(f"{k}={v:.4g}" for k, v in shown.items())
        if self._bar is not None:
            self._bar.update(1, postfix=f"J={value:.6g} best={best:.6g} {gains}{('  ' + extra) if extra else ''}")
            return
        if self.count % self.every != 1 and self.every > 1:
            return
        line = (f"[{self.method}] it {iteration:4d}  J={value:.6g}  best={best:.6g}  {gains}"
                f"  {time.perf_counter() - self.t0:6.1f} s{('  ' + extra) if extra else ''}")
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar (terminal) or nothing (plain lines)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


# --------------------------------------------------------------------------------------------
# result and book-keeping
# --------------------------------------------------------------------------------------------


@dataclass
class OptimizationResult:
    """Outcome of :func:`minimize` (everything in the problem's decision variables ``x``)."""

    method: str
    x: np.ndarray  # best feasible point evaluated
    value: float  # aggregated objective at x
    costs: np.ndarray  # per-case costs at x
    x0: np.ndarray
    value0: float
    costs0: np.ndarray
    status: str
    iterations: int
    n_evaluations: int
    n_gradients: int
    wall_time_s: float
    interrupted: bool = False
    history: list[tuple[float, int, float]] = field(default_factory=list)  # (time s, evaluations, best value)

    def time_to_reach(self, target: float) -> float | None:
        """Wall time at which the best value first reached ``target`` (None: never)."""
        for t, _, best in self.history:
            if best <= target:
                return t
        return None

    def evaluations_to_reach(self, target: float) -> int | None:
        for _, n, best in self.history:
            if best <= target:
                return n
        return None


class _Stall:
    """Stops a run whose best value has not improved by ``rel_tol`` (relative) in ``patience`` iterations."""

    def __init__(self, patience: int | None, rel_tol: float):
        self.patience, self.rel_tol = patience, rel_tol
        self.reference = math.inf
        self.since = 0

    def stalled(self, best: float) -> bool:
        if self.patience is None:
            return False
        if best < self.reference - self.rel_tol * abs(self.reference) or not math.isfinite(self.reference):
            self.reference, self.since = best, 0
            return False
        self.since += 1
        return self.since >= self.patience


class _Tracker:
    """Counts evaluations and keeps the best feasible point seen (any evaluation, not only iterates)."""

    def __init__(self, problem: Problem):
        self.problem = problem
        self.t0 = time.perf_counter()
        self.n_evaluations = 0
        self.n_gradients = 0
        self.best_x: np.ndarray | None = None
        self.best_value = math.inf
        self.best_costs: np.ndarray | None = None
        self.history: list[tuple[float, int, float]] = []
        self.last_value = math.inf

    def record(self, x: np.ndarray, costs: np.ndarray) -> float:
        self.n_evaluations += 1
        value = self.problem.aggregate_value(costs)
        self.last_value = value
        if value < self.best_value and self.problem.is_feasible(x):
            self.best_value, self.best_x, self.best_costs = value, np.array(x, float), np.array(costs, float)
            self.history.append((time.perf_counter() - self.t0, self.n_evaluations, value))
        return value


# --------------------------------------------------------------------------------------------
# feasibility
# --------------------------------------------------------------------------------------------


def _small_nlp_solver(problem: Problem, x, f):
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 500,
            "ipopt.tol": 1e-10, "error_on_fail": False}
    g = problem.constraints(x) if problem.constraints is not None else ca.MX(0, 1)
    return ca.nlpsol("feasibility", "ipopt", {"x": x, "f": f, "g": g}, opts)


def project_into_feasible(problem: Problem, x0, *, margin: Sequence[float] | float = 0.0,
                          n_random_starts: int = 16, seed: int = 0) -> np.ndarray:
    """The feasible point nearest to ``x0`` (Euclidean in ``x``), with ``g(x) >= margin``.

    ``x0`` outside the bounds is clipped first. When no start converges to a feasible point,
    the smallest total violation found over several starts (centre, corners, random) decides:
    raises :class:`InfeasibleBoundsError` naming the conditions that fail there.

    Returns
    -------
    numpy.ndarray
        A point inside the bounds that satisfies ``g(x) >= margin`` (within ipopt's tolerance).
    """
    x0 = np.clip(np.asarray(x0, float).ravel(), problem.lower, problem.upper)
    if problem.constraints is None:
        return x0
    ng = problem.constraints.nnz_out(0)
    margin = np.broadcast_to(np.asarray(margin, float), (ng,)).copy()

    def feasible_with_margin(x):
        g = problem.constraint_values(x)
        return bool(np.all(np.isfinite(g)) and np.all(g >= margin - 1e-8) and problem.is_feasible(x))

    if feasible_with_margin(x0):
        return x0
    x = ca.MX.sym("x", problem.n)
    scale = problem.upper - problem.lower
    solver = _small_nlp_solver(problem, x, ca.sumsqr((x - x0) / scale))
    rng = np.random.default_rng(seed)
    starts = [x0, 0.5 * (problem.lower + problem.upper)]
    if problem.n <= 4:
        import itertools

        for corner in itertools.product(*zip(problem.lower, problem.upper)):
            starts.append(0.9 * np.array(corner) + 0.1 * starts[1])
    starts += [problem.lower + scale * rng.random(problem.n) for _ in range(n_random_starts)]
    best = None
    for start in starts:
        sol = solver(x0=start, lbx=problem.lower, ubx=problem.upper, lbg=margin, ubg=np.inf)
        xs = np.clip(np.asarray(sol["x"], float).ravel(), problem.lower, problem.upper)
        if feasible_with_margin(xs):
            d = float(np.sum(((xs - x0) / scale) ** 2))
            if best is None or d < best[0]:
                best = (d, xs)
            if start is x0:  # the local projection from x0 itself is the answer we want
                break
    if best is not None:
        return best[1]
    # nothing feasible: find the least violating point for the message
    hinge = ca.sumsqr(ca.fmin(0, problem.constraints(x) - margin))
    solver_v = ca.nlpsol("least_violation", "ipopt", {"x": x, "f": hinge},
                         {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "error_on_fail": False})
    least = None
    for start in starts:
        sol = solver_v(x0=start, lbx=problem.lower, ubx=problem.upper)
        xs = np.clip(np.asarray(sol["x"], float).ravel(), problem.lower, problem.upper)
        v = float(np.sum(np.maximum(0.0, margin - problem.constraint_values(xs))))
        if least is None or v < least[0]:
            least = (v, xs)
    v, xs = least
    labels = [lab for lab, gi, mi in zip(problem.constraint_labels, problem.constraint_values(xs), margin) if gi < mi - 1e-8]
    shown = ", ".join(f"{k}={val:.4g}" for k, val in problem.show(xs).items())
    raise InfeasibleBoundsError(
        f"the bounds exclude every stable point: no point within the bounds satisfies the constraints; "
        f"closest point found ({shown}) still violates {len(labels)} condition(s), e.g. "
        f"{'; '.join(labels[:2])}")


# --------------------------------------------------------------------------------------------
# ipopt
# --------------------------------------------------------------------------------------------


class _Evaluations:
    """The problem's evaluations for ipopt, with the last sensitivities cached by point.

    ipopt asks for the gradient, the constraint Jacobian and the Hessian at the same iterate;
    one sensitivity sweep serves them all.
    """

    def __init__(self, problem: Problem, tracker: "_Tracker"):
        self.problem, self.tracker = problem, tracker
        self._key = None
        self._value = None

    def costs(self, x: np.ndarray) -> np.ndarray:
        if self._key == x.tobytes():
            return self._value[0]
        costs = np.asarray(self.problem.costs(x), float).ravel()
        self.tracker.record(x, costs)
        return costs

    def sensitivities(self, x: np.ndarray):
        if self._key != x.tobytes():
            if self.problem.costs_sensitivities is not None:
                c, J, H = self.problem.costs_sensitivities(x)
            else:
                c, J = self.problem.costs_and_jacobian(x)
                H = None
            c = np.asarray(c, float).ravel()
            J = np.asarray(J, float).reshape(c.size, self.problem.n)
            H = None if H is None else np.asarray(H, float).reshape(c.size, self.problem.n, self.problem.n)
            self.tracker.n_gradients += 1
            self.tracker.record(x, c)
            self._key, self._value = x.tobytes(), (c, J, H)
        return self._value


class _CostsCallback(ca.Callback):
    """casadi view of the per-case costs, with their exact Jacobian."""

    def __init__(self, ev: _Evaluations, n: int, m: int):
        ca.Callback.__init__(self)
        self.ev, self.n, self.m = ev, n, m
        self._jac = None
        self.construct("tuning_costs", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m)

    def eval(self, arg):
        return [ca.DM(self.ev.costs(np.asarray(arg[0], float).ravel()))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _CostsJacobianCallback(name, self.ev, self.n, self.m)
        return self._jac


class _CostsJacobianCallback(ca.Callback):
    def __init__(self, name, ev: _Evaluations, n: int, m: int):
        ca.Callback.__init__(self)
        self.ev, self.n, self.m = ev, n, m
        self.construct(name, {})

    def get_n_in(self):
        return 2  # x and the nominal output

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n) if i == 0 else ca.Sparsity.dense(self.m)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, self.n)

    def eval(self, arg):
        return [ca.DM(self.ev.sensitivities(np.asarray(arg[0], float).ravel())[1])]


class _ObjectiveGradientCallback(ca.Callback):
    """``(x) -> (mean cost, its gradient)`` from one sensitivity sweep (ipopt's ``grad_f``)."""

    def __init__(self, ev: _Evaluations, n: int):
        ca.Callback.__init__(self)
        self.ev, self.n = ev, n
        self.construct("tuning_objective_gradient", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1) if i == 0 else ca.Sparsity.dense(self.n)

    def eval(self, arg):
        c, J, _ = self.ev.sensitivities(np.asarray(arg[0], float).ravel())
        return [ca.DM(np.mean(c)), ca.DM(J.mean(axis=0))]


class _CostHessianCallback(ca.Callback):
    """``(x, weights[m]) -> sum_i weights_i H_i(x)``: the costs' Gauss-Newton Hessians, weighted."""

    def __init__(self, ev: _Evaluations, n: int, m: int):
        ca.Callback.__init__(self)
        self.ev, self.n, self.m = ev, n, m
        self.construct("tuning_cost_hessian", {"enable_fd": False})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n) if i == 0 else ca.Sparsity.dense(self.m)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n, self.n)

    def eval(self, arg):
        _, _, H = self.ev.sensitivities(np.asarray(arg[0], float).ravel())
        weights = np.asarray(arg[1], float).ravel()
        return [ca.DM(np.tensordot(weights, H, axes=1))]


class _IterationCallback(ca.Callback):
    """ipopt's per-iteration hook: progress line, stop request (returning 1 stops ipopt)."""

    def __init__(self, nx: int, ng: int, on_iteration: Callable[[np.ndarray, float], int]):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.on_iteration = nx, ng, on_iteration
        self.construct("tuning_iteration", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        return [self.on_iteration(np.asarray(arg[0], float).ravel(), float(arg[1]))]


def _minimize_ipopt(problem: Problem, x0, tracker, costs0, *, max_iter, tol, time_limit_s, progress, stop,
                    target, stall, hessian, barrier="adaptive", mu_init=0.1):
    if problem.costs_and_jacobian is None:
        raise ValueError("method 'ipopt' needs the exact derivatives of the costs (costs_and_jacobian or "
                         "costs_sensitivities)")
    gauss_newton = hessian == "gauss-newton" and problem.costs_sensitivities is not None
    n, m = problem.n, costs0.size
    ev = _Evaluations(problem, tracker)
    keep = []  # the callbacks must outlive the solver
    cb = _CostsCallback(ev, n, m)
    keep.append(cb)
    x = ca.MX.sym("x", n)
    c = cb(x)
    g_parts, lbg = [], []
    epigraph = problem.aggregate == "max"
    if not epigraph:
        z, z0, lbz, ubz, f = x, x0, problem.lower, problem.upper, ca.sum1(c) / m
    else:  # worst case as an epigraph: min t s.t. t - cost_i >= 0
        t = ca.MX.sym("t")
        z, f = ca.vertcat(x, t), t
        z0 = np.append(x0, np.max(costs0) + 1e-12 * abs(np.max(costs0)))
        lbz, ubz = np.append(problem.lower, -np.inf), np.append(problem.upper, np.inf)
        g_parts.append(t - c)
        lbg.append(np.zeros(m))
    if problem.constraints is not None:
        g_parts.append(problem.constraints(x))
        lbg.append(np.zeros(problem.constraints.nnz_out(0)))
    g = ca.vertcat(*g_parts) if g_parts else ca.MX(0, 1)
    lbg = np.concatenate(lbg) if lbg else np.zeros(0)
    state = {"iteration": 0}

    def on_iteration(zk, fk):
        state["iteration"] += 1
        xk = zk[:n]
        progress.update(state["iteration"], tracker.last_value if epigraph else fk, tracker.best_value, problem.show(xk))
        if stop.requested:
            return 1
        if target is not None and tracker.best_value <= target:
            state["why"] = "target reached"
            return 1
        if stall.stalled(tracker.best_value):
            state["why"] = f"no relative improvement > {stall.rel_tol:g} in {stall.patience} iterations"
            return 1
        return 0

    it_cb = _IterationCallback(z.numel(), g.numel(), on_iteration)
    keep.append(it_cb)
    scale = abs(float(np.mean(costs0) if not epigraph else np.max(costs0)))
    opts = {
        "ipopt.max_iter": int(max_iter),
        "ipopt.tol": tol,
        "ipopt.acceptable_tol": max(tol * 100, 1e-6),
        "ipopt.acceptable_iter": 8,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.mu_strategy": barrier,
        "ipopt.mu_init": float(mu_init),
        "print_time": False,
        "error_on_fail": False,
        "iteration_callback": it_cb,
        # the start is strictly feasible; keep the iterates there (bounds are never relaxed)
        "ipopt.bound_relax_factor": 0.0,
        "ipopt.honor_original_bounds": "yes",
        # costs of order 1e-3 would be swamped by the log-barrier terms (mu starts at 0.1):
        # scale the objective to about 1 at the start
        "ipopt.obj_scaling_factor": 1.0 / max(scale, 1e-12) if math.isfinite(scale) and scale > 0 else 1.0,
    }
    if gauss_newton:
        p = ca.MX.sym("p", 0)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        hcb = _CostHessianCallback(ev, n, m)
        keep.append(hcb)
        if not epigraph:
            gcb = _ObjectiveGradientCallback(ev, n)
            keep.append(gcb)
            f_val, grad = gcb(z)
            opts["grad_f"] = ca.Function("nlp_grad_f", [z, p], [f_val, grad], ["x", "p"], ["f", "grad:f:x"])
            H_x = lam_f * hcb(x, ca.DM.ones(m) / m)
            lam_stab = lam_g
        else:  # L = lam_f t + sum_i lam_i (t - c_i) + ...: the costs enter with -lam_i
            H_x = hcb(x, -lam_g[:m])
            lam_stab = lam_g[m:]
        if problem.constraints is not None:
            H_x = H_x + ca.hessian(ca.dot(lam_stab, problem.constraints(x)), x)[0]
        H = H_x if not epigraph else ca.diagcat(H_x, ca.MX(1, 1))
        opts["hess_lag"] = ca.Function("nlp_hess_l", [z, p, lam_f, lam_g], [ca.triu(H)],
                                       ["x", "p", "lam:f", "lam:g"], ["triu:hess:gamma:x:x"])
    else:
        opts["ipopt.hessian_approximation"] = "limited-memory"
    if time_limit_s is not None:
        opts["ipopt.max_wall_time"] = float(max(time_limit_s, 1e-3))
    solver = ca.nlpsol("tune_ipopt", "ipopt", {"x": z, "f": f, "g": g}, opts)
    sol = solver(x0=z0, lbx=lbz, ubx=ubz, lbg=lbg, ubg=np.inf)
    stats = solver.stats()
    # the solver's final point is also a candidate (normally the best one)
    xf = np.clip(np.asarray(sol["x"], float).ravel()[:n], problem.lower, problem.upper)
    ev.costs(xf)
    status = str(stats.get("return_status", "unknown"))
    if stop.requested:
        status = f"{status} ({stop.reason})"
    elif "why" in state:
        status = f"{status} ({state['why']})"
    del keep
    return status, int(stats.get("iter_count", state["iteration"]))


def _minimize_ipopt_multistart(problem: Problem, x0, tracker, costs0, value0, *, n_starts, start_radius, n_local,
                               max_iter, tol, time_limit_s, progress, stop, target, stall, hessian, barrier, mu_init):
    """Design evaluations, then ipopt from the best design points (see :func:`minimize`)."""
    design = start_design(problem, x0, n_starts, start_radius)
    scored = [(value0, -1, np.asarray(x0, float), costs0)]
    # with costs_many the design is evaluated at once (on an executor); it is recorded in the
    # same order, with the same early stop at the target, as one point after the other
    many = None if problem.costs_many is None or len(design) == 0 else list(problem.costs_many(np.asarray(design)))
    for i, p in enumerate(design):
        if stop.requested or (time_limit_s is not None and time.perf_counter() - tracker.t0 > time_limit_s):
            break
        c = np.asarray(problem.costs(p) if many is None else many[i], float).ravel()
        v = tracker.record(p, c)
        scored.append((v if math.isfinite(v) else math.inf, i, p, c))
        progress.update(0, v, tracker.best_value, problem.show(p), extra=f"design {i + 1}/{len(design)}")
        if target is not None and tracker.best_value <= target:
            return "target reached (multi-start design)", 0
    scored.sort(key=lambda item: (item[0], item[1]))
    chosen = scored[:max(int(n_local), 1)]  # x0 competes with the design points
    statuses, iterations = [], 0
    for v, i, p, c in chosen:
        if stop.requested or (target is not None and tracker.best_value <= target):
            break
        remaining = None if time_limit_s is None else time_limit_s - (time.perf_counter() - tracker.t0)
        if remaining is not None and remaining <= 0:
            statuses.append("time limit")
            break
        if not math.isfinite(v):
            continue
        local_stall = _Stall(stall.patience, stall.rel_tol)
        st, it = _minimize_ipopt(problem, p, tracker, c, max_iter=max_iter, tol=tol, time_limit_s=remaining,
                                 progress=progress, stop=stop, target=target, stall=local_stall, hessian=hessian,
                                 barrier=barrier, mu_init=mu_init)
        statuses.append(f"{'start' if i < 0 else f'design point {i + 1}'}: {st}")
        iterations += it
    return (f"multi-start ({len(design)} design points, {len(statuses)} local run(s)): " + "; ".join(statuses),
            iterations)


# --------------------------------------------------------------------------------------------
# CMA-ES
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# multi-start design (ipopt on rugged objectives)
# --------------------------------------------------------------------------------------------


def _halton(n_points: int, dim: int) -> np.ndarray:
    """The first ``n_points`` of the Halton sequence in [0, 1)^dim (deterministic)."""
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53]
    if dim > len(primes):
        raise ValueError(f"multi-start design: at most {len(primes)} variables, got {dim}")
    out = np.zeros((n_points, dim))
    for j in range(dim):
        b = primes[j]
        for i in range(n_points):
            f, r, k = 1.0, 0.0, i + 1
            while k > 0:
                f /= b
                r += f * (k % b)
                k //= b
            out[i, j] = r
    return out


def start_design(problem: Problem, x0, n_points: int, radius: float) -> np.ndarray:
    """A deterministic design of ``n_points`` feasible points about ``x0`` (Halton points in the box
    ``x0 +- radius`` clipped to the bounds; infeasible ones are dropped, so possibly fewer)."""
    x0 = np.asarray(x0, float).ravel()
    if n_points <= 0:
        return np.zeros((0, problem.n))
    u = _halton(int(n_points), problem.n)
    pts = np.clip(x0 + radius * (2 * u - 1), problem.lower, problem.upper)
    return np.array([p for p in pts if problem.is_feasible(p)]).reshape(-1, problem.n)


# --------------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------------


def minimize(problem: Problem, x0, *, method: str = "ipopt", max_iter: int = 100, tol: float = 1e-8,
             time_limit_s: float | None = None, progress: Progress | bool = False, stop: StopRequest | None = None,
             target: float | None = None, sigma0: float = 0.3, popsize: int | None = None,
             max_evaluations: int | None = None, seed: int = 0, stall_iterations: int | None = None,
             stall_tol: float = 1e-4, hessian: str = "gauss-newton", n_starts: int = 0,
             start_radius: float = 0.5, n_local: int = 1, barrier: str = "adaptive",
             mu_init: float = 0.1) -> OptimizationResult:
    """Minimise ``problem`` from the feasible start ``x0``.

    Parameters
    ----------
    problem : Problem
    x0 : array-like
        Start; must be feasible (use :func:`project_into_feasible`).
    method : {"ipopt", "cma"}
    max_iter : int
        ipopt iterations, or CMA-ES generations.
    tol : float
        ipopt convergence tolerance; CMA-ES ``tolfun``.
    time_limit_s : float, optional
        Wall-time limit of the optimisation (the best point so far is returned).
    progress : Progress or bool
        Progress line on stderr (True: a default one).
    stop : StopRequest, optional
        Polled between iterations (Ctrl-C with :func:`interrupt_to_stop`).
    target : float, optional
        Stop as soon as the best objective is <= target (benchmarks "time to a value").
    sigma0, popsize, max_evaluations, seed
        CMA-ES initial step (in the units of x), population, evaluation budget, seed.
    hessian : {"gauss-newton", "limited-memory"}
        ipopt's Hessian: the problem's ``costs_sensitivities`` (when it has them) or L-BFGS.
    stall_iterations, stall_tol
        Stop when the best value has not improved by ``stall_tol`` (relative) for
        ``stall_iterations`` iterations (None: never). Rough objectives (long closed-loop
        horizons) keep ipopt's line search busy long after the useful progress.
    n_starts, start_radius, n_local
        ipopt only: first evaluate the costs at a deterministic design of ``n_starts`` feasible
        points about ``x0`` (:func:`start_design`, box ``x0 +- start_radius``), then run ipopt
        from the ``n_local`` best of the design points and ``x0`` (best first). For rugged
        objectives, where ipopt from ``x0`` alone settles in a poor local minimum. The design's
        evaluations count in the wall time, the evaluations and the history like any other.
    barrier : {"adaptive", "monotone"}
        ipopt's barrier-parameter strategy (``mu_strategy``); the objective is scaled to about
        1 at the start.
    mu_init : float
        ipopt's initial barrier parameter (default 0.1, ipopt's own). ``bench/bench_tune.py
        --sweep`` compares the strategies on the tuning problems: neither wins everywhere.

    Returns
    -------
    OptimizationResult
        The best feasible point evaluated (never worse than the start).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    if barrier not in BARRIERS:
        raise ValueError(f"barrier: expected one of {BARRIERS}, got {barrier!r}")
    if not (isinstance(mu_init, (int, float)) and math.isfinite(mu_init) and mu_init > 0):
        raise ValueError(f"mu_init: expected a positive number, got {mu_init!r}")
    if method == "ipopt" and problem.numeric_constraints is not None:
        raise ValueError("method: ipopt takes symbolic constraints only; this problem has numeric ones "
                         "(numeric_constraints), use method='cma'")
    x0 = np.asarray(x0, float).ravel()
    if not problem.is_feasible(x0):
        raise InfeasibleBoundsError(
            f"the start point is not feasible (violates: {'; '.join(problem.violated_labels(x0)[:3]) or 'the bounds'}); "
            "project it first with project_into_feasible")
    stop = stop or StopRequest()
    if isinstance(progress, bool):
        progress = Progress(method, enabled=progress)
    tracker = _Tracker(problem)
    costs0 = np.asarray(problem.costs(x0), float).ravel()
    value0 = tracker.record(x0, costs0)
    kw = dict(max_iter=max_iter, tol=tol, time_limit_s=time_limit_s, progress=progress, stop=stop, target=target,
              stall=_Stall(stall_iterations, stall_tol))
    try:
        if method == "ipopt" and n_starts > 0:
            status, iterations = _minimize_ipopt_multistart(problem, x0, tracker, costs0, value0, hessian=hessian,
                                                            n_starts=n_starts, start_radius=start_radius,
                                                            n_local=n_local, barrier=barrier, mu_init=mu_init, **kw)
        elif method == "ipopt":
            status, iterations = _minimize_ipopt(problem, x0, tracker, costs0, hessian=hessian, barrier=barrier,
                                                 mu_init=mu_init, **kw)
        else:
            status, iterations = _minimize_cma(problem, x0, tracker, value0, sigma0=sigma0, popsize=popsize,
                                               max_evaluations=max_evaluations, seed=seed, **kw)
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
        method=method, x=best_x, value=problem.aggregate_value(best_costs), costs=best_costs, x0=x0, value0=value0,
        costs0=costs0, status=status, iterations=iterations, n_evaluations=tracker.n_evaluations,
        n_gradients=tracker.n_gradients, wall_time_s=time.perf_counter() - tracker.t0,
        interrupted=stop.requested and stop.reason.startswith("interrupted"), history=list(tracker.history))
