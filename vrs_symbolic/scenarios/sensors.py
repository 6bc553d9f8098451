"""A scenario's sensors (``[sensors]``): the measurement noise, outliers, latency and the estimator."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from vrs_symbolic.errors import ParamError
from vrs_symbolic.symbolic.estimator import ESTIMATORS, EstimatorParams

__all__ = ["SensorModel"]

#: Keys of a scenario's ``[sensors]`` table (:class:`SensorModel`).
_SENSOR_KEYS = {"position_sigma_m", "outlier_probability", "outlier_sigma_m", "heading_sigma_rad", "speed_sigma_mps",
                "yaw_rate_sigma_radps", "latency_periods", "estimator", "estimator_accel_sigma_mps2",
                "estimator_gate_probability", "estimator_lead"}
#: The [sensors] entries that configure the estimator (they draw nothing).
_ESTIMATOR_FIELDS = ("estimator", "estimator_accel_sigma_mps2", "estimator_gate_probability", "estimator_lead")


@dataclass(frozen=True)
class SensorModel:
    """What a module's controller reads of its state, as in the experiments of Sec. 4.3
    (``[sensors]``; all zero: the exact state, the paper's simulations).

    Each control period, independently per module: the position read by a UWB tag is off by a
    Gaussian error of ``position_sigma_m`` per axis, and with probability
    ``outlier_probability`` (non-line-of-sight ranging) by one of ``outlier_sigma_m`` instead
    (a heavy-tailed mixture); the heading (IMU) by ``heading_sigma_rad``; speed and yaw rate
    (odometry fused with the IMU) by ``speed_sigma_mps`` and ``yaw_rate_sigma_radps``. The
    controller reads the state of ``latency_periods`` control periods ago (a whole number).
    Typical UWB positioning (two-way ranging, line of sight) is accurate to about 0.1 m, which a
    per-axis sigma of 0.05 m represents; the paper states neither its sensor accuracies nor its latency.

    ``estimator = "kalman"`` (default ``"none"``): each module's controller reads the position of
    a constant-velocity Kalman filter fusing the UWB position (gated against outliers) and the
    IMU-aided velocity (:mod:`vrs_symbolic.symbolic.estimator`; its numbers
    :meth:`EstimatorParams.from_sensors <vrs_symbolic.symbolic.estimator.EstimatorParams.from_sensors>`),
    with ``estimator_accel_sigma_mps2`` its white acceleration and ``estimator_gate_probability``
    its chi-square gate; ``estimator_lead = true`` predicts the estimate over the latency.
    """

    position_sigma_m: float = 0.0
    outlier_probability: float = 0.0
    outlier_sigma_m: float = 0.0
    heading_sigma_rad: float = 0.0
    speed_sigma_mps: float = 0.0
    yaw_rate_sigma_radps: float = 0.0
    latency_periods: int = 0
    estimator: str = "none"  # or "kalman" (vrs_symbolic.symbolic.estimator.ESTIMATORS)
    estimator_accel_sigma_mps2: float = 1.0
    estimator_gate_probability: float = 0.99
    estimator_lead: bool = False  # predict the estimate latency_periods ahead

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise ParamError(f"sensors.estimator: expected one of {ESTIMATORS}, got {self.estimator!r}")
        if not isinstance(self.estimator_lead, bool):
            raise ParamError(f"sensors.estimator_lead: expected true or false, got {self.estimator_lead!r}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("estimator", "estimator_lead"):
                continue
            if f.name == "latency_periods":
                if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 1000:
                    raise ParamError(f"sensors.latency_periods: expected a whole number of control periods in "
                                     f"[0, 1000], got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
                raise ParamError(f"sensors.{f.name}: expected a finite number >= 0, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        if self.outlier_probability > 1:
            raise ParamError(f"sensors.outlier_probability: expected a probability in [0, 1], got {self.outlier_probability!r}")
        if self.estimator_accel_sigma_mps2 <= 0:
            raise ParamError(f"sensors.estimator_accel_sigma_mps2: expected the white acceleration of the estimator's "
                             f"constant-velocity model, a number > 0 (m/s^2), got {self.estimator_accel_sigma_mps2!r}")
        if not 0 < self.estimator_gate_probability <= 1:
            raise ParamError(f"sensors.estimator_gate_probability: expected a probability in (0, 1] (1: no gate), got "
                             f"{self.estimator_gate_probability!r}")
        if self.estimator == "kalman":  # a zero sigma makes R singular: the covariance collapses, then NaN
            for name in ("position_sigma_m", "speed_sigma_mps", "heading_sigma_rad"):
                if getattr(self, name) <= 0:
                    raise ParamError(f"sensors.{name}: the Kalman filter (estimator = \"kalman\") needs every reading it "
                                     f"fuses to have a noise > 0 (its R would be singular), got {getattr(self, name)!r}")

    @property
    def noisy(self) -> bool:
        """Whether any error is drawn (the latency alone draws nothing)."""
        return any(getattr(self, f.name) > 0 for f in dataclasses.fields(self)
                   if f.name != "latency_periods" and f.name not in _ESTIMATOR_FIELDS)

    @property
    def estimator_params(self):
        """The :class:`~vrs_symbolic.symbolic.estimator.EstimatorParams` of ``estimator = "kalman"``
        (None without an estimator)."""
        if self.estimator == "none":
            return None
        return EstimatorParams.from_sensors(self)
