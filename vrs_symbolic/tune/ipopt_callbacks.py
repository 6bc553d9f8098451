"""The casadi callbacks through which ipopt sees a :class:`~vrs_symbolic.tune.problem.Problem`: the
costs, their Jacobian, the objective's gradient, the Gauss-Newton Hessian and the per-iteration
hook (progress, stop requests). One sensitivity sweep per iterate serves them all (:class:`Evaluations`).
"""

from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from vrs_symbolic.tune.problem import Problem
from vrs_symbolic.tune.progress import Tracker

__all__ = ["CostHessianCallback", "CostsCallback", "Evaluations", "IterationCallback", "ObjectiveGradientCallback"]


class Evaluations:
    """The problem's evaluations for ipopt, with the last sensitivities cached by point.

    ipopt asks for the gradient, the constraint Jacobian and the Hessian at the same iterate;
    one sensitivity sweep serves them all.
    """

    def __init__(self, problem: Problem, tracker: Tracker):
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


class CostsCallback(ca.Callback):
    """casadi view of the per-case costs, with their exact Jacobian."""

    def __init__(self, ev: Evaluations, n: int, m: int):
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
        self._jac = CostsJacobianCallback(name, self.ev, self.n, self.m)
        return self._jac


class CostsJacobianCallback(ca.Callback):
    def __init__(self, name, ev: Evaluations, n: int, m: int):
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


class ObjectiveGradientCallback(ca.Callback):
    """``(x) -> (mean cost, its gradient)`` from one sensitivity sweep (ipopt's ``grad_f``)."""

    def __init__(self, ev: Evaluations, n: int):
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


class CostHessianCallback(ca.Callback):
    """``(x, weights[m]) -> sum_i weights_i H_i(x)``: the costs' Gauss-Newton Hessians, weighted."""

    def __init__(self, ev: Evaluations, n: int, m: int):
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


class IterationCallback(ca.Callback):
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
