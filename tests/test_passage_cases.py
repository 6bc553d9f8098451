"""Cases the passage toolkit was never tuned on (issue 21): an unlinked formation, other corridors
and formations on another path, and a sharp corner the VRS cuts (refused, not run through a wall).
Checked against geometry computed here (distances to the path polyline), not the metrics' own code."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from vrs_symbolic.formation import load_formation
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.paths import Path
from vrs_symbolic.paths.corridor import Corridor
from vrs_symbolic.scenarios import Scenario, load_scenario
from vrs_symbolic.schedule import PlannerSettings, plan_passage
from vrs_symbolic.sim import simulate

EIGHT = {"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1}


def _nearest(path, points):
    """(arc length, distance) of each point's nearest sample of the path (every 5 mm)."""
    s = np.linspace(0.0, path.length, int(path.length / 0.005) + 1)
    xy = path.point_at(s)
    out_s, out_d = [], []
    for p in np.reshape(points, (-1, 2)):
        d = np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1])
        j = int(np.argmin(d))
        out_s.append(s[j])
        out_d.append(d[j])
    return np.array(out_s), np.array(out_d)


def _eight(formation, passage, duration=60.0):
    return Scenario.from_dict({"name": f"{formation}-eight", "formation": formation, "duration_s": duration,
                               "gains": "paper", "path": EIGHT, "vrs": {"initial_pose": [0.0, 0.0, 0.0]},
                               "overrides": {"pursuit": {"v_max": 1.0, "v_min": 0.2}}, "passage": [passage],
                               "formation_schedule": {"plan": True, "margin_m": 0.1}})


def test_an_unlinked_formation_is_planned_without_connector_constraints():
    fm = load_formation("arrow3")  # l = 5 m, no [[link]]: 8.7 m wide with its footprints
    assert not fm.links
    path = Path.from_waypoints([[0.0, 0.0], [80.0, 0.0]], ds=0.1)
    door = Corridor.from_passages([{"s_start_m": 35.0, "s_end_m": 45.0, "width_m": 1.2}], 80.0)
    res = plan_passage(fm, path, door, v_vrs=1.0, v_module_max=4.0,
                       settings=PlannerSettings(margin_m=0.1, transition_m=10.0))
    assert res.feasible, res.message
    r = fm.footprint_radius_m
    nominal = fm.slot_positions()
    gaps = []
    for s in np.arange(20.0, 60.0, 0.1):
        p = res.schedule.positions_at(s)
        # a straight path: a slot at (x, y) is beside the door when 35 <= s + x <= 45, |y| off the line
        beside = (s + p[:, 0] >= 35.0) & (s + p[:, 0] <= 45.0)
        # inside the walls; the margin held at the stations, to the splines' overshoot between them
        assert np.all(np.abs(p[beside, 1]) + r <= 0.6 - 0.1 + 1e-3), s
        for i in range(3):
            for j in range(i):
                assert math.dist(p[i], p[j]) >= 2 * r - 1e-6, s
        gaps.append(math.dist(p[1], p[2]))
    # nothing holds the wings 8.66 m apart: they close up to pass, and open again after
    assert min(gaps) < 1.0 and gaps[0] == pytest.approx(math.dist(nominal[1], nominal[2]))
    # a door narrower than one footprint and its margins: the width missing in closed form, 2 r + 2 m - w
    narrow = Corridor.from_passages([{"s_start_m": 35.0, "s_end_m": 45.0, "width_m": 0.5}], 80.0)
    refused = plan_passage(fm, path, narrow, v_vrs=1.0, v_module_max=4.0, settings=PlannerSettings(margin_m=0.1))
    assert not refused.feasible and refused.missing_width_m == pytest.approx(2 * r + 2 * 0.1 - 0.5, abs=1e-3)
    assert "unlinked" in refused.message and refused.station_m == pytest.approx(35.0, abs=0.1)


def test_an_unlinked_schedule_runs_in_a_campaign_batch_as_in_its_own_run():
    """The unlinked loop runs the schedule (tests/test_unlinked_schedule.py); the campaign's batch of
    trials (one mapped moving-slot period) gives each trial its own run's numbers."""
    from vrs_symbolic.campaign.trials import simulate_trials
    from vrs_symbolic.params import load_gains

    sc = Scenario.from_dict({"name": "unlinked-door", "formation": "arrow3", "duration_s": 20.0,
                             "path": {"kind": "line", "length": 80.0}, "noise": {"speed_uniform_mps": 0.05},
                             "passage": [{"s_start_m": 35.0, "s_end_m": 45.0, "width_m": 3.0}],
                             "formation_schedule": {"plan": True, "margin_m": 0.1, "transition_m": 10.0}})
    gs = load_gains(sc.gains)
    runs = [(sc, gs), (sc.replace(seed=sc.seed + 1), gs)]
    batch = simulate_trials(runs)
    for (one, _), res in zip(runs, batch):
        alone = simulate(one)
        assert "schedule" in res.extra and res.modules.links is None
        assert np.array_equal(res.modules.X, alone.modules.X) and np.array_equal(res.modules.logs["q_r"],
                                                                                 alone.modules.logs["q_r"])
    assert not np.array_equal(batch[0].modules.X, batch[1].modules.X)  # the seeds differ


@pytest.mark.parametrize("formation, passage", [
    ("parallel2", {"s_start_m": 30.0, "s_end_m": 38.0, "width_m": 1.2}),  # 1.6 m wide: the pair turns into a column
    ("arrow3-compact", {"s_start_m": 25.0, "s_end_m": 40.0, "width_m": 1.8, "offset_m": 0.3}),  # off-centre, curved
])
def test_other_formations_through_other_corridors_on_the_figure_eight(formation, passage):
    result = simulate(_eight(formation, passage))
    m = compute_metrics(result)
    assert not m["diverged"]
    assert m["transition_link_stretch_max_m"] <= 0.010 and m["transition_mean_pos_err_m"] <= 0.06
    assert m["corridor_min_clearance_m"] >= 0.0 and m["corridor_violation_s"] == 0.0
    # independently: every footprint whose centre is beside the passage is inside the walls
    n = result.modules.k_end
    near = np.flatnonzero((result.vrs["s"][:n] >= passage["s_start_m"] - 3) & (result.vrs["s"][:n] <= passage["s_end_m"] + 3))
    X = result.modules.X[near, :, :2].reshape(-1, 2)
    s, d = _nearest(result.path, X)
    beside = (s >= passage["s_start_m"]) & (s <= passage["s_end_m"])
    assert beside.sum() > 100
    r = result.formation.footprint_radius_m
    half, off = passage["width_m"] / 2, passage.get("offset_m", 0.0)
    # unsigned distances: the wall nearer to the line (half - |offset|) bounds both sides
    assert np.all(d[beside] + r <= half + abs(off) + 0.01)
    if off == 0.0:
        assert np.all(d[beside] + r <= half + 0.01)
        assert min(half - d[beside] - r) == pytest.approx(m["corridor_min_clearance_m"], abs=0.03)


def test_a_sharp_corner_the_vrs_cuts_is_refused_before_the_modules_run():
    """exp1's path turns by 135 deg at a point (s = 13.7 m); pure pursuit cuts it by more than half
    of a 1.3 m passage there: the module references would cross a wall, so the run is refused."""
    base = load_scenario("exp1")
    sc = base.replace(name="exp1-door", passages=({"s_start_m": 12.0, "s_end_m": 16.0, "width_m": 1.3},),
                      formation_schedule={"plan": True, "margin_m": 0.1})
    with pytest.raises(ValueError, match="leave the corridor") as info:
        simulate(sc)
    msg = str(info.value)
    t = float(re.search(r"at t = (\d+\.\d) s", msg).group(1))
    off = float(re.search(r"the VRS (\d+\.\d+) m off its path", msg).group(1))
    assert "cuts this corner" in msg and "past a wall" in msg
    # the VRS alone (exp1 without the passage: the same VRS, it is not slowed): off the path there by as much
    free = simulate(base, duration_s=t + 0.5)
    k = int(round(t / base.dt))
    _, d = _nearest(free.path, [[free.vrs["x"][k], free.vrs["y"][k]]])
    assert d[0] == pytest.approx(off, abs=0.03) and off > 0.65 - 0.3  # past the wall less a footprint


def test_vrs_plan_warns_that_the_scenario_vrs_cuts_the_corner(tmp_path, capsys):
    """The schedule itself is sound (for a VRS on the path): vrs plan writes it, exit 0, and says on
    stderr that the scenario's VRS will take a reference through a wall (vrs simulate refuses it)."""
    import json

    from helpers import vrs

    sc = tmp_path / "corner.toml"
    sc.write_text('base = "exp1"\nname = "exp1-door"\n[[passage]]\ns_start_m = 12.0\ns_end_m = 16.0\nwidth_m = 1.3\n'
                  '[formation_schedule]\nplan = true\nmargin_m = 0.1\n')
    code, out, err = vrs(capsys, "plan", sc, "--file", tmp_path / "slots.toml", "--margin", "0.1")
    assert code == 0, err
    assert "warning" in err and "past a wall" in err and "vrs simulate refuses" in err
    evidence = json.loads((tmp_path / "slots.plan.json").read_text())
    found = next(w["vrs_reference_clearance"] for w in evidence["windows"] if "vrs_reference_clearance" in w)
    assert found["clearance_m"] < 0 and 11.0 < found["s_m"] < 16.0
    # the shipped door on exp2's S path: no warning
    code, out, err = vrs(capsys, "plan", "passage-arrow3", "--out", tmp_path)
    assert code == 0 and "warning" not in err
    assert (tmp_path / "passage-arrow3-slots.toml").is_file() and (tmp_path / "passage-arrow3-slots.plan.json").is_file()
