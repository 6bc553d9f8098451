"""The run plan (issue 22, item 1): built once by plan_run, frozen, and what every run replays.

The equalities here compare two code paths that must agree bit for bit (simulate's and a plan's
replay, a campaign's batch and a single run); the numbers themselves are checked elsewhere
against independent references (test_sim, test_campaign).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import RateAwareOptions, load_gains
from vrs_symbolic.sim import RunPlan, law_options, plan_loop, plan_run, run_plan, simulate


def _same_run(a, b) -> None:
    """Two SimResults hold the same numbers, bit for bit (their wall times aside)."""
    assert a.vrs.data.keys() == b.vrs.data.keys()
    for key in a.vrs.data:
        assert np.array_equal(a.vrs[key], b.vrs[key]), key
    assert (a.modules is None) == (b.modules is None)
    if a.modules is not None:
        assert np.array_equal(a.modules.X, b.modules.X)
        assert np.array_equal(a.modules.X_end, b.modules.X_end)
        assert a.modules.k_end == b.modules.k_end
        assert a.modules.logs.keys() == b.modules.logs.keys()
        for key in a.modules.logs:
            assert np.array_equal(a.modules.logs[key], b.modules.logs[key]), key
        assert (a.modules.links is None) == (b.modules.links is None)
    ma, mb = compute_metrics(a), compute_metrics(b)
    ma.pop("wall_time_s"), mb.pop("wall_time_s")
    assert ma == mb


def test_a_plan_is_frozen():
    plan = plan_run("fig10", duration_s=2.0)
    for name in ("linked", "law_options", "links", "scenario"):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(plan, name, None)


def test_the_plan_holds_what_the_run_resolved():
    plan = plan_run("fig10", duration_s=2.0, plant_rate_hz=500.0)
    assert isinstance(plan, RunPlan)
    assert plan.linked and plan.admittance_on and plan.formation.name == "cross9"
    assert plan.scenario.duration_s == 2.0 and plan.duration_source == "duration_s"
    assert plan.substeps == 50 and plan.dt == pytest.approx(0.1)  # 500 Hz plant under fig10's 10 Hz control
    assert len(plan.links.pairs) == plan.formation.n_links
    off = plan_run("fig10", duration_s=2.0, links=False)
    assert not off.linked and off.links is None and off.facts["links"]["enabled"] is False
    assert plan_run("fig6").law_options is None  # VRS only: no module law to run


@pytest.mark.parametrize("scenario, linked", [("exp1", True), ("fig9", False)])
def test_simulate_is_run_plan_of_plan_run_bit_for_bit(scenario, linked):
    kw = {"duration_s": 4.0, "seed": 3}
    plan = plan_run(scenario, **kw)
    assert plan.linked is linked
    _same_run(simulate(scenario, **kw), run_plan(plan))
    # a plan runs again to the same numbers (nothing in it is consumed by a run)
    _same_run(run_plan(plan), run_plan(plan))


def test_a_campaign_trial_from_its_plan_is_the_simulate_of_its_variation():
    from vrs_symbolic.campaign.trials import CampaignSpec, simulate_trials, trial_inputs, trial_plan

    spec = CampaignSpec("fig10", 3, vary="mass=0.3,offset_m=0.2,link_stiffness=0.3", seed=5, duration_s=3.0)
    sc, gs, _ = trial_inputs(spec, 2)
    batched = simulate_trials([trial_plan(spec, 1), trial_plan(spec, 2)])
    assert batched[1].plan.linked
    _same_run(batched[1], simulate(sc, gains=gs))


@pytest.mark.parametrize("kwargs, needle", [
    ({"seed": -1}, "seed: expected an integer >= 0"),
    ({"seed": 1.5}, "seed: expected an integer >= 0"),
    ({"links": "yes"}, "links: expected True, False or None"),
    ({"admittance": "on"}, "admittance: expected True, False or None"),
    ({"duration_s": "long"}, "duration_s: expected a number"),
    ({"control_rate_hz": [10]}, "control_rate_hz: expected a number"),
    ({"gains": 3}, "gains: expected a GainSet"),
    ({"formation": 3}, "formation: expected a Formation"),
    ({"path": "track.csv"}, "path: expected a vrs_symbolic.paths.Path"),
])
def test_plan_run_refuses_bad_arguments_naming_them(kwargs, needle):
    with pytest.raises((TypeError, ValueError), match=needle):
        plan_run("fig10", **kwargs)


def test_plan_run_refuses_switches_that_would_do_nothing():
    with pytest.raises(ValueError, match="links: True, but the scenario has no formation"):
        plan_run("fig6", links=True)
    with pytest.raises(ValueError, match="admittance: True, but links=False"):
        plan_run("fig10", links=False, admittance=True)


def test_run_plan_takes_a_plan_only():
    with pytest.raises(TypeError, match="plan: expected a RunPlan"):
        run_plan("fig6")
    with pytest.raises(ValueError, match="module_loop: expected one of"):
        run_plan(plan_run("fig6"), module_loop="loop")


def test_readings_name_the_switches_that_ran():
    plain = plan_run("fig9")
    assert "rate_aware" not in plain.readings and "robust" not in plain.readings  # shipped runs: as before
    assert plain.readings["controller"] == "vrs_asmc" and plain.readings["omega_r"] == plain.scenario.law.omega_r
    gs = load_gains("paper").with_rate_aware(RateAwareOptions(anti_windup=True, speed_cap=True))
    ran = plan_run("fig9", gains=gs).readings
    assert ran["rate_aware"] == ["anti_windup", "speed_cap"]
    # the speed cap acts on the VRS of a formation only: a VRS-only run records none
    assert "rate_aware" not in plan_run("fig6", gains=gs).readings


def test_a_tuning_case_is_built_from_the_plan_of_its_run():
    from vrs_symbolic.tune.objective import build_case

    case = build_case("fig10", seed=2)
    plan = case.plan
    assert plan.linked and case.linked and case.links is plan.links and case.options is plan.law_options
    assert case.admittance_on is plan.admittance_on and case.seed == plan.run_seed == 2
    # the case's drive is the one run_plan of the same plan steps on
    res = run_plan(plan)
    assert np.array_equal(case.vrs_pose, res.vrs.pose) and np.array_equal(case.X0, res.modules.X[0])
    assert build_case("fig10", links=False).plan.links is None


def test_only_the_plan_resolves_a_run():
    # scenario + gains + path + formation are resolved in sim/plan.py alone: everyone else takes a plan
    import vrs_symbolic

    root = Path(vrs_symbolic.__file__).parent
    callers = sorted(str(f.relative_to(root)) for f in root.rglob("*.py")
                     if f.name != "plan.py" and "resolve_inputs(" in f.read_text(encoding="utf-8"))
    assert callers == []
    plan = plan_loop("fig10")
    assert plan.inputs == (plan.scenario, plan.gains, plan.path, plan.formation)
    assert plan.corridor is None and plan.schedule is None and plan.law_options == law_options(plan.scenario, plan.gains)


def test_the_plans_drive_is_the_runs():
    plan = plan_run("exp1", duration_s=6.0)
    run = run_plan(plan)
    drive = plan.drive()
    np.testing.assert_array_equal(drive.vrs.pose, run.vrs.pose)
    np.testing.assert_array_equal(drive.X0, run.modules.X[0])  # the modules start where the drive says
    _same_run(run_plan(plan, drive=drive), run)  # the drive run_plan takes by default
