"""The deformation planner (issue 21, step 3), checked on straight corridors where the answer
has a closed form: lateral offsets are the slot's y, connector lengths follow from positions."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import pathlib

import numpy as np
import pytest

from vrs_symbolic.formation import load_formation
from vrs_symbolic.paths import Path
from vrs_symbolic.paths.corridor import Corridor
from vrs_symbolic.schedule import PlannerSettings, load_schedule, plan_passage
from vrs_symbolic.schedule.schedule import SlotSchedule

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: the closed forms below take a 0.05 m margin between footprints and walls
SET = PlannerSettings(margin_m=0.05)


def straight(length=40.0):
    return Path.from_waypoints([[0.0, 0.0], [length, 0.0]], ds=0.1)


def passage(width, a=15.0, b=25.0, length=40.0, offset=0.0):
    return Corridor.from_passages([{"s_start_m": a, "s_end_m": b, "width_m": width, "offset_m": offset}], length)


def check_schedule(schedule: SlotSchedule, formation, corridor, margin, samples):
    """Independent checks of a schedule: footprints inside, links at rest length, nominal outside."""
    r = formation.footprint_radius_m
    names = formation.names
    reach = float(np.max(np.hypot(*formation.slot_positions().T))) + r
    worst_wall, worst_link = math.inf, 0.0
    for s in samples:
        p = schedule.positions_at(s)
        # a straight path: a module at p is p[1] to the left of the line, at arc length s + p[0]
        for i in range(len(names)):
            clearance = min(corridor.left_at(s + p[i, 0]) - p[i, 1], corridor.right_at(s + p[i, 0]) + p[i, 1]) - r
            worst_wall = min(worst_wall, clearance)
        for link in formation.links:
            a, b = names.index(link.a), names.index(link.b)
            worst_link = max(worst_link, abs(math.dist(p[a], p[b]) - link.rest_length_m))
        for i in range(len(names)):
            for j in range(i):
                assert math.dist(p[i], p[j]) >= 2 * r - 1e-3, (s, names[i], names[j])
    return worst_wall, worst_link, reach


def test_arrow_folds_through_a_door_and_returns():
    fm = load_formation("arrow3-compact")
    corridor = passage(1.6)
    res = plan_passage(fm, straight(), corridor, v_vrs=1.0, v_module_max=4.0, settings=SET)
    assert res.feasible, res.message
    sched = res.schedule
    wall, link, _ = check_schedule(sched, fm, corridor, 0.05, np.linspace(0, 40, 801))
    # at the stations the margin is held; between them the splines stay within a few mm of it
    assert wall >= 0.05 - 5e-3
    assert link <= 5e-3  # connector length within 5 mm of its rest length, spline included
    assert sched.positions_at(2.0) == pytest.approx(fm.slot_positions(), abs=1e-9)
    assert sched.positions_at(38.0) == pytest.approx(fm.slot_positions(), abs=1e-9)
    # the arrow (1.73 m wide) did change shape inside
    p = sched.positions_at(20.0)
    assert np.ptp(p[:, 1]) + 2 * fm.footprint_radius_m <= 1.6 - 2 * 0.05 + 1e-6


def test_too_narrow_a_door_is_refused_with_the_missing_width():
    from vrs_symbolic.formation import Formation

    # one module: it needs 2 r + 2 margin = 0.7 m, the door has 0.5 m: 0.2 m are missing
    single = Formation(("solo",), (0.0,), (0.0,), name="solo")
    res = plan_passage(single, straight(), passage(0.5), v_vrs=1.0, v_module_max=4.0, settings=SET)
    assert not res.feasible and res.schedule is None
    assert 15.0 <= res.station_m <= 25.0  # inside the door
    assert res.missing_width_m == pytest.approx(0.2, abs=1e-4)
    assert "(0.500 m wide) lacks 0.200 m" in res.message


def test_arrow_refused_through_a_1m_door_by_at_most_the_symmetric_fold():
    fm = load_formation("arrow3-compact")
    res = plan_passage(fm, straight(), passage(1.0), v_vrs=1.0, v_module_max=4.0, settings=SET)
    assert not res.feasible
    # the symmetric fold (left and right 1.732 m behind the tip, 2 r + gap = 0.65 m apart) needs
    # 0.65 / 2 + r + margin = 0.675 m each side: 1.35 m; the relaxed NLP finds no worse a shape
    assert 0.0 < res.missing_width_m <= 0.35 + 1e-3


def test_schedule_file_round_trip(tmp_path):
    fm = load_formation("arrow3-compact")
    res = plan_passage(fm, straight(), passage(1.6), v_vrs=1.0, v_module_max=4.0, settings=SET)
    res.schedule.save(tmp_path / "slots.toml")
    back = load_schedule(tmp_path / "slots.toml")
    back.check_formation(fm)
    for s in (10.0, 17.3, 20.0, 30.0):
        assert np.array_equal(back.positions_at(s), res.schedule.positions_at(s))


def test_moving_slots_of_a_schedule_match_finite_differences():
    fm = load_formation("arrow3-compact")
    sched = plan_passage(fm, straight(), passage(1.6), v_vrs=1.0, v_module_max=4.0, settings=SET).schedule
    s, v, a, h = 14.0, 1.2, 0.1, 1e-4

    def polar(t):  # s(t) = s + v t + a t^2 / 2
        st = s + v * t + a * t * t / 2
        return sched.slots_at(st, v + a * t, a)

    mid = polar(0.0)
    fd1 = (polar(h)[:2] - polar(-h)[:2]) / (2 * h)
    fd2 = (polar(h)[:2] - 2 * mid[:2] + polar(-h)[:2]) / h**2
    assert mid[2:4] == pytest.approx(fd1, abs=1e-5)
    assert mid[4:6] == pytest.approx(fd2, abs=1e-3)


def test_speed_bound_is_held():
    fm = load_formation("arrow3-compact")
    settings = PlannerSettings(transition_m=2.0, margin_m=0.05)
    res = plan_passage(fm, straight(), passage(1.6), v_vrs=1.0, v_module_max=1.15, settings=settings)
    assert res.feasible, res.message
    s = np.linspace(5, 35, 3001)
    p = np.array([res.schedule.positions_at(x) for x in s])  # (S, N, 2)
    dp = np.gradient(p, s, axis=0)
    speed = np.hypot(1 + dp[..., 0], dp[..., 1])  # straight path, v_F = 1: eq (8) in the VRS frame
    assert speed.max() <= 1.15 + 0.01


def test_bad_planner_settings_are_named():
    with pytest.raises(ValueError, match="margin_m"):
        PlannerSettings(margin_m=-1.0)
    with pytest.raises(ValueError, match="v_module_max"):
        plan_passage(load_formation("arrow3-compact"), straight(), passage(1.6), v_vrs=1.0, v_module_max=0.0)


def _vrs(*args, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "vrs_symbolic.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


def _scenario(tmp_path, width):
    f = tmp_path / "door.toml"
    f.write_text(f'name = "door"\nformation = "arrow3-compact"\n[overrides.pursuit]\nv_max = 1.0\nv_min = 0.2\n'
                 f'[path]\nkind = "line"\nlength = 40.0\n'
                 f'[[passage]]\ns_start_m = 15.0\ns_end_m = 25.0\nwidth_m = {width}\n')
    return f


def test_cli_plan_writes_the_schedule(tmp_path):
    out = tmp_path / "slots.toml"
    r = _vrs("plan", str(_scenario(tmp_path, 1.6)), "--file", str(out), "--margin", "0.05", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert load_schedule(out).windows
    assert json.loads((tmp_path / "slots.plan.json").read_text())["feasible"] is True


@pytest.mark.slow
def test_cli_plan_writes_into_the_working_folder_by_default(tmp_path):
    """No --out: DIR/<scenario>-slots.toml of the working folder; an old --out FILE.toml is the file, with a
    deprecation line naming --file."""
    r = _vrs("plan", str(_scenario(tmp_path, 1.6)), "--margin", "0.05", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert load_schedule(tmp_path / "door-slots.toml").windows and (tmp_path / "door-slots.plan.json").is_file()
    r = _vrs("plan", str(_scenario(tmp_path, 1.6)), "--margin", "0.05", "--out", "old.toml", cwd=tmp_path)
    assert r.returncode == 0 and (tmp_path / "old.toml").is_file()
    assert r.stderr.strip().splitlines()[0].startswith("vrs plan: warning: --out old.toml") and "--file" in r.stderr


def test_cli_plan_infeasible_exits_1_with_evidence(tmp_path):
    out = tmp_path / "slots.toml"
    r = _vrs("plan", str(_scenario(tmp_path, 1.0)), "--file", str(out), "--margin", "0.05", cwd=tmp_path)
    assert r.returncode == 1
    assert len(r.stderr.strip().splitlines()) == 1 and "lacks" in r.stderr
    ev = json.loads((tmp_path / "slots.plan.json").read_text())
    assert ev["feasible"] is False and 0.0 < ev["missing_width_m"] <= 0.35 + 1e-3
    assert not out.exists()


@pytest.mark.slow
def test_cross9_through_sixty_percent_of_its_width():
    fm = load_formation("cross9")
    width = 0.6 * (4.0 + 2 * fm.footprint_radius_m)
    corridor = passage(width, 15.0, 30.0, 50.0)
    res = plan_passage(fm, straight(50.0), corridor, v_vrs=1.0, v_module_max=4.0, settings=SET)
    assert res.feasible, res.message
    wall, link, _ = check_schedule(res.schedule, fm, corridor, 0.05, np.linspace(0, 50, 1001))
    assert wall >= 0.05 - 5e-3 and link <= 5e-3


def test_joint_limits_are_held_and_can_make_a_door_infeasible():
    import dataclasses

    fm = load_formation("arrow3-compact")
    limit = 0.25
    limited = dataclasses.replace(fm, links=tuple(dataclasses.replace(k, joint_limit_rad=limit) for k in fm.links))
    nominal = fm.slot_positions()
    # a wide enough door: the connectors turn, but never beyond the limit (checked at the stations)
    res = plan_passage(limited, straight(), passage(2.0), v_vrs=1.0, v_module_max=4.0, settings=SET)
    assert res.feasible, res.message
    w = res.schedule.windows[0]
    for link in fm.links:
        a, b = fm.names.index(link.a), fm.names.index(link.b)
        d_nom = nominal[b] - nominal[a]
        d = np.stack([w.x[b] - w.x[a], w.y[b] - w.y[a]], axis=1)
        turn = np.arccos(np.clip(d @ d_nom / (np.linalg.norm(d, axis=1) * np.linalg.norm(d_nom)), -1, 1))
        assert turn.max() <= limit + 1e-6
        assert turn.max() > 0.05  # it did use the joints
    # closed form: a connector of 1.732 m at 30 deg from the axis turned by at most 0.25 rad keeps a
    # wing 1.732 sin(pi/6 - 0.25) = 0.468 m off the tip's line, so the arrow needs at least
    # 2 (0.468 + r + margin) = 1.636 m > 1.6 m; free joints fold it further
    assert plan_passage(fm, straight(), passage(1.6), v_vrs=1.0, v_module_max=4.0, settings=SET).feasible
    refused = plan_passage(limited, straight(), passage(1.6), v_vrs=1.0, v_module_max=4.0, settings=SET)
    assert not refused.feasible
    # the free-joint shape that fits turns a connector beyond 0.25 rad: the answer names the excess
    assert refused.missing_joint_travel_rad is not None and refused.missing_joint_travel_rad > 0
    assert "joint limits lack" in refused.message
    # the missing width closes the same gap: 1.6 m + missing >= 1.636 m (the closed form above)
    assert 1.6 + refused.missing_width_m >= 1.636 - 1e-3


def test_joint_limit_key_is_read_and_checked(tmp_path):
    from vrs_symbolic.formation import Formation

    data = {"slot": [{"name": "a", "l": 0, "theta": 0}, {"name": "b", "l": 1, "theta": 0}],
            "link": [{"a": "a", "b": "b", "stiffness_n_per_m": 1e4, "damping_ns_per_m": 100, "joint_limit_rad": 0.3}]}
    fm = Formation.from_dict(data)
    assert fm.links[0].joint_limit_rad == 0.3
    assert Formation.from_dict({**data, "name": "x"}).to_toml().count("joint_limit_rad = 0.3") == 1
    data["link"][0]["joint_limit_rad"] = -1
    with pytest.raises(ValueError, match="joint_limit_rad"):
        Formation.from_dict(data)


def test_verify_schedule_checks_the_module_references(tmp_path):
    from vrs_symbolic.params import load_gains
    from vrs_symbolic.verify.slot_schedule import check_schedule

    fm = load_formation("arrow3-compact")
    sched = plan_passage(fm, straight(), passage(1.6), v_vrs=1.0, v_module_max=4.0, settings=SET).schedule
    res = check_schedule(sched, load_gains("paper"), 10.0)
    # independent: on a straight path at 1 m/s, v_r = |(1 + dx/ds, dy/ds)| from finite differences of the slots
    s = np.linspace(sched.windows[0].s_start, sched.windows[0].s_end, 4001)
    p = np.array([sched.positions_at(x) for x in s])
    dp = np.gradient(p, s, axis=0)
    assert res["v_r_max_mps"] == pytest.approx(np.hypot(1 + dp[..., 0], dp[..., 1]).max(), abs=0.01)
    assert res["ok"] and res["rho_max"] < 1.0
    # at 1 Hz the same references leave the sampled loop's stable range (bound 2 K_th / (K_y T) = 0.5 m/s)
    slow = check_schedule(sched, load_gains("paper"), 1.0)
    assert not slow["ok"]
    out = tmp_path / "slots.toml"
    sched.save(out)
    r = _vrs("verify", "--schedule", str(out), "--rate", "1", cwd=tmp_path)
    assert r.returncode == 1 and "VIOLATION" in r.stdout


@pytest.mark.skipif(not (__import__("shutil").which("cc") or __import__("shutil").which("gcc")), reason="needs a C compiler")
def test_schedule_interpolation_exports_to_c_with_parity(tmp_path):
    out = tmp_path / "slots.toml"
    r = _vrs("plan", str(_scenario(tmp_path, 1.6)), "--file", str(out), "--margin", "0.05", "--export-c",
             str(tmp_path / "c"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "max |C - CasADi| = 0" in r.stdout
    sched = load_schedule(out)
    K = len(sched.windows[0].stations)
    assert (tmp_path / "c" / f"vrs_scheduled_slot_k{K}.c").is_file()
    data = (tmp_path / "c" / "vrs_schedule_data.c").read_text()
    # the data file holds the breaks the schedule file has, to the last digit
    assert repr(float(sched.windows[0].stations[1])) in data
