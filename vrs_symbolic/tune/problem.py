"""The tuner's problem: ``min_x aggregate(costs(x))`` over a box with constraints ``g(x) >= 0``.

:class:`Problem` knows nothing about robots; :func:`project_into_feasible` finds a feasible
start. The solvers are in :mod:`vrs_symbolic.tune.ipopt` and :mod:`vrs_symbolic.tune.cma_es`,
the entry point is :func:`vrs_symbolic.tune.core.minimize`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import casadi as ca
import numpy as np

__all__ = ["AGGREGATES", "FEASIBILITY_TOL", "InfeasibleBoundsError", "Problem", "project_into_feasible"]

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
        :class:`~vrs_symbolic.tune.ipopt.Ipopt` needs it or ``costs_sensitivities``.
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
