"""Sensor models of Sec. 4.3 (``[sensors]``): what the controllers read of the module state.

Checked against independent references: the tracking error the controller logs is recomputed
with numpy from the state it should have read (L periods old, plus the drawn error); the draws
against their stated distributions; and a scenario without sensors against its committed run.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import SensorModel, load_scenario
from vrs_symbolic.sim import sensor_errors, simulate
from vrs_symbolic.symbolic.layouts import MEASUREMENT_NOISE

from helpers import drawn_noise, numpy_tracking_error


@pytest.mark.parametrize("links", [False, True], ids=["independent", "linked"])
@pytest.mark.parametrize("latency", [1, 3])
def test_the_controller_reads_the_state_of_latency_periods_ago(links, latency):
    sc = load_scenario("exp1")
    sc = sc.replace(duration_s=6.0, sensors=SensorModel(latency_periods=latency))
    r = simulate(sc, links=links)
    X, e, q_r = r.modules.X, r.modules.logs["e"], r.modules.logs["q_r"]
    delayed = np.concatenate([np.repeat(X[:1], latency, axis=0), X[:-latency]])  # X_log[max(k - L, 0)]
    np.testing.assert_allclose(e, numpy_tracking_error(delayed[..., :3], q_r), rtol=0, atol=1e-9)


def test_position_heading_and_speed_errors_reach_the_controller():
    sensors = SensorModel(position_sigma_m=0.05, heading_sigma_rad=0.01, speed_sigma_mps=0.02)
    sc = load_scenario("exp1").replace(duration_s=6.0, sensors=sensors)
    noise = drawn_noise(sc)
    r = simulate(sc, links=False)
    X, e, q_r = r.modules.X, r.modules.logs["e"], r.modules.logs["q_r"]
    read = X[..., :3] + noise[: len(X), :, :3]
    np.testing.assert_allclose(e, numpy_tracking_error(read, q_r), rtol=0, atol=1e-9)
    assert not np.allclose(e, numpy_tracking_error(X[..., :3], q_r), atol=1e-3)


def test_sensor_errors_follow_their_distributions():
    rng = np.random.default_rng(3)
    sensors = SensorModel(position_sigma_m=0.05, outlier_probability=0.1, outlier_sigma_m=0.5, heading_sigma_rad=0.02,
                          speed_sigma_mps=0.03, yaw_rate_sigma_radps=0.04)
    err = sensor_errors(sensors, rng, 20000, 5)
    x = err[..., 0].ravel()
    outliers = np.abs(x) > 0.3  # 6 sigma of the inliers: (almost) only outliers land there
    # P(|N(0, 0.5)| > 0.3) = 0.549, times the outlier probability 0.1
    assert outliers.mean() == pytest.approx(0.1 * 0.5485, rel=0.05)
    inliers = x[np.abs(x) < 0.15]
    assert inliers.std() == pytest.approx(0.05, rel=0.05)
    for j, sigma in ((2, 0.02), (3, 0.03), (4, 0.04)):
        assert err[..., j].std() == pytest.approx(sigma, rel=0.03)
        assert abs(err[..., j].mean()) < 4 * sigma / np.sqrt(err[..., j].size)


def test_no_sensor_model_draws_and_reads_exactly_as_before():
    sc = load_scenario("fig10")
    assert not sc.sensors.noisy and sc.sensors.latency_periods == 0
    noise = drawn_noise(sc)
    assert noise.shape[2] == 5 and not np.any(noise[..., :3])  # only the scenario's speed noise
    # the draw: the speed noise first, from the scenario's seed, nothing after it
    K, N = noise.shape[:2]
    v = MEASUREMENT_NOISE.index("v")
    expected = np.zeros_like(noise)
    expected[..., v] = np.random.default_rng(sc.seed).uniform(-sc.speed_noise_mps, sc.speed_noise_mps, size=(K, N))
    np.testing.assert_array_equal(noise, expected)
    # the read: the module's own pose of this period (no latency, no error), for both loops
    short = sc.replace(duration_s=4.0)
    for links in (True, False):
        r = simulate(short, links=links)
        e = r.modules.logs["e"].copy()
        e[..., 2] = np.angle(np.exp(1j * e[..., 2]))  # eq (17) as printed: e_th is not wrapped (the law uses sin, cos)
        np.testing.assert_allclose(e, numpy_tracking_error(r.modules.X[..., :3], r.modules.logs["q_r"]),
                                   rtol=0, atol=1e-9)


@pytest.mark.parametrize("table, message", [
    ({"position_sigma_m": -0.1}, "sensors.position_sigma_m"),
    ({"outlier_probability": 1.5}, "sensors.outlier_probability"),
    ({"latency_periods": 1.5}, "sensors.latency_periods"),
    ({"latency_periods": -1}, "sensors.latency_periods"),
    ({"sigma": 0.1}, "unknown \\[sensors\\] key"),
])
def test_bad_sensor_tables_are_named(tmp_path, table, message):
    from pathlib import Path

    source = Path(load_scenario("fig10").source)  # a scenario without a [sensors] table of its own
    body = "\n".join(f"{k} = {v}" for k, v in table.items())
    path = tmp_path / "fig10.toml"
    path.write_text(source.read_text(encoding="utf-8") + f"\n[sensors]\n{body}\n", encoding="utf-8")
    with pytest.raises(ParamError, match=message):
        load_scenario(path)


def test_a_scenario_on_a_base_is_the_base_with_its_own_keys():
    import dataclasses

    base, derived = load_scenario("exp1"), load_scenario("exp1-sensors")
    assert derived.name == "exp1-sensors" and derived.sensors.latency_periods == 1 and derived.sensors.noisy
    # exp1-sensors declares the 1 kHz reference mode: with quantised sensors exp1's 250 Hz moves it past 1e-6 m
    own = {"name", "title", "paper", "description", "sensors", "source", "plant_rate_hz"}
    for f in dataclasses.fields(base):
        if f.name not in own:
            assert getattr(derived, f.name) == getattr(base, f.name), f.name
    # a list of tables replaces the base's: exp2-sensors compares with exp1 as it was run
    assert [c.compare_to for c in load_scenario("exp2-sensors").claims if c.compare_to] == ["exp1-sensors"]


def test_a_base_that_names_itself_is_refused(tmp_path):
    (tmp_path / "a.toml").write_text('base = "' + str(tmp_path / "b.toml") + '"\n', encoding="utf-8")
    (tmp_path / "b.toml").write_text('base = "' + str(tmp_path / "a.toml") + '"\n', encoding="utf-8")
    with pytest.raises(ParamError, match="base"):
        load_scenario(tmp_path / "a.toml")
    # the message says which file closes the loop (tmp_path's own name may contain "base")
    a, b = re.escape(str(tmp_path / "a.toml")), re.escape(str(tmp_path / "b.toml"))
    with pytest.raises(ParamError, match=rf"^scenario \({b}\) base: '{a}' names itself through \['{a}'"):
        load_scenario(tmp_path / "a.toml")


def test_a_scenario_elsewhere_on_a_shipped_base_finds_the_base_path_file(tmp_path):
    path = tmp_path / "my-exp1.toml"
    path.write_text('base = "exp1"\n[sensors]\nposition_sigma_m = 0.01\n', encoding="utf-8")
    sc = load_scenario(path)
    assert sc.name == "my-exp1" and sc.sensors.position_sigma_m == 0.01
    r = simulate(sc.replace(duration_s=2.0), links=False)  # the base's exp1_path.csv loads from its folder
    assert r.path.length == pytest.approx(simulate(load_scenario("exp1").replace(duration_s=2.0), links=False).path.length)
