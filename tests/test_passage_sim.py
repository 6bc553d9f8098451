"""Simulating through a passage (issue 21, step 4): the linked loop runs the planned slot
schedule; the corridor metrics are checked against the geometry of a straight corridor."""

from __future__ import annotations

import numpy as np
import pytest

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.scenarios import Scenario
from vrs_symbolic.sim import simulate

HALF_WIDTH = 0.8  # a door 1.6 m wide on a straight path along x


def door(**schedule):
    data = {"name": "door", "formation": "arrow3-compact", "duration_s": 30.0, "gains": "paper",
            "path": {"kind": "line", "length": 30.0},
            "overrides": {"pursuit": {"v_max": 1.0, "v_min": 0.2}},
            "passage": [{"s_start_m": 12.0, "s_end_m": 14.0, "width_m": 2 * HALF_WIDTH}]}
    if schedule:
        data["formation_schedule"] = schedule
    return Scenario.from_dict(data)


def test_a_formation_wider_than_the_door_is_refused_without_a_schedule():
    with pytest.raises(ValueError, match=r"does not fit the corridor: at s = 1\d\.\d\d m.*formation_schedule"):
        simulate(door())


def test_the_planned_schedule_takes_the_arrow_through_the_door():
    result = simulate(door(plan=True, margin_m=0.1))
    m = compute_metrics(result)
    assert not m["diverged"]
    # independent reference: the path is the x axis, so a footprint's clearance is the half width
    # minus |y| minus its radius, wherever its centre is beside the door (12 <= x <= 14)
    X = result.modules.X[:, :, :2]
    r = result.formation.footprint_radius_m
    beside = (X[..., 0] >= 12.0) & (X[..., 0] <= 14.0)
    clearance = HALF_WIDTH - np.abs(X[..., 1][beside]) - r
    assert m["corridor_min_clearance_m"] == pytest.approx(clearance.min(), abs=0.02)
    assert m["corridor_min_clearance_m"] >= 0.0 and m["corridor_violation_s"] == 0.0
    assert m["transition_link_stretch_max_m"] <= 0.010
    assert m["transition_mean_pos_err_m"] <= 0.06
    # without the schedule the wings (y = +-0.87 m) would reach past the walls; with it they were inside
    assert np.abs(X[..., 1][beside]).max() <= HALF_WIDTH - r
    from vrs_symbolic.plots import passage_figure, result_figures

    figures = result_figures(result)
    assert "passage" in figures
    # the walls drawn are the door's: two lines at y = +-0.8 over 12 <= x <= 14
    ax = passage_figure(result).axes[0]
    walls = [ln.get_ydata() for ln in ax.get_lines() if ln.get_linewidth() == 2.0]
    assert sorted(round(float(np.nanmean(w)), 6) for w in walls) == [-HALF_WIDTH, HALF_WIDTH]
    import matplotlib.pyplot as plt

    plt.close("all")


def test_no_corridor_gives_null_passage_metrics():
    sc = Scenario.from_dict({"name": "free", "formation": "arrow3-compact", "duration_s": 2.0,
                             "path": {"kind": "line", "length": 30.0}})
    m = compute_metrics(simulate(sc))
    for key in ("corridor_min_clearance_m", "corridor_violation_s", "transition_mean_pos_err_m",
                "transition_link_stretch_max_m"):
        assert m[key] is None


def test_a_campaign_trial_through_the_door_is_its_single_run():
    from vrs_symbolic.campaign.trials import simulate_trials
    from vrs_symbolic.params import load_gains

    sc = door(plan=True, margin_m=0.1).replace(duration_s=22.0)
    single = simulate(sc)
    batched = simulate_trials([(sc, load_gains("paper"))])[0]
    assert np.array_equal(batched.modules.X, single.modules.X)
    a, b = compute_metrics(batched), compute_metrics(single)
    assert a["corridor_min_clearance_m"] == b["corridor_min_clearance_m"] is not None


def test_the_tuner_refuses_a_passage_scenario():
    from vrs_symbolic.schedule.run import refuse_passages
    from vrs_symbolic.tune.objective import build_case

    refuse_passages(Scenario.from_dict({"name": "free", "path": {"kind": "line", "length": 3.0}}), "the tuner")
    with pytest.raises(ValueError, match="the tuner runs the fixed formation only"):
        build_case(door(plan=True))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["passage-cross9", "passage-arrow3", "passage-arrow3-unlinked"])
def test_shipped_passage_scenarios_meet_their_targets(name):
    from vrs_symbolic.scenarios import load_scenario

    sc = load_scenario(name)
    m = compute_metrics(simulate(sc))
    for claim in sc.claims:
        measured = m[claim.metric]
        assert claim.holds(float(measured)), (claim.text, measured)


def test_run_folder_has_the_walls_for_the_animation(tmp_path):
    from vrs_symbolic.animate import read_run
    from vrs_symbolic.runner import write_outputs

    result = simulate(door(plan=True, margin_m=0.1).replace(duration_s=3.0))
    write_outputs(result, tmp_path, plots=False)
    left, right = read_run(tmp_path).walls
    inside = ~np.isnan(left[:, 0])
    # the door's walls, independent of the run: x in [12, 14], y = +-0.8 on the straight path
    assert left[inside, 0].min() == pytest.approx(12.0, abs=0.3) and left[inside, 0].max() == pytest.approx(14.0, abs=0.3)
    assert left[inside, 1] == pytest.approx(HALF_WIDTH) and right[inside, 1] == pytest.approx(-HALF_WIDTH)


def test_a_fast_vrs_is_slowed_through_the_door():
    data = {"name": "fast-door", "formation": "arrow3-compact", "duration_s": 25.0, "gains": "paper",
            "path": {"kind": "line", "length": 60.0},
            "overrides": {"pursuit": {"v_max": 3.0, "v_min": 0.2}},
            "passage": [{"s_start_m": 30.0, "s_end_m": 32.0, "width_m": 2 * HALF_WIDTH}],
            "formation_schedule": {"plan": True, "margin_m": 0.1}}
    result = simulate(Scenario.from_dict(data))
    sched = result.extra["schedule"]
    w = sched.windows[0]
    # 3 m/s is above half the module speed bound (0.8 x 5 m/s at 10 Hz): the window runs at 2 m/s
    assert sched.meta["vrs_slowed"] and w.vrs_speed_mps == pytest.approx(2.0)
    v, s = result.vrs["v"], result.vrs["s"]
    inside = (s >= w.s_start) & (s <= w.s_end)
    assert inside.any() and v[inside].max() <= 2.0 + 0.05  # the VRS's own log, not the planner's
    assert v[s < w.s_start - 10].max() > 2.5  # and it was fast before
    m = compute_metrics(result)
    assert m["corridor_min_clearance_m"] >= 0.0 and not m["diverged"]
