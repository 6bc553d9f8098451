"""The per-module Kalman filter (``[sensors] estimator = "kalman"``, issue 14 item 6).

Checked against independent references: the steady-state covariance and gain against the
discrete algebraic Riccati equation (scipy) and python-control's ``dlqe`` for the same model;
the gate against the closed-form prediction; the straight-line estimate against the raw UWB
error; the default ``"none"`` against runs recorded before the estimator existed
(``tests/data/sensors_runs_before_estimator.npz``, from the commit before it); the batched
campaign path against single runs; the controller's logged error against eq (17) recomputed
from the filter's output.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import load_scenario
from vrs_symbolic.sim import sensor_errors, simulate
from vrs_symbolic.sim.estimation import ColumnEstimators
from vrs_symbolic.symbolic.estimator import (ESTIMATOR_COVARIANCE, ESTIMATOR_GATE, ESTIMATOR_STATE, EstimatorParams,
                                             chi_square_gate, estimator_step_function)

from helpers import assert_same_run, drawn_noise, numpy_tracking_error

DATA = Path(__file__).resolve().parent / "data"
DT = 0.1
PARAMS = EstimatorParams(accel_sigma_mps2=0.8, position_sigma_m=0.05, speed_sigma_mps=0.03, heading_sigma_rad=0.02,
                         gate_probability=0.99, initial_position_sigma_m=0.3)
V, TH = 1.2, 0.4  # a straight line at constant speed


def _model(params: EstimatorParams, v: float, th: float):
    """The constant-velocity model written out with numpy: F, G, Q = sigma_a^2 G G^T, H = I, R."""
    I2, Z2 = np.eye(2), np.zeros((2, 2))
    F = np.block([[I2, DT * I2], [Z2, I2]])
    G = np.vstack([DT ** 2 / 2 * I2, DT * I2])
    u, n = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
    R_v = params.speed_sigma_mps ** 2 * np.outer(u, u) + (v * params.heading_sigma_rad) ** 2 * np.outer(n, n)
    R = np.block([[params.position_sigma_m ** 2 * I2, Z2], [Z2, R_v]])
    return F, G, params.accel_sigma_mps2 ** 2 * G @ G.T, np.eye(4), R


def _matrix(cov: np.ndarray) -> np.ndarray:
    P = np.zeros((4, 4))
    P[np.triu_indices(4)] = cov
    return P + np.triu(P, 1).T


def _step(f, state, cov, p, th=TH, v=V, params=PARAMS):
    out = f(state, cov, p, th, v, params.to_vector(), DT)
    return [np.asarray(o, float).ravel() for o in out]


def _steady_filter(steps: int = 400):
    """The filter after ``steps`` periods of readings exactly on the line (every update accepted)."""
    f = estimator_step_function()
    state, cov = ESTIMATOR_STATE.zeros(), ESTIMATOR_COVARIANCE.zeros()
    velocity = V * np.array([np.cos(TH), np.sin(TH)])
    for k in range(steps):
        state, cov, p_hat, gate = _step(f, state, cov, k * DT * velocity)
        assert gate[ESTIMATOR_GATE.index("accepted")] == 1.0
    return f, state, cov, steps * DT * velocity


def test_covariance_and_gain_converge_to_the_riccati_solution():
    import control

    f, state, cov, _ = _steady_filter()
    F, G, Q, H, R = _model(PARAMS, V, TH)
    prior = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)  # the a-priori steady state
    L, prior_ctrl, _ = control.dlqe(F, G, H, PARAMS.accel_sigma_mps2 ** 2 * np.eye(2), R)
    np.testing.assert_allclose(prior_ctrl, prior, rtol=1e-8, atol=1e-14)
    K = prior @ H.T @ np.linalg.inv(H @ prior @ H.T + R)  # the filter gain; dlqe gives the predictor's F K
    np.testing.assert_allclose(np.asarray(L), F @ K, rtol=1e-8, atol=1e-12)
    posterior = (np.eye(4) - K @ H) @ prior
    np.testing.assert_allclose(_matrix(cov), posterior, rtol=1e-8, atol=1e-14)
    # the gain of the position reading, by finite differences of the Function's state update
    velocity = V * np.array([np.cos(TH), np.sin(TH)])
    p_next = state[:2] + DT * velocity
    base = _step(f, state, cov, p_next)[0][:4]
    h = 1e-4
    for j in range(2):
        moved = p_next.copy()
        moved[j] += h
        column = (_step(f, state, cov, moved)[0][:4] - base) / h
        np.testing.assert_allclose(column, K[:, j], rtol=1e-6, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(_matrix(cov)) > 0)


def test_the_gate_rejects_a_5_m_outlier_and_accepts_an_inlier():
    f, state, cov, p_true = _steady_filter()
    F, G, Q, H, R = _model(PARAMS, V, TH)
    velocity = V * np.array([np.cos(TH), np.sin(TH)])
    p_next = state[:2] + DT * velocity
    outlier = _step(f, state, cov, p_next + [5.0, 0.0])
    accepted, d2 = outlier[3]
    assert accepted == 0.0 and d2 > chi_square_gate(PARAMS.gate_probability) == pytest.approx(-2 * np.log(0.01))
    # d2 = nu^T S^-1 nu with the prediction covariance and the position noise, built here in numpy
    prediction_cov = F @ _matrix(cov) @ F.T + Q
    innovation_cov = prediction_cov[:2, :2] + R[:2, :2]

    def gate_distance(z):
        nu = z - (F @ state[:4])[:2]
        return nu @ np.linalg.solve(innovation_cov, nu)

    assert d2 == pytest.approx(gate_distance(p_next + [5.0, 0.0]), rel=1e-9)  # about 9358.15
    # the reading is not used: the prediction F s (the velocity reading agrees with it)
    np.testing.assert_allclose(outlier[0][:4], F @ state[:4], rtol=0, atol=1e-12)
    inlier = _step(f, state, cov, p_next + [0.05, -0.03])
    assert inlier[3][0] == 1.0 and inlier[3][1] < chi_square_gate(PARAMS.gate_probability)
    assert inlier[3][1] == pytest.approx(gate_distance(p_next + [0.05, -0.03]), rel=1e-9)  # about 1.2808
    prior = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    K = prior @ np.linalg.inv(prior + R)
    np.testing.assert_allclose(inlier[0][:4] - F @ state[:4], K[:, :2] @ [0.05, -0.03], rtol=1e-6, atol=1e-10)
    # and no gate at gate_probability = 1
    ungated = _step(f, state, cov, p_next + [5.0, 0.0], params=PARAMS.replace(gate_probability=1.0))
    assert ungated[3][0] == 1.0 and ungated[0][0] > F[0] @ state[:4] + 0.1


def test_the_first_call_starts_the_filter_from_the_readings():
    f = estimator_step_function()
    state, cov, p_hat, gate = _step(f, ESTIMATOR_STATE.zeros(), ESTIMATOR_COVARIANCE.zeros(), [3.0, -2.0])
    np.testing.assert_allclose(state, [3.0, -2.0, V * np.cos(TH), V * np.sin(TH), 1.0], rtol=0, atol=1e-15)
    _, _, _, _, R = _model(PARAMS, V, TH)
    expected = np.zeros((4, 4))
    expected[:2, :2] = PARAMS.initial_position_sigma_m ** 2 * np.eye(2)
    expected[2:, 2:] = R[2:, 2:]
    np.testing.assert_allclose(_matrix(cov), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(p_hat, [3.0, -2.0], rtol=0, atol=1e-15)
    # with a lead of L periods the output is predicted L dt along the velocity
    lead = PARAMS.replace(lead_periods=2.0)
    _, _, p_lead, _ = _step(f, ESTIMATOR_STATE.zeros(), ESTIMATOR_COVARIANCE.zeros(), [3.0, -2.0], params=lead)
    np.testing.assert_allclose(p_lead, [3.0 + 2 * DT * V * np.cos(TH), -2.0 + 2 * DT * V * np.sin(TH)], atol=1e-15)


def test_a_straight_line_estimate_beats_the_raw_uwb_position():
    # exp1-sensors' sensor model: 5 cm per axis, 5 % outliers of 30 cm, IMU heading and speed
    sensors = load_scenario("exp1-sensors").sensors
    K, N = 600, 3
    t = np.arange(K) * DT
    truth = np.zeros((K, N, 5))
    truth[..., 0] = (V * np.cos(TH) * t)[:, None] + np.arange(N)
    truth[..., 1] = (V * np.sin(TH) * t)[:, None]
    truth[..., 2], truth[..., 3] = TH, V
    err = sensor_errors(sensors, np.random.default_rng(3), K, N)
    est = ColumnEstimators(EstimatorParams.from_sensors(dataclasses.replace(sensors, estimator="kalman")), N, dt=DT)
    p_hat = np.stack([est.step(truth[k] + err[k]).T for k in range(K)])
    settled = slice(20, None)  # after 2 s
    est_err = np.hypot(*(p_hat - truth[..., :2])[settled].transpose(2, 0, 1))
    raw_err = np.hypot(err[settled][..., 0], err[settled][..., 1])
    rms_est, rms_raw = np.sqrt(np.mean(est_err ** 2)), np.sqrt(np.mean(raw_err ** 2))
    assert rms_raw == pytest.approx(0.12, abs=0.02)  # sqrt(0.95 * 2 * 0.05^2 + 0.05 * 2 * 0.3^2) = 0.116
    assert rms_est < 0.03 and rms_est < 0.25 * rms_raw, (rms_est, rms_raw)
    assert est_err.max() < 0.1 < 0.5 < raw_err.max()  # no outlier gets through


@pytest.mark.parametrize("kwargs, message", [
    ({"accel_sigma_mps2": 0.0}, "accel_sigma_mps2: expected > 0"),
    ({"gate_probability": 1.5}, "gate_probability: expected a probability"),
    ({"gate_probability": 0.0}, "gate_probability: expected > 0"),
    ({"position_sigma_m": -0.1}, "position_sigma_m: expected >= 0"),
    ({"lead_periods": float("nan")}, "lead_periods: expected a finite number"),
])
def test_bad_estimator_parameters_are_named(kwargs, message):
    with pytest.raises(ParamError, match=message):
        EstimatorParams(**kwargs)


@pytest.mark.parametrize("table, message", [
    ({"estimator": '"ekf"'}, "sensors.estimator: expected one of \\('none', 'kalman'\\)"),
    ({"estimator": '"kalman"', "estimator_accel_sigma_mps2": 0}, "sensors.estimator_accel_sigma_mps2"),
    ({"estimator": '"kalman"', "estimator_gate_probability": 2}, "sensors.estimator_gate_probability"),
    ({"estimator": '"kalman"', "estimator_lead": 1}, "sensors.estimator_lead: expected true or false"),
])
def test_bad_estimator_tables_are_named(tmp_path, table, message):
    body = "\n".join(f"{k} = {v}" for k, v in table.items())
    path = tmp_path / "bad.toml"
    path.write_text(f'base = "exp1-sensors"\n[sensors]\n{body}\n', encoding="utf-8")
    with pytest.raises(ParamError, match=message):
        load_scenario(path)


def test_bad_estimator_arguments_are_named():
    with pytest.raises(ValueError, match="dt: expected a finite number > 0"):
        ColumnEstimators(PARAMS, 2, dt=0.0)
    with pytest.raises(TypeError, match="params: expected an EstimatorParams"):
        ColumnEstimators({"accel_sigma_mps2": 1.0}, 2, dt=DT)
    with pytest.raises(ValueError, match="reading: expected shape \\(2, 5\\)"):
        ColumnEstimators(PARAMS, 2, dt=DT).step(np.zeros((3, 5)))


def test_the_tuner_refuses_an_estimator():
    from vrs_symbolic.tune.objective import build_case

    sc = load_scenario("exp1-sensors-kf")
    sc = sc.replace(sensors=dataclasses.replace(sc.sensors, latency_periods=0), duration_s=6.0)
    with pytest.raises(ValueError, match="sensors.estimator = 'kalman'"):
        build_case(sc)


def test_the_kf_scenarios_are_the_sensor_scenarios_with_the_estimator():
    for name in ("exp1", "exp2"):
        raw, kf = load_scenario(f"{name}-sensors"), load_scenario(f"{name}-sensors-kf")
        assert raw.sensors.estimator == "none" and kf.sensors.estimator == "kalman"
        assert dataclasses.replace(kf.sensors, estimator="none") == raw.sensors
        params = kf.sensors.estimator_params
        assert (params.position_sigma_m, params.speed_sigma_mps, params.heading_sigma_rad) == (0.05, 0.02, 0.02)
        assert params.initial_position_sigma_m == 0.3 and params.lead_periods == 0.0
        assert kf.replace(sensors=raw.sensors, name=raw.name, title=raw.title, paper=raw.paper,
                          description=raw.description, source=raw.source, claims=raw.claims) == raw
        # the same claims, exp2's comparison made with exp1 through the same estimator
        assert [c.compare_to and f"{c.compare_to}-kf" for c in raw.claims] == [c.compare_to for c in kf.claims]
        assert [dataclasses.replace(c, compare_to=None) for c in raw.claims] == \
            [dataclasses.replace(c, compare_to=None) for c in kf.claims]


@pytest.mark.parametrize("name", ["exp1-sensors", "exp2-sensors"])
@pytest.mark.parametrize("links", [True, False], ids=["linked", "independent"])
def test_no_estimator_runs_exactly_as_before(name, links):
    recorded = np.load(DATA / "sensors_runs_before_estimator.npz")
    key = f"{name.replace('-', '_')}_{'linked' if links else 'independent'}"
    # the runs were recorded on exp2's ground of then, which exp2-biased keeps (exp2 is now zero-mean)
    biased = load_scenario("exp2-biased")
    ground = {"ground_model": biased.ground_model, "ground_mean": biased.ground_mean,
              "stick_slip_amplitude": biased.stick_slip_amplitude} if name.startswith("exp2") else {}
    r = simulate(load_scenario(name).replace(**ground), duration_s=6.0, links=links)
    assert load_scenario(name).sensors.estimator == "none"
    assert np.array_equal(r.modules.X, recorded[key + "_X"])
    assert np.array_equal(r.modules.logs["tau"], recorded[key + "_tau"])
    kf = simulate(load_scenario(f"{name}-kf").replace(**ground), duration_s=6.0, links=links)
    assert not np.array_equal(kf.modules.X, r.modules.X)  # the estimator does change what is read


@pytest.mark.parametrize("links", [True, False], ids=["linked", "independent"])
def test_the_controllers_read_the_filtered_position(links):
    sc = load_scenario("exp1-sensors-kf").replace(duration_s=6.0)
    r = simulate(sc, links=links)
    noise, N = drawn_noise(sc), r.formation.n_modules
    X, L = r.modules.X, sc.sensors.latency_periods
    delayed = np.concatenate([np.repeat(X[:1], L, axis=0), X[:-L]])  # the state of L periods ago
    raw = delayed + noise[: len(X)]
    est = ColumnEstimators(sc.sensors.estimator_params, N, dt=sc.dt, backend="vm")
    p_hat = np.stack([est.step(raw[k]).T for k in range(len(X))])
    read = np.concatenate([p_hat, raw[..., 2:3]], axis=-1)  # filtered position, measured heading
    np.testing.assert_allclose(r.modules.logs["e"], numpy_tracking_error(read, r.modules.logs["q_r"]),
                               rtol=0, atol=1e-9)
    assert not np.allclose(r.modules.logs["e"], numpy_tracking_error(raw[..., :3], r.modules.logs["q_r"]), atol=1e-3)


@pytest.mark.parametrize("links", [True, False], ids=["linked", "independent"])
def test_batched_campaign_trials_equal_single_runs_with_the_estimator(links):
    from vrs_symbolic.campaign.trials import CampaignSpec, simulate_trials, trial_inputs

    spec = CampaignSpec("exp1-sensors-kf", 3, seed=5, duration_s=6.0, links=links)
    runs = [trial_inputs(spec, k)[:2] for k in range(3)]
    assert all(sc.sensors.estimator == "kalman" for sc, _ in runs)
    for (sc, gs), b in zip(runs, simulate_trials(runs)):
        s = simulate(sc, gains=gs)
        assert_same_run(b, s)  # k_end, states, logs, and the controller states, link logs, metrics


def test_the_parity_inputs_exercise_both_sides_of_the_gate_and_the_start():
    from vrs_symbolic.codegen import parity

    f = estimator_step_function()
    inputs = parity.sample_inputs("estimator_step", f, 2000, np.random.default_rng(1))
    gate = parity.reference_outputs(f, inputs)[3]
    started = inputs[0][:, ESTIMATOR_STATE.index("started")] > 0
    accepted = gate[started, ESTIMATOR_GATE.index("accepted")]
    assert 0.8 < started.mean() < 0.95 and 0.3 < accepted.mean() < 0.8  # readings used and rejected
    keep = parity.switching_guard("estimator_step", f, inputs, parity.reference_outputs(f, inputs))
    assert keep.mean() > 0.99
