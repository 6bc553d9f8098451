"""Tests of the robust tuner (``vrs tune --robust``, issue 20 point 4) and of tuning's own
verification (``vrs tune`` runs ``vrs verify`` on its result, ``vrs verify --scenario``; issue 26
point 2).

References are independent of the code under test: the campaign's own trial inputs and trial rows
(``vrs campaign``'s path), numpy's quantile, the uncertainty check's closed-form rate condition
recomputed by hand, and the module references logged by an exact simulation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vrs_symbolic.campaign.trials import CampaignSpec, trial_inputs, trial_rows
from vrs_symbolic.params import load_gains
from vrs_symbolic.tune.robust import (RobustSpec, RobustTrials, TrialOutcomes, UncertaintyConstraint,
                                      outcomes_from_metrics, robust_value)

VARY = "mass=0.3,inertia=0.3,resistance=0.4"


def _cli(argv, monkeypatch, command):
    from vrs_symbolic import cli

    monkeypatch.setattr(cli, "COMMANDS", {command: cli.COMMANDS[command]})
    return cli.main(argv)


# ---- the statistic --------------------------------------------------------------------------


def _outcomes(mean, max_, diverged=None, broken=None, threshold=0.5):
    n = len(mean)
    diverged = np.zeros(n, bool) if diverged is None else np.asarray(diverged, bool)
    broken = np.zeros(n, bool) if broken is None else np.asarray(broken, bool)
    mean = np.where(diverged, math.inf, np.asarray(mean, float))
    max_ = np.where(diverged, math.inf, np.asarray(max_, float))
    return TrialOutcomes(mean, max_, diverged, broken, ~diverged & (max_ < threshold) & ~broken)


def test_quantile_objective_is_numpys_linear_quantile():
    rng = np.random.default_rng(4)
    mean = rng.uniform(0.01, 0.3, 16)
    o = _outcomes(mean, 2 * mean)
    for q in (0.5, 0.9, 1.0):
        assert robust_value(o, RobustSpec(quantile=q)) == pytest.approx(np.quantile(mean, q), rel=1e-14)


def test_quantile_counts_a_diverged_trial_as_infinite():
    mean = np.linspace(0.1, 1.0, 10)
    one = _outcomes(mean, mean, diverged=[False] * 9 + [True])
    # p90 of 10 values interpolates between the 9th and the 10th: infinite once the 10th diverged
    assert robust_value(one, RobustSpec(quantile=0.9)) == math.inf
    # p80 sits between the 8th and the 9th (both finite)
    assert robust_value(one, RobustSpec(quantile=0.8)) == pytest.approx(np.quantile(mean, 0.8), rel=1e-14)


def test_bounded_objective_counts_trials_and_breaks_ties_below_one_trial():
    mean = np.array([0.05, 0.1, 0.2, 0.3])
    max_ = np.array([0.2, 0.4, 0.6, 0.45])  # the third is not bounded (0.6 >= 0.5)
    o = _outcomes(mean, max_, broken=[False, False, False, True])  # nor is the fourth (a link broke)
    spec = RobustSpec(objective="bounded", threshold_m=0.5, trials=4)
    q = np.quantile(mean, 0.9)
    assert robust_value(o, spec) == pytest.approx(0.5 + min(q, 0.5) / 0.5 / 40, rel=1e-14)
    # one more bounded trial always wins, whatever the quantile
    better = _outcomes(mean * 3, np.array([0.2, 0.4, 0.3, 0.45]), broken=[False, False, False, True])
    assert robust_value(better, spec) < robust_value(o, spec)


@pytest.mark.parametrize("kwargs, word", [({"trials": 0}, "trials"), ({"quantile": 1.5}, "quantile"),
                                          ({"objective": "p50"}, "objective"), ({"threshold_m": -1}, "threshold_m"),
                                          ({"campaign_seed": -1}, "campaign_seed"), ({"duration_s": 3.0}, "duration_s"),
                                          ({"vary": "mass=0.3,foo=1"}, "foo")])
def test_robust_spec_refuses_bad_input_naming_it(kwargs, word):
    with pytest.raises(ValueError, match=word):
        RobustSpec(**kwargs)


# ---- the draws are the campaign's (common random numbers) -----------------------------------


def test_trials_are_the_campaigns_trials(paper_gains):
    spec = RobustSpec(vary=VARY + ",offset_m=0.2", trials=3, campaign_seed=5)
    runs = RobustTrials("fig10", paper_gains, spec).runs(paper_gains)
    campaign = CampaignSpec("fig10", trials=3, vary=VARY + ",offset_m=0.2", seed=5, gains="paper")
    for k, (sc, gs) in enumerate(runs):
        sc_c, gs_c, _ = trial_inputs(campaign, k)
        assert sc.seed == sc_c.seed
        np.testing.assert_array_equal(np.array(sc.module_initial_poses), np.array(sc_c.module_initial_poses))
        assert gs.plant == gs_c.plant and gs.module == gs_c.module
    # the draws differ between trials (a test of the test: the plants are really varied)
    assert len({r[1].plant.mass_scale for r in runs}) == 3


def test_outcomes_are_the_campaigns_rows(paper_gains):
    spec = RobustSpec(vary=VARY, trials=2, duration_s=6.0, campaign_seed=1)
    got = RobustTrials("fig10", paper_gains, spec).outcomes(paper_gains, spec.duration_s)
    rows = trial_rows(CampaignSpec("fig10", trials=2, vary=VARY, seed=1, gains="paper", duration_s=6.0), [0, 1])
    np.testing.assert_allclose(got.mean_err, [r["mean_pos_err_after_5s_m"] for r in rows], rtol=1e-12)
    np.testing.assert_allclose(got.max_err, [r["max_pos_err_after_5s_m"] for r in rows], rtol=1e-12)


def test_outcomes_from_metrics_bounded_as_the_campaign():
    metrics = [dict(diverged=False, mean_pos_err_after_5s_m=0.1, max_pos_err_after_5s_m=0.2, links_broken=[]),
               dict(diverged=False, mean_pos_err_after_5s_m=0.1, max_pos_err_after_5s_m=0.2, links_broken=["a-b"]),
               dict(diverged=True, mean_pos_err_after_5s_m=None, max_pos_err_after_5s_m=None, links_broken=None),
               dict(diverged=False, mean_pos_err_after_5s_m=0.3, max_pos_err_after_5s_m=0.5, links_broken=None)]
    o = outcomes_from_metrics(metrics, 0.5)
    assert o.bounded.tolist() == [True, False, False, False]
    assert o.mean_err[2] == math.inf and o.bounded_fraction == 0.25


# ---- the uncertainty check as a constraint ---------------------------------------------------


def _constraint(gains, params):
    from vrs_symbolic.tune.evaluate import reference_region
    from vrs_symbolic.verify.inputs import OperatingRegion

    seen = reference_region("fig10", gains)
    region = OperatingRegion(vr_max=seen.vr_max_mps, omega_r_max=seen.omega_r_max_radps)

    def gain_set_of(theta):
        return gains.with_module_gains(**dict(zip(params, np.exp(theta).tolist())))

    return UncertaintyConstraint(gain_set_of, "fig10", RobustSpec(vary=VARY), seen.rate_hz, region, 5000)


@pytest.mark.slow
def test_uncertainty_constraint_moves_the_start_until_the_set_is_covered(paper_gains):
    params = ("gamma", "eps_v", "eps_w")
    con = _constraint(paper_gains, params)
    theta0 = np.log([getattr(paper_gains.module, p) for p in params])
    assert np.all(con(theta0) < 0)  # the paper's gains do not cover the set in either channel
    lower, upper = np.log([1e-3] * 3), np.log([50.0] * 3)
    theta = con.project(theta0, params, lower, upper)
    assert np.all(con(theta) >= 0)
    # the closed-form conditions, recomputed from the check's own mismatch: d < gamma, T D_max (gamma + d) <= 2 eps
    res = con.check(con.gain_set_of(theta), final=True)
    T, D_max = 0.1, res.D_range[1]
    gamma, eps = np.exp(theta[0]), {"v": np.exp(theta[1]), "omega": np.exp(theta[2])}
    for ch in ("v", "omega"):
        d = res.channels[ch]["residual_mismatch"]
        assert d < gamma and T * D_max * (gamma + d) <= 2 * eps[ch]


def test_uncertainty_constraint_refuses_bounds_that_cannot_cover(paper_gains):
    from vrs_symbolic.tune.core import InfeasibleBoundsError

    params = ("gamma",)
    con = _constraint(paper_gains, params)
    with pytest.raises(InfeasibleBoundsError, match="uncertainty"):
        con.project(np.log([2.1]), params, np.log([1.0]), np.log([3.0]))


# ---- the CLI ---------------------------------------------------------------------------------


@pytest.mark.parametrize("extra, word", [(["--scenario", "fig9"], "--robust"), (["--method", "ipopt"], "--method"),
                                         (["--quantile", "1.5"], "--quantile"), (["--trials", "0"], "--trials"),
                                         (["--seeds", "1,2"], "--seeds"), (["--vary", "mass=x"], "--vary")])
def test_cli_robust_bad_options_exit_2_naming_the_option(extra, word, tmp_path, monkeypatch, capsys):
    argv = ["tune", "--robust", "--scenario", "fig10", "--file", str(tmp_path / "g.toml"), *extra]
    assert _cli(argv, monkeypatch, "tune") == 2
    err = capsys.readouterr().err
    assert word in err and not (tmp_path / "g.toml").exists()


# ---- tuning verifies its result; vrs verify --scenario --------------------------------------


def test_reference_region_is_the_simulated_references():
    from vrs_symbolic.sim import simulate
    from vrs_symbolic.tune.evaluate import reference_region

    region = reference_region("fig10", "paper")
    res = simulate("fig10", gains="paper", links=False)  # independent modules: no admittance in V_r
    V_r = res.modules.logs["V_r"]
    assert region.rate_hz == pytest.approx(1.0 / res.scenario.dt)
    assert region.vr_max_mps == pytest.approx(float(V_r[:, :, 0].max()), rel=1e-9)
    assert region.omega_r_peak_radps == pytest.approx(float(np.abs(V_r[:, :, 1]).max()), rel=1e-9)
    assert region.omega_r_max_radps == min(1.0, region.omega_r_peak_radps)


@pytest.mark.slow  # two vrs verify runs on fig9's region (about a minute)
def test_cli_verify_scenario_checks_at_its_rate_and_region(tmp_path, monkeypatch, capsys):
    import json

    from vrs_symbolic.tune.evaluate import reference_region

    out = tmp_path / "v.json"
    rc = _cli(["verify", "--scenario", "fig9", "--samples", "2000", "--starts", "0", "--json", str(out),
               "--no-figure"], monkeypatch, "verify")
    data = json.loads(out.read_text())
    seen = reference_region("fig9")
    assert data["region"]["vr_max"] == pytest.approx(seen.vr_max_mps)
    assert data["discrete_rate_hz"] == pytest.approx(seen.rate_hz)
    # fig9's outer modules reach ~13 m/s at 10 Hz: the paper's sampled loop is unstable above 5 m/s (v_r T < 2 K_th/K_y)
    assert seen.vr_max_mps > 5.0 and rc == 1
    assert "discrete_stability" in capsys.readouterr().out
    # an explicit --rate wins over the scenario's
    rc = _cli(["verify", "--scenario", "fig9", "--rate", "100", "--samples", "2000", "--starts", "0", "--json",
               str(out), "--no-figure"], monkeypatch, "verify")
    assert json.loads(out.read_text())["discrete_rate_hz"] == 100.0


@pytest.mark.slow
def test_cli_tune_exits_1_naming_the_failed_check_unless_allowed(tmp_path, monkeypatch, capsys):
    # bounds that force K_y >= 6 with the paper's K_th = 0.8: stable at 10 Hz only for v_r < 2 K_th / (K_y T)
    # <= 2.67 m/s, enough for fig10 (<= 2.07 m/s) but not for the held-out fig9-cross9 (5 m/s and more)
    out = tmp_path / "tuned.toml"
    argv = ["tune", "--scenario", "fig10", "--params", "K_x,K_y", "--bounds", "K_y=6:8", "--method", "cma",
            "--max-iter", "1", "--popsize", "2", "--horizon", "6", "--substeps", "1", "--backend", "vm",
            "--heldout", "fig9-cross9", "--no-progress", "--file", str(out)]
    assert _cli(argv, monkeypatch, "tune") == 1
    err = capsys.readouterr().err
    assert "fails vrs verify" in err and "fig9-cross9: discrete_stability" in err
    prov = load_gains(str(out)).provenance
    assert prov["verification"].startswith("fail: ") and "fig9-cross9: discrete_stability" in prov["verification"]
    assert prov["verify"]["fig10_all_checks_pass"] in (True, False)
    assert prov["verify"]["heldout_fig9-cross9_linearised_stable"] is False
    assert _cli(argv + ["--allow-unverified"], monkeypatch, "tune") == 0
    assert "warning: the tuned set fails vrs verify" in capsys.readouterr().err


def test_api_robust_tuning_starts_from_the_campaigns_p90_and_never_gets_worse(paper_gains):
    from vrs_symbolic.tune import tune

    spec = RobustSpec(vary=VARY, trials=3, duration_s=6.0, campaign_seed=2, quantile=0.9)
    result = tune(["fig10"], "K_x,K_th", robust=spec, max_iter=1, popsize=2, progress=False, evaluate_exact=False)
    rows = trial_rows(CampaignSpec("fig10", trials=3, vary=VARY, seed=2, gains="paper", duration_s=6.0), [0, 1, 2])
    p90 = np.quantile([r["mean_pos_err_after_5s_m"] for r in rows], 0.9)
    opt = result.optimization
    assert opt.method == "cma" and opt.value0 == pytest.approx(p90, rel=1e-12)
    assert opt.value <= opt.value0 and opt.n_evaluations >= 2
    prov = result.gains.provenance
    assert prov["robust_trials"] == 3 and prov["robust_campaign_seed"] == 2 and prov["robust_quantile"] == 0.9
    assert prov["robust_vary"] == VARY and prov["uncertainty_initial"].startswith("runs out")
    with pytest.raises(ValueError, match="method"):
        tune(["fig10"], "K_x,K_th", robust=spec, method="ipopt", max_iter=1)
