"""The multi-start design of ipopt on rugged objectives: deterministic Halton points about the start."""

from __future__ import annotations

import numpy as np

from vrs_symbolic.tune.problem import Problem

__all__ = ["start_design"]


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
