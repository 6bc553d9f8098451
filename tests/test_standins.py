"""Honest stand-ins (issue 20): the declared ground model, link-consistent campaign starts, the
breakaway of ``force_limit_n``, and the position error as the controllers read it.

References are independent of the code under test: the uniform draws of numpy's generator
written out, connector lengths from the attach geometry in numpy, the nearest rest-length poses
from scipy's SLSQP, the force logged by a run without the limit, and the reading rebuilt from the
drawn noise and the latency.
"""

import dataclasses
import math

import numpy as np
import pytest

from vrs_symbolic.campaign.runner import bounded_mask, summarize
from vrs_symbolic.campaign.trials import METRIC_COLUMNS, CampaignSpec, simulate_trials, trial_inputs, trial_rows
from vrs_symbolic.campaign.variations import draw_trial, parse_variations, rest_length_poses
from vrs_symbolic.formation import load_formation
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import Scenario, load_scenario
from vrs_symbolic.sim import simulate, stick_slip_resistance

from helpers import drawn_noise

VARY = "mass=0.3,inertia=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2"


# ---------------------------------------------------------------- the ground model

def test_biased_ground_is_the_older_draw_and_zero_mean_the_same_stream_centred():
    sc = load_scenario("exp2")
    K, N, seed = 400, 3, 5
    hold = round(sc.stick_slip_hold_s / sc.dt)
    biased = stick_slip_resistance(sc.replace(ground_model="biased", stick_slip_amplitude=0.5), np.random.default_rng(seed), K, N)
    # the draw before the ground model was declared: uniform in [1, 1 + a], held
    old = np.repeat(np.random.default_rng(seed).uniform(1.0, 1.5, size=(K // hold + 1, N)), hold, axis=0)[:K]
    assert np.array_equal(biased, old)
    zero = stick_slip_resistance(sc.replace(ground_mean=2.0, stick_slip_amplitude=0.5), np.random.default_rng(seed), K, N)
    # the same uniform numbers mapped onto [mean - a, mean + a]: u in [0, 1) -> mean + a (2u - 1)
    u = np.random.default_rng(seed).random(size=(K // hold + 1, N))
    assert np.allclose(zero, np.repeat(2.0 + 0.5 * (2 * u - 1), hold, axis=0)[:K], rtol=0, atol=1e-12)
    assert zero.min() >= 1.5 and zero.max() <= 2.5 and biased.min() >= 1.0
    draws = zero[::hold]
    # zero-mean about the declared mean: within 4 standard errors of the uniform's sigma a / sqrt(3)
    assert abs(draws.mean() - 2.0) < 4 * (0.5 / math.sqrt(3)) / math.sqrt(draws.size)
    # the draws after the ground's (sensor errors) are the same whichever model runs
    sensed = load_scenario("exp2-sensors").replace(duration_s=6.0)
    assert np.array_equal(drawn_noise(sensed), drawn_noise(sensed.replace(ground_model="biased")))


def test_exp2_declares_its_ground_and_exp2_biased_reproduces_the_older_exp2():
    exp2, biased = load_scenario("exp2"), load_scenario("exp2-biased")
    assert (exp2.ground_model, exp2.ground_mean) == ("zero_mean", 1.0)
    assert (biased.ground_model, biased.stick_slip_amplitude) == ("biased", 0.5)
    assert load_scenario("exp2-sensors").ground_model == load_scenario("exp2-sensors-kf").ground_model == "zero_mean"
    assert [c.text for c in biased.claims] == [c.text for c in exp2.claims]
    for name in ("exp2-sensors", "exp2-sensors-kf"):  # their biased variants: the same runs on exp2-biased's ground
        variant, ground = load_scenario(f"{name}-biased"), {"ground_model": "biased", "stick_slip_amplitude": 0.5}
        assert variant.replace(name=name, title="", paper="", description="", source="") == \
            load_scenario(name).replace(**ground, title="", paper="", description="", source="")
    # exp2's figure before issue 20 (uniform [1, 1.5] ground), recorded then in the 1 kHz reference mode: the
    # same run, bit for bit (exp2-biased declares 500 Hz, within its 1e-6 m of it: tests/test_plant_rate.py)
    m = compute_metrics(simulate(biased, plant_rate_hz=1000.0))
    assert m["mean_pos_err_after_5s_m"] == 0.5972036833580597
    assert m["config"]["ground"] == {"model": "biased", "mean": 1.0, "amplitude": 0.5, "hold_s": 0.5}


@pytest.mark.parametrize("ground, match", [
    ({"model": "heavy"}, r"ground.model: expected one of \('zero_mean', 'biased'\), got 'heavy'"),
    ({"mean": 0.0}, r"ground.mean must be a finite number > 0, got 0.0"),
    ({"stick_slip_amplitude": 1.0}, r"stick_slip_amplitude must be below ground.mean \(1.0\)"),
    ({"colour": 1}, r"unknown \[ground\] key\(s\) \['colour'\]"),
])
def test_bad_ground_tables_are_refused_naming_the_key(ground, match):
    with pytest.raises(ParamError, match=match):
        Scenario.from_dict({"name": "g", "path": {"kind": "line", "length": 10.0}, "ground": ground})
    # the biased ground is never below its mean: any amplitude >= 0 is allowed
    Scenario.from_dict({"name": "g", "path": {"kind": "line", "length": 10.0},
                        "ground": {"model": "biased", "stick_slip_amplitude": 1.0}})


# ---------------------------------------------------------------- link-consistent starts

def _numpy_connector_lengths(poses, formation):
    out = []
    for link in formation.links:
        ends = []
        for name, r in ((link.a, link.attach_a), (link.b, link.attach_b)):
            x, y, th = poses[formation.names.index(name)]
            ends.append((x + math.cos(th) * r[0] - math.sin(th) * r[1], y + math.sin(th) * r[0] + math.cos(th) * r[1]))
        out.append(math.dist(*ends))
    return np.array(out)


def test_linked_campaign_starts_at_rest_length_and_trial_k_depends_on_seed_and_k_only():
    spec = CampaignSpec("fig10", 40, vary=VARY, seed=3)
    fm = load_formation("cross9")
    rest = np.array([k.rest_length_m for k in fm.links])
    for k in (0, 7, 39):
        sc, _, draw = trial_inputs(spec, k)
        poses = np.array(sc.module_initial_poses)
        assert np.max(np.abs(_numpy_connector_lengths(poses, fm) - rest)) < 1e-9
        # the perturbation is still there (not the slots), and the same in a campaign of another size
        raw = draw_trial(spec.vary, 3, k, fm.n_modules, trial_inputs(spec, k)[1])
        assert np.max(np.abs(_numpy_connector_lengths(poses - draw.offsets + raw.offsets, fm) - rest)) > 1e-3
        again = trial_inputs(CampaignSpec("fig10", k + 1, vary=VARY, seed=3), k)[0]
        assert again.module_initial_poses == sc.module_initial_poses
    # stretched starts by name, and unlinked trials: the drawn offsets, exactly
    for other in (CampaignSpec("fig10", 4, vary=VARY + ",stretched_starts", seed=3),
                  CampaignSpec("fig10", 4, vary=VARY, seed=3, links=False)):
        sc, gs, draw = trial_inputs(other, 2)
        assert np.array_equal(draw.offsets, draw_trial(other.vary, 3, 2, fm.n_modules, gs).offsets)


def test_rest_length_poses_are_the_nearest_ones():
    from scipy.optimize import minimize

    fm = load_formation("arrow3-compact")
    fm = dataclasses.replace(fm, links=tuple(dataclasses.replace(k, attach_a=(0.3, -0.1), attach_b=(-0.2, 0.15))
                                             for k in fm.links))  # off-centre joints: the headings count too
    base = np.array(load_scenario("exp2").module_initial_poses or fm.poses_in_slots((0.0, 0.0, 0.0)))
    drawn = base + np.random.default_rng(4).uniform(-0.3, 0.3, size=base.shape)
    rest = np.array([k.rest_length_m for k in fm.links])
    ours = rest_length_poses(drawn, fm)
    ref = minimize(lambda x: np.sum((x - drawn.ravel()) ** 2), drawn.ravel(), method="SLSQP",
                   constraints={"type": "eq", "fun": lambda x: _numpy_connector_lengths(x.reshape(-1, 3), fm) - rest},
                   options={"ftol": 1e-14, "maxiter": 500})
    assert ref.success
    assert np.max(np.abs(ours - ref.x.reshape(-1, 3))) < 1e-6
    assert np.max(np.abs(_numpy_connector_lengths(ours, fm) - rest)) < 1e-9


def test_stretched_starts_flag_parses_and_round_trips():
    spec = parse_variations("offset_m=0.3,stretched_starts")
    assert spec.stretched_starts and parse_variations(spec.to_text()) == spec
    assert parse_variations(spec.to_dict()) == spec
    assert "stretched_starts" not in parse_variations(VARY).to_dict()  # campaign.json of older specs unchanged
    with pytest.raises(ParamError, match="stretched_starts expected true or false, got 'yes'"):
        parse_variations({"stretched_starts": "yes"})


# ---------------------------------------------------------------- breakaway

def _limited(fm, limit):
    return dataclasses.replace(fm, links=tuple(dataclasses.replace(k, force_limit_n=limit) for k in fm.links))


def test_a_link_breaks_when_its_force_first_exceeds_the_limit():
    sc = load_scenario("exp1").replace(duration_s=12.0)
    fm = load_formation("parallel2")
    free = simulate(sc, formation=fm)
    force = free.modules.links.force_magnitude[:, 0]
    limit = float(np.quantile(force, 0.7))  # below the force the run sees
    k_break = int(np.argmax(force > limit))
    run = simulate(sc, formation=_limited(fm, limit))
    m = compute_metrics(run)
    assert m["links_broken"] == ["left-right"] and m["first_link_break_s"] == pytest.approx(free.t[k_break], abs=1e-12)
    logged = run.modules.links.force_magnitude[:, 0]
    # up to and at the break the run is the one without a limit (its force first above the limit at k_break) ...
    assert np.array_equal(logged[: k_break + 1], force[: k_break + 1]) and np.all(logged[:k_break] <= limit)
    assert np.array_equal(run.modules.X[: k_break + 1], free.modules.X[: k_break + 1])
    # ... then the link carries no force for the rest of the run
    assert np.all(logged[k_break + 1:] == 0.0) and not np.array_equal(run.modules.X, free.modules.X)
    # without links the keys are null; with a limit that is never reached, the run without limit bit for bit
    assert compute_metrics(simulate(sc.replace(duration_s=6.0), links=False))["links_broken"] is None
    high = simulate(sc, formation=_limited(fm, 10 * float(force.max())))
    assert compute_metrics(high)["links_broken"] == [] and compute_metrics(high)["first_link_break_s"] is None
    assert np.array_equal(high.modules.X, free.modules.X)


def test_broken_links_in_the_batched_campaign_path_and_its_bounded_count(tmp_path):
    fm = _limited(load_formation("parallel2"), 60.0)
    (tmp_path / "pair.toml").write_text(fm.to_toml())
    (tmp_path / "brittle.toml").write_text(f'base = "exp1"\nname = "brittle"\nformation = "{tmp_path / "pair.toml"}"\n'
                                           "duration_s = 8.0\n")
    spec = CampaignSpec(str(tmp_path / "brittle.toml"), 4, vary="mass=0.3,offset_m=0.1", seed=1)
    runs = [trial_inputs(spec, k)[:2] for k in range(4)]
    batched = simulate_trials(runs)
    broke = []
    for (sc, gs), b in zip(runs, batched):
        s = simulate(sc, gains=gs)
        assert np.array_equal(b.modules.links.break_step, s.modules.links.break_step)
        assert np.array_equal(b.modules.links.force, s.modules.links.force, equal_nan=True)
        broke.append(bool(compute_metrics(s)["links_broken"]))
    assert any(broke), "the case the test is about: a limit the trials exceed"
    rows = trial_rows(spec, range(4))
    header = list(rows[0])
    data = np.array([[r[c] for c in header] for r in rows], float)
    assert [r["n_links_broken"] > 0 for r in rows] == broke
    bounded = bounded_mask(header, data, spec.threshold_m)
    assert not np.any(bounded & np.array(broke))
    summary = summarize(spec, header, data, "brittle")
    assert summary["trials_with_broken_link"] == sum(broke) and summary["bounded"] == int(bounded.sum())
    assert "n_links_broken" in METRIC_COLUMNS


# ---------------------------------------------------------------- the error as the robots measure it

def test_sensed_error_equals_the_true_one_without_sensors():
    m = compute_metrics(simulate(load_scenario("fig10").replace(duration_s=7.0)))  # speed noise: not a position error
    assert m["mean_pos_err_sensed_m"] == m["mean_pos_err_m"]
    assert m["mean_pos_err_sensed_after_5s_m"] == m["mean_pos_err_after_5s_m"]


def test_sensed_error_is_the_read_position_against_the_desired_one():
    sc = load_scenario("exp1-sensors").replace(duration_s=8.0)
    assert sc.sensors.latency_periods == 1 and sc.sensors.estimator_params is None
    run = simulate(sc)
    X, q_r, noise = run.modules.X, run.modules.logs["q_r"], drawn_noise(sc)[: run.n_steps]
    # what the controllers read at t_k: the state one period ago (the start at k = 0), plus the sensor error
    read = np.concatenate([X[:1], X[:-1]]) + noise
    sensed = np.hypot(read[..., 0] - q_r[..., 0], read[..., 1] - q_r[..., 1])
    after = run.t >= 5.0
    m = compute_metrics(run)
    assert m["mean_pos_err_sensed_m"] == pytest.approx(float(np.mean(sensed)), rel=1e-12)
    assert m["mean_pos_err_sensed_after_5s_m"] == pytest.approx(float(np.mean(sensed[after])), rel=1e-12)
    assert m["mean_pos_err_sensed_m"] != pytest.approx(m["mean_pos_err_m"], rel=1e-3)
