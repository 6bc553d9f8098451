"""A per-module position estimator: a constant-velocity Kalman filter fusing UWB and IMU (Sec. 4.3).

Not in the paper, which feeds its controllers the UWB position and the IMU directly. Issue 14
asks for an optional estimator that fuses the two readings of ``[sensors]``: the UWB position
(Gaussian, with heavy-tailed non-line-of-sight outliers) and the IMU-aided velocity (measured
speed along the measured heading). The controller then reads the estimated position in place
of the raw UWB one; heading, speed and yaw rate stay as measured.

Model (per module, world frame; state s = (x, y, vx, vy)):

* Prediction over dt, white (piecewise-constant) acceleration of sigma_a per axis:
  ``s- = F s``, ``P- = F P F^T + Q``, ``F = [[I, dt I], [0, I]]``,
  ``Q = sigma_a^2 [[dt^4/4 I, dt^3/2 I], [dt^3/2 I, dt^2 I]]``.
* Position update (UWB), gated: ``H_p = [I 0]``, ``R_p = sigma_p^2 I``, innovation
  ``nu = z_p - H_p s-``, ``S = H_p P- H_p^T + R_p``, ``d2 = nu^T S^-1 nu``. The reading is used
  when ``d2 <= gamma``, ``gamma = -2 ln(1 - p_gate)`` (the p_gate quantile of the chi-square
  law with 2 degrees of freedom, closed form); a rejected reading leaves the prediction.
* Velocity update (IMU-aided): ``z_v = v (cos th, sin th)`` from the measured speed and heading,
  ``H_v = [0 I]``, ``R_v = sigma_v^2 u u^T + v^2 sigma_th^2 n n^T`` with ``u = (cos th, sin th)``,
  ``n = (-sin th, cos th)`` (the first-order propagation of the speed and heading errors).
* Every update ``K = P H^T S^-1``, ``s+ = s + K nu``, Joseph form
  ``P+ = (I - K H) P (I - K H)^T + K R K^T`` (symmetric and positive semi-definite by
  construction; the covariance crosses the Function boundary as its 10 upper-triangle entries).

The filter starts itself: before the first call its state is all zeros (``started`` = 0) and
the first call sets s from the readings and ``P = diag(sigma_0^2 I, R_v)``, the same convention as
the ASMC's ``ctrl_state``. A measurement latency of L periods is compensated, if asked, by
predicting the output position L periods ahead: ``p_out = p+ + L dt v+`` (``lead_periods`` = L).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca

from vrs_symbolic.param_blocks import ParamBlock, ParamError
from vrs_symbolic.symbolic._util import sym, unpack
from vrs_symbolic.symbolic.layouts import Layout

__all__ = ["ESTIMATORS", "EstimatorParams", "ESTIMATOR_STATE", "ESTIMATOR_COVARIANCE", "ESTIMATOR_GATE",
           "estimator_step_function", "chi_square_gate", "chi_square_gate_function", "covariance_matrix",
           "covariance_entries"]

#: ``[sensors] estimator`` values: ``"none"`` (the controllers read the raw readings) or ``"kalman"``.
ESTIMATORS = ("none", "kalman")

#: The filter state of one module: world-frame position and velocity, and the started flag.
ESTIMATOR_STATE = Layout("kf_state", ("x", "y", "vx", "vy", "started"), {"p": ("x", "y"), "v": ("vx", "vy"),
                                                                       "s": ("x", "vy")})
_AXES = ("x", "y", "vx", "vy")
#: The covariance of (x, y, vx, vy), its upper triangle row by row (symmetric by construction).
ESTIMATOR_COVARIANCE = Layout("kf_cov", tuple(f"P_{a}_{b}" for i, a in enumerate(_AXES) for b in _AXES[i:]))
#: What the position update did: 1 if the UWB reading passed the gate, and its d2 = nu^T S^-1 nu.
ESTIMATOR_GATE = Layout("gate", ("accepted", "d2"))


@dataclass(frozen=True)
class EstimatorParams(ParamBlock):
    """The numbers of the per-module Kalman filter (the ``estimator`` input of ``estimator_step``).

    Built from a scenario's ``[sensors]`` table by :meth:`from_sensors`: the filter's noise
    model is the sensor model's inlier part; the outliers are what the gate is for.

    Parameters
    ----------
    accel_sigma_mps2 : float
        Standard deviation of the white acceleration of the constant-velocity model, per axis,
        m/s^2, > 0.
    position_sigma_m : float
        UWB position error per axis (R_p = sigma^2 I), m, >= 0.
    speed_sigma_mps : float
        Measured speed error, m/s, >= 0.
    heading_sigma_rad : float
        Measured heading error, rad, >= 0.
    gate_probability : float
        Probability of a Gaussian position reading to pass the chi-square gate, in (0, 1]
        (1: no gate).
    initial_position_sigma_m : float
        Position standard deviation of the filter's start (from the first reading), m, > 0.
    lead_periods : float
        The output position is predicted this many control periods ahead (the readings'
        latency, or 0), >= 0.
    """

    accel_sigma_mps2: float = 1.0  # about the modules' largest acceleration in a turn at 1 m/s (chosen)
    position_sigma_m: float = 0.05
    speed_sigma_mps: float = 0.02
    heading_sigma_rad: float = 0.02
    gate_probability: float = 0.99  # gamma = -2 ln(0.01) = 9.21
    initial_position_sigma_m: float = 0.3
    lead_periods: float = 0.0

    _positive: ClassVar[frozenset[str]] = frozenset({"accel_sigma_mps2", "initial_position_sigma_m", "gate_probability"})
    _nonnegative: ClassVar[frozenset[str]] = frozenset({"position_sigma_m", "speed_sigma_mps", "heading_sigma_rad",
                                                         "lead_periods"})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.gate_probability > 1.0:
            raise ParamError(f"EstimatorParams.gate_probability: expected a probability in (0, 1], got "
                             f"{self.gate_probability!r}")

    @classmethod
    def from_sensors(cls, sensors) -> "EstimatorParams":
        """The filter of a :class:`~vrs_symbolic.scenarios.SensorModel` (its ``[sensors]`` table).

        R from ``position_sigma_m``, ``speed_sigma_mps`` and ``heading_sigma_rad``; sigma_a and the
        gate from ``estimator_accel_sigma_mps2`` and ``estimator_gate_probability``; the start
        as wide as the worst reading (``max(position_sigma_m, outlier_sigma_m)``, at least 1 cm);
        ``estimator_lead = true``: the output predicted over ``latency_periods``.
        """
        start = max(sensors.position_sigma_m, sensors.outlier_sigma_m, 0.01)
        try:
            return cls(accel_sigma_mps2=sensors.estimator_accel_sigma_mps2, position_sigma_m=sensors.position_sigma_m,
                       speed_sigma_mps=sensors.speed_sigma_mps, heading_sigma_rad=sensors.heading_sigma_rad,
                       gate_probability=sensors.estimator_gate_probability, initial_position_sigma_m=start,
                       lead_periods=float(sensors.latency_periods) if sensors.estimator_lead else 0.0)
        except ParamError as exc:
            raise ParamError(f"sensors (estimator = {sensors.estimator!r}): {exc}") from None


def chi_square_gate(probability):
    """gamma with P(chi2_2 <= gamma) = probability: -2 ln(1 - probability) (closed form for 2 dof).

    A CasADi expression (a float for a float ``probability``; +inf at 1: no gate); evaluate it
    on arrays through :func:`chi_square_gate_function`.
    """
    return -2.0 * ca.log(1.0 - probability)


def chi_square_gate_function() -> ca.Function:
    """``chi_square_gate``: gamma of :func:`chi_square_gate` for one ``gate_probability``."""
    probability = sym("gate_probability")
    return ca.Function("chi_square_gate", [probability], [chi_square_gate(probability)],
                       ["gate_probability"], ["gamma"])


def covariance_matrix(entries):
    """The symmetric 4x4 matrix of the 10 upper-triangle ``kf_cov`` entries."""
    n = len(_AXES)
    rows = [[None] * n for _ in range(n)]
    k = 0
    for i in range(n):
        for j in range(i, n):
            rows[i][j] = rows[j][i] = entries[k]
            k += 1
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


def covariance_entries(P):
    """The 10 upper-triangle entries of a 4x4 covariance, symmetrised ((P + P^T) / 2)."""
    n = len(_AXES)
    return ca.vertcat(*[(P[i, j] + P[j, i]) / 2 for i in range(n) for j in range(i, n)])


def _inverse_2x2(S):
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    return ca.vertcat(ca.horzcat(S[1, 1], -S[0, 1]), ca.horzcat(-S[1, 0], S[0, 0])) / det


def _innovation(s, P, z, H, R):
    """The innovation nu = z - H s of a reading and S^-1, S = H P H^T + R its covariance."""
    return z - ca.mtimes(H, s), _inverse_2x2(ca.mtimes([H, P, H.T]) + R)


def _update(s, P, H, R, nu, S_inv, weight=1.0):
    """One Kalman update (Joseph form) with innovation ``nu`` and ``S_inv`` (:func:`_innovation`),
    the gain scaled by ``weight`` (0: the reading is not used)."""
    K = weight * ca.mtimes([P, H.T, S_inv])
    I_KH = ca.SX.eye(4) - ca.mtimes(K, H)
    P_next = ca.mtimes([I_KH, P, I_KH.T]) + ca.mtimes([K, R, K.T])
    return s + ca.mtimes(K, nu), P_next


def estimator_step_function() -> ca.Function:
    """``estimator_step``: one control period of a module's constant-velocity Kalman filter.

    The equations are the module docstring's (:mod:`vrs_symbolic.symbolic.estimator`): predict
    over ``dt``, the gated UWB position update, the IMU-aided velocity update, Joseph form.

    Inputs: ``kf_state[5]`` (:data:`ESTIMATOR_STATE`, zeros before the first call),
    ``kf_cov[10]`` (:data:`ESTIMATOR_COVARIANCE`), ``p_meas[2]`` (UWB x, y, m), ``th_meas`` (rad)
    and ``v_meas`` (m/s) (the measured heading and speed), ``estimator[7]``
    (:class:`EstimatorParams`), ``dt`` (s). Outputs: ``kf_state_next``, ``kf_cov_next``,
    ``p_hat[2]`` (the position the controller reads, predicted ``lead_periods`` ahead, m) and
    ``gate[2]`` (:data:`ESTIMATOR_GATE`).
    """
    state, cov = ESTIMATOR_STATE.sym(), ESTIMATOR_COVARIANCE.sym()
    p_meas, th, v = sym("p_meas", 2), sym("th_meas"), sym("v_meas")
    par_vec, dt = sym("estimator", EstimatorParams.size()), sym("dt")
    par = unpack(par_vec, EstimatorParams)
    st = ESTIMATOR_STATE.unpack(state)
    I2, Z2 = ca.SX.eye(2), ca.SX.zeros(2, 2)
    u, n = ca.vertcat(ca.cos(th), ca.sin(th)), ca.vertcat(-ca.sin(th), ca.cos(th))
    z_v = v * u
    R_v = par.speed_sigma_mps ** 2 * ca.mtimes(u, u.T) + (v * par.heading_sigma_rad) ** 2 * ca.mtimes(n, n.T)
    R_p = par.position_sigma_m ** 2 * I2
    H_p, H_v = ca.horzcat(I2, Z2), ca.horzcat(Z2, I2)

    # predict: constant velocity, white acceleration
    F = ca.vertcat(ca.horzcat(I2, dt * I2), ca.horzcat(Z2, I2))
    G = ca.vertcat(dt ** 2 / 2 * I2, dt * I2)
    Q = par.accel_sigma_mps2 ** 2 * ca.mtimes(G, G.T)
    s_pred = ca.mtimes(F, st.s)
    P_pred = ca.mtimes([F, covariance_matrix(cov), F.T]) + Q
    # UWB position, gated by the chi-square test of its innovation
    nu_p, S_p_inv = _innovation(s_pred, P_pred, p_meas, H_p, R_p)
    d2 = ca.mtimes([nu_p.T, S_p_inv, nu_p])
    accepted = d2 <= chi_square_gate(par.gate_probability)
    s_pos, P_pos = _update(s_pred, P_pred, H_p, R_p, nu_p, S_p_inv, accepted)
    # IMU-aided velocity vector
    s_new, P_new = _update(s_pos, P_pos, H_v, R_v, *_innovation(s_pos, P_pos, z_v, H_v, R_v))

    # the first call starts the filter from the readings
    s0 = ca.vertcat(p_meas, z_v)
    P0 = ca.vertcat(ca.horzcat(par.initial_position_sigma_m ** 2 * I2, Z2), ca.horzcat(Z2, R_v))
    started = st.started > 0.5
    s_out = ca.if_else(started, s_new, s0)
    P_out = ca.if_else(started, P_new, P0)
    p_hat = s_out[0:2] + par.lead_periods * dt * s_out[2:4]
    gate = ca.vertcat(ca.if_else(started, accepted, 1.0), ca.if_else(started, d2, 0.0))
    return ca.Function(
        "estimator_step",
        [state, cov, p_meas, th, v, par_vec, dt],
        [ca.vertcat(s_out, 1.0), covariance_entries(P_out), p_hat, gate],
        ["kf_state", "kf_cov", "p_meas", "th_meas", "v_meas", "estimator", "dt"],
        ["kf_state_next", "kf_cov_next", "p_hat", "gate"],
    )
