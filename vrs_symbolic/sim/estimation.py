"""The per-module estimator in the simulation loop: what the controllers read with ``estimator = "kalman"``.

:class:`ColumnEstimators` holds the Kalman filter state of every column of a simulation (the
modules of a run, or a campaign's trials x modules side by side) and steps them all with one
call of :func:`~vrs_symbolic.symbolic.estimator.estimator_step_function`, compiled once and
mapped over the columns (the same machine code per column, so a batched trial gives its single
run's numbers). The simulators call :meth:`ColumnEstimators.reading_error` where the sensor
error of a period is formed (:func:`vrs_symbolic.sim.modules.measurement_error`): the raw
reading X + error goes in, the error of the position the controllers then read comes out
(heading, speed and yaw rate stay as measured).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from vrs_symbolic.sim.compiled import FastFunction, prepare_recipe
from vrs_symbolic.symbolic.estimator import (ESTIMATOR_COVARIANCE, ESTIMATOR_GATE, ESTIMATOR_STATE, EstimatorParams,
                                             estimator_step_function)
from vrs_symbolic.symbolic.layouts import MEASUREMENT_NOISE, PLANT_STATE

__all__ = ["ColumnEstimators", "compiled_estimator_step", "column_estimators"]

#: Inputs of ``estimator_step`` that are one column shared by every module.
_SHARED = ("estimator", "dt")


@functools.lru_cache(maxsize=None)
def compiled_estimator_step(backend: str = "compiled") -> ca.Function:
    """``estimator_step`` on ``backend`` (compiled once)."""
    return prepare_recipe("estimator_step_function()", estimator_step_function, backend)  # the recipe of prebuild_loop_functions


@functools.lru_cache(maxsize=32)
def _mapped(columns: int, backend: str) -> ca.Function:
    step = compiled_estimator_step(backend)
    mapped = step.map(f"estimator_step_map{columns}", "serial", columns, [], [])
    names = [step.name_in(i) for i in range(step.n_in())]
    ins = [ca.MX.sym(name, step.size1_in(i), 1 if name in _SHARED else columns) for i, name in enumerate(names)]
    return ca.Function(f"estimator_columns_{columns}", ins, mapped(*ins), names,
                       [step.name_out(j) for j in range(step.n_out())])


class ColumnEstimators:
    """The Kalman filters of ``columns`` modules, stepped together once per control period.

    Parameters
    ----------
    params : EstimatorParams
        The filter's numbers (every column the same).
    columns : int
        Number of modules (a run's N, or T x N of a batch).
    dt : float
        Control period, s.
    backend : {"compiled", "vm"}
        As for the simulators.

    Attributes
    ----------
    state : (5, columns) ndarray
        ``ESTIMATOR_STATE`` of every column (zeros: not started; the first reading starts it).
    cov : (10, columns) ndarray
        ``ESTIMATOR_COVARIANCE`` of every column.
    gate : (2, columns) ndarray
        ``ESTIMATOR_GATE`` of the last step (accepted, d2).
    """

    def __init__(self, params: EstimatorParams, columns: int, *, dt: float, backend: str = "compiled"):
        if not isinstance(params, EstimatorParams):
            raise TypeError(f"params: expected an EstimatorParams, got {type(params).__name__}")
        if isinstance(columns, bool) or not isinstance(columns, (int, np.integer)) or columns < 1:
            raise ValueError(f"columns: expected an integer >= 1, got {columns!r}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt: expected a finite number > 0 (the control period, s), got {dt!r}")
        self.params, self.columns = params, int(columns)
        self._f = FastFunction(_mapped(self.columns, backend))
        self._f.set("estimator", params.to_vector())
        self._f.set("dt", float(dt))
        self.state = ESTIMATOR_STATE.zeros(self.columns)
        self.cov = ESTIMATOR_COVARIANCE.zeros(self.columns)
        self.gate = ESTIMATOR_GATE.zeros(self.columns)

    def step(self, reading: np.ndarray) -> np.ndarray:
        """One period of every filter on the ``(columns, 5)`` readings of X; the (2, columns) positions."""
        reading = np.asarray(reading, float)
        if reading.shape != (self.columns, PLANT_STATE.size):
            raise ValueError(f"reading: expected shape ({self.columns}, {PLANT_STATE.size}), got {reading.shape}")
        p = reading[:, PLANT_STATE.slice("p")].T
        th, v = reading[:, PLANT_STATE.index("th")], reading[:, PLANT_STATE.index("v")]
        out = self._f(self.state, self.cov, p, th, v)
        n = self.columns
        self.state = out[0].reshape((-1, n), order="F").copy()
        self.cov = out[1].reshape((-1, n), order="F").copy()
        self.gate = out[3].reshape((-1, n), order="F").copy()
        return out[2].reshape((-1, n), order="F").copy()

    def reading_error(self, error: np.ndarray, X: np.ndarray) -> np.ndarray:
        """The (columns, 5) error of what the controllers read with the estimator: ``error`` (the
        raw readings' error of the (5, columns) state ``X``) with the position error replaced by
        that of the filtered position."""
        truth = np.asarray(X, float).T
        p_hat = self.step(truth + error)
        out = np.array(error, float, copy=True)
        ix, iy = MEASUREMENT_NOISE.index("x"), MEASUREMENT_NOISE.index("y")
        out[:, ix] = p_hat[0] - truth[:, PLANT_STATE.index("x")]
        out[:, iy] = p_hat[1] - truth[:, PLANT_STATE.index("y")]
        return out


def column_estimators(estimator, columns: int, *, dt: float, backend: str = "compiled") -> ColumnEstimators | None:
    """The simulators' hook: the filters of ``columns`` modules for ``estimator`` (an
    :class:`EstimatorParams`), or None without one (the controllers read the raw readings)."""
    if estimator is None:
        return None
    return ColumnEstimators(estimator, columns, dt=dt, backend=backend)
