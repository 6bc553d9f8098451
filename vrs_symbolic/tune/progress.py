"""Book-keeping of a run of :func:`vrs_symbolic.tune.core.minimize`: the progress line, the best
feasible point so far (:class:`Tracker`), the stall test and the result.

Stopping (Ctrl-C, SIGTERM) is :mod:`vrs_symbolic.interrupts`, shared with the campaigns.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from vrs_symbolic.progress import ProgressBar, interactive
from vrs_symbolic.tune.problem import Problem

__all__ = ["OptimizationResult", "Progress", "Stall", "Tracker"]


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


class Stall:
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


class Tracker:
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
