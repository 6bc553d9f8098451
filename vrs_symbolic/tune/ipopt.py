"""ipopt on a :class:`~vrs_symbolic.tune.problem.Problem`: exact gradients of the costs through casadi
callbacks, a Gauss-Newton or limited-memory Hessian, the worst case as an epigraph, and
optionally a multi-start design (:class:`Ipopt`, a strategy of :func:`vrs_symbolic.tune.core.minimize`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from vrs_symbolic.tune.design import start_design
from vrs_symbolic.tune.ipopt_callbacks import (CostHessianCallback, CostsCallback, Evaluations, IterationCallback,
                                               ObjectiveGradientCallback)
from vrs_symbolic.tune.problem import Problem
from vrs_symbolic.tune.progress import Stall

__all__ = ["BARRIERS", "HESSIANS", "Ipopt"]

BARRIERS = ("adaptive", "monotone")
HESSIANS = ("gauss-newton", "limited-memory")


def _minimize_ipopt(problem: Problem, x0, tracker, costs0, *, max_iter, tol, time_limit_s, progress, stop,
                    target, stall, hessian, barrier="adaptive", mu_init=0.1):
    if problem.costs_and_jacobian is None:
        raise ValueError("method 'ipopt' needs the exact derivatives of the costs (costs_and_jacobian or "
                         "costs_sensitivities)")
    gauss_newton = hessian == "gauss-newton" and problem.costs_sensitivities is not None
    n, m = problem.n, costs0.size
    ev = Evaluations(problem, tracker)
    keep = []  # the callbacks must outlive the solver
    cb = CostsCallback(ev, n, m)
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

    it_cb = IterationCallback(z.numel(), g.numel(), on_iteration)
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
        hcb = CostHessianCallback(ev, n, m)
        keep.append(hcb)
        if not epigraph:
            gcb = ObjectiveGradientCallback(ev, n)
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
        local_stall = Stall(stall.patience, stall.rel_tol)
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


@dataclass(frozen=True)
class Ipopt:
    """Interior point (ipopt) with exact gradients of the costs, a strategy of :func:`~vrs_symbolic.tune.core.minimize`.

    The gradients are the problem's (e.g. reverse-mode AD through the unrolled closed loop); the
    worst case is handled by the epigraph form ``min t s.t. t >= cost_i``. Takes symbolic
    constraints only.

    Parameters
    ----------
    max_iter : int
        ipopt iterations (per local run).
    tol : float
        ipopt convergence tolerance.
    hessian : {"gauss-newton", "limited-memory"}
        The problem's ``costs_sensitivities`` (when it has them) or L-BFGS.
    barrier : {"adaptive", "monotone"}
        ipopt's barrier-parameter strategy (``mu_strategy``); the objective is scaled to about
        1 at the start.
    mu_init : float
        ipopt's initial barrier parameter (default 0.1, ipopt's own). ``bench/bench_tune.py
        --sweep`` compares the strategies on the tuning problems: neither wins everywhere.
    n_starts, start_radius, n_local
        First evaluate the costs at a deterministic design of ``n_starts`` feasible points about
        ``x0`` (``vrs_symbolic.tune.design.start_design``, box ``x0 +- start_radius``), then
        run ipopt from the ``n_local`` best of the design points and ``x0`` (best first). For
        rugged objectives, where ipopt from ``x0`` alone settles in a poor local minimum. The
        design's evaluations count in the wall time, the evaluations and the history like any other.
    """

    name: ClassVar[str] = "ipopt"
    #: it needs the exact derivatives of the costs (the tuner builds the problem with them)
    gradients: ClassVar[bool] = True
    max_iter: int = 100
    tol: float = 1e-8
    hessian: str = "gauss-newton"
    barrier: str = "adaptive"
    mu_init: float = 0.1
    n_starts: int = 0
    start_radius: float = 0.5
    n_local: int = 1

    def __post_init__(self) -> None:
        if self.barrier not in BARRIERS:
            raise ValueError(f"barrier: expected one of {BARRIERS}, got {self.barrier!r}")
        if not (isinstance(self.mu_init, (int, float)) and math.isfinite(self.mu_init) and self.mu_init > 0):
            raise ValueError(f"mu_init: expected a positive number, got {self.mu_init!r}")

    def check(self, problem: Problem) -> None:
        """Raise when the problem is not one ipopt can take."""
        if problem.numeric_constraints is not None:
            raise ValueError("method: ipopt takes symbolic constraints only; this problem has numeric ones "
                             "(numeric_constraints), use method='cma'")

    def run(self, problem: Problem, x0, tracker, costs0, value0, *, time_limit_s, progress, stop, target,
            stall) -> tuple[str, int]:
        """Optimise from the feasible ``x0`` (already recorded in ``tracker``): ``(status, iterations)``."""
        kw = dict(max_iter=self.max_iter, tol=self.tol, time_limit_s=time_limit_s, progress=progress, stop=stop,
                  target=target, stall=stall, hessian=self.hessian, barrier=self.barrier, mu_init=self.mu_init)
        if self.n_starts > 0:
            return _minimize_ipopt_multistart(problem, x0, tracker, costs0, value0, n_starts=self.n_starts,
                                              start_radius=self.start_radius, n_local=self.n_local, **kw)
        return _minimize_ipopt(problem, x0, tracker, costs0, **kw)
