"""Robustness campaigns: determinism, batching against single runs, statistics, checkpoints, executors."""

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vrs_symbolic.campaign.runner import TRIALS_FILE, read_trials, run_campaign
from vrs_symbolic.campaign.statistics import Z95, bootstrap_quantile_intervals, quantile, wilson_interval
from vrs_symbolic.campaign.trials import CampaignSpec, simulate_trials, trial_inputs
from vrs_symbolic.campaign.variations import (apply_link_stiffness, draw_trial, parse_variations, trial_seed_sequence,
                                              trial_streams)
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import ParamError, load_gains
from vrs_symbolic.sim import simulate

from helpers import REPO, assert_same_run, checkout_env

VARY = "mass=0.3,inertia=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2"


def _spec(trials, **kw):
    kw.setdefault("duration_s", 6.0)  # short trials: the machinery, not the physics
    kw.setdefault("links", False)  # cross9 without its links: the cheaper batch (the linked one is tested too)
    return CampaignSpec("fig10", trials, vary=kw.pop("vary", VARY), seed=kw.pop("seed", 7), **kw)


# ---------------------------------------------------------------- determinism of the draws


def test_trial_seed_sequence_is_the_spawned_child():
    for seed, k in ((0, 0), (7, 5), (123, 39)):
        child = np.random.SeedSequence(seed).spawn(k + 1)[k]
        assert np.array_equal(trial_seed_sequence(seed, k).generate_state(8), child.generate_state(8))


def test_a_variation_draws_from_its_own_stream():
    gains = load_gains("paper")
    alone = draw_trial(parse_variations("mass=0.3"), 3, 11, 9, gains)
    many = draw_trial(parse_variations(VARY), 3, 11, 9, gains)
    assert alone.scales["mass"] == many.scales["mass"] and alone.noise_seed == many.noise_seed
    # the streams are the SeedSequence children in STREAMS order
    expect = np.random.default_rng(trial_seed_sequence(3, 11).spawn(2)[1]).uniform(-0.3, 0.3)
    assert alone.scales["mass"] == 1.0 + expect
    assert trial_streams(3, 11)["mass"].uniform(-0.3, 0.3) == expect


def test_draws_are_uniform_over_the_spread():
    from scipy.stats import kstest

    gains = load_gains("paper")
    spec = parse_variations("resistance=0.4,offset_rad=0.2")
    draws = [draw_trial(spec, 1, k, 9, gains) for k in range(400)]
    r = np.array([d.scales["resistance"] for d in draws])
    assert r.min() >= 0.6 and r.max() <= 1.4
    assert kstest(r, "uniform", args=(0.6, 0.8)).pvalue > 1e-3
    dth = np.concatenate([d.offsets[:, 2] for d in draws])
    assert kstest(dth, "uniform", args=(-0.2, 0.4)).pvalue > 1e-3
    assert np.all(draws[0].offsets[:, :2] == 0)  # offset_m not varied


def test_parse_variations_forms_and_errors():
    s = parse_variations("mass=30%,inertia=0.5:absolute,offset_m=0.1")
    assert s.get("mass").spread == pytest.approx(0.3) and s.get("mass").kind == "relative"
    assert s.get("inertia").kind == "absolute" and s.get("offset_m").kind == "absolute"
    assert parse_variations(s.to_text()) == s
    assert parse_variations({"mass": 0.3, "offset_rad": {"spread": 0.2}}) == parse_variations("mass=0.3,offset_rad=0.2")
    for bad, match in (("nope=0.1", "unknown variation 'nope'"), ("resistance=0.2:absolute", "relative"),
                       ("mass=1.2", "relative spread < 1"), ("mass", "NAME=SPREAD"), ("mass=x", "expected a number"),
                       ("offset_m=-1", ">= 0")):
        with pytest.raises(ParamError, match=match):
            parse_variations(bad)


def test_absolute_mass_spread_is_in_kilograms():
    gains = load_gains("paper")
    d = draw_trial(parse_variations("mass=3:absolute"), 0, 2, 9, gains)
    m_plant = gains.plant_model.m
    assert abs(d.scales["mass"] * m_plant - m_plant) <= 3.0 + 1e-12
    _, gs, _ = trial_inputs(CampaignSpec("fig10", 3, vary="mass=3:absolute", duration_s=6.0), 2)
    assert gs.plant_model.m == pytest.approx(m_plant * d.scales["mass"], rel=1e-14)


def test_link_stiffness_is_a_no_op_without_links_and_scales_the_links_with_them():
    from types import SimpleNamespace

    sc, gs = object(), load_gains("paper")
    assert apply_link_stiffness(sc, gs, SimpleNamespace(name="free"), 1.3) == (sc, gs)
    a, _, d = trial_inputs(_spec(2, vary="link_stiffness=0.5"), 1)  # links off: drawn, recorded, no effect
    b, _, _ = trial_inputs(_spec(2, vary=""), 1)
    assert 0.5 <= d.scales["link_stiffness"] <= 1.5 and a == b
    linked, _, d = trial_inputs(_spec(2, vary="link_stiffness=0.5", links=None), 1)  # cross9's 8 links on
    assert linked.link_stiffness_scale == d.scales["link_stiffness"] != 1.0


def test_link_stiffness_scale_is_the_formation_with_scaled_links():
    from vrs_symbolic.formation import load_formation
    from vrs_symbolic.scenarios import load_scenario

    sc = load_scenario("exp1").replace(duration_s=8.0)
    fm = load_formation(sc.formation)
    soft = simulate(sc.replace(link_stiffness_scale=0.25))
    by_formation = simulate(sc, formation=fm.with_link_stiffness_scaled(0.25))
    assert [k.stiffness_n_per_m for k in fm.with_link_stiffness_scaled(0.25).links] == \
        [0.25 * k.stiffness_n_per_m for k in fm.links]
    assert np.array_equal(soft.modules.links.force_magnitude, by_formation.modules.links.force_magnitude)
    stiff = simulate(sc)
    # a softer connector stretches more under the forces of the same manoeuvre
    assert np.max(np.abs(soft.modules.links.stretch)) > 1.5 * np.max(np.abs(stiff.modules.links.stretch))


# ---------------------------------------------------------------- batching = single runs


@pytest.mark.parametrize("links", [False, True], ids=["independent", "linked"])
def test_batched_trials_equal_single_runs_bit_for_bit_with_per_trial_divergence(links):
    # a tight divergence bound makes some trials of the batch diverge early and others not;
    # linked, each trial also has its own link stiffness (one batch all the same)
    vary = "mass=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2" + (",link_stiffness=0.5" if links else "")
    spec = _spec(6, vary=vary, duration_s=5.0, links=links)
    runs = [trial_inputs(spec, k)[:2] for k in range(6)]
    peaks = sorted(float(np.max(simulate(sc, gains=gs).modules.position_error)) for sc, gs in runs)
    bound = 0.5 * (peaks[2] + peaks[3])  # between the trials' own peak errors: half of them cross it
    runs = [(sc.replace(divergence_bound_m=bound), gs) for sc, gs in runs]
    batched = simulate_trials(runs)
    diverged = []
    for (sc, gs), b in zip(runs, batched):
        s = simulate(sc, gains=gs)
        diverged.append(s.diverged)
        assert (b.modules.links is None) == (s.modules.links is None) == (not links)
        assert_same_run(b, s)  # states, logs, link logs and so the metrics
    assert any(diverged) and not all(diverged), diverged  # the case the test is about
    if links:
        assert len({sc.link_stiffness_scale for sc, _ in runs}) == 6  # six stiffnesses, one batch


def test_linked_trials_check_their_inputs():
    from vrs_symbolic.sim import drive_inputs, loop_parameters, plan_loop
    from vrs_symbolic.sim.linked import LinkedModules, simulate_linked_trials

    sc, gs, path, fm = plan_loop("exp1").inputs
    sc = sc.replace(duration_s=1.0)
    d = drive_inputs(sc, gs, path, fm)
    args = (d.vrs.pose, d.vrs_velocity, fm.slots(), np.stack([d.X0, d.X0]), loop_parameters(sc, gs))
    kw = dict(dt=sc.dt, substeps=sc.plant_substeps, options=sc.law)
    links = LinkedModules.of_formation(fm)
    with pytest.raises(ValueError, match=r"X0: expected shape \(T, 2, 5\)"):
        simulate_linked_trials(*args[:3], d.X0, args[4], links, **kw)
    with pytest.raises(TypeError, match=r"links: expected a LinkedModules or one per trial \(2\)"):
        simulate_linked_trials(*args, [links], **kw)
    with pytest.raises(ValueError, match=r"noise: expected shape \(11, 2, 2, 5\)"):
        simulate_linked_trials(*args, links, noise=np.zeros((11, 2, 5)), **kw)
    with pytest.raises(ValueError, match=r"plant: expected shape \(2, 2, 13\)"):
        simulate_linked_trials(*args, links, plant=np.zeros((2, 13)), **kw)
    two = simulate_linked_trials(*args, links, **kw)  # the same trial twice: twice the same run
    assert np.array_equal(two[0].X, two[1].X) and np.array_equal(two[0].links.force, two[1].links.force)


def test_per_column_plant_equal_to_the_shared_one_changes_nothing():
    from vrs_symbolic.sim import drive_inputs, loop_parameters, plan_loop
    from vrs_symbolic.sim.modules import simulate_modules

    sc, gs, path, fm = plan_loop("fig10").inputs
    sc = sc.replace(duration_s=3.0)
    d = drive_inputs(sc, gs, path, fm)
    kw = dict(dt=sc.dt, substeps=sc.plant_substeps, options=sc.law, noise=d.noise)
    lp = loop_parameters(sc, gs)
    a = simulate_modules(d.vrs.pose, d.vrs_velocity, fm.slots(), d.X0, lp, **kw)
    b = simulate_modules(d.vrs.pose, d.vrs_velocity, fm.slots(), d.X0, lp,
                         plant=np.tile(gs.plant_model.to_vector(), (fm.n_modules, 1)), **kw)
    assert np.array_equal(a.X, b.X)
    with pytest.raises(ValueError, match=r"plant: expected a ModelParams or finite values of shape \(9, 13\)"):
        simulate_modules(d.vrs.pose, d.vrs_velocity, fm.slots(), d.X0, lp, plant=np.ones((9, 12)), **kw)
    with pytest.raises(ValueError, match="groups: expected 9 integers"):
        simulate_modules(d.vrs.pose, d.vrs_velocity, fm.slots(), d.X0, lp, groups=np.array([0] * 8 + [2]), **kw)


# ---------------------------------------------------------------- statistics against references


def test_wilson_interval_against_newcombe_and_closed_forms():
    from scipy.stats import binomtest

    # Newcombe, Stat. Med. 17 (1998) 857, Table I, method 3 (score, without continuity correction)
    for k, n, lo, hi in ((81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611),
                         (1, 29, 0.0061, 0.1718)):
        got = wilson_interval(k, n)
        assert got == pytest.approx((lo, hi), abs=6e-5), (k, n, got)
    # all successes: the lower end is n / (n + z^2) in closed form
    assert wilson_interval(200, 200)[0] == pytest.approx(200 / (200 + Z95**2), rel=1e-14)
    for k, n in ((3, 40), (990, 1000), (500, 1000)):
        ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ref.low, ref.high), rel=1e-12)
    with pytest.raises(ParamError, match="successes"):
        wilson_interval(5, 4)


def test_claim_counts_runs_by_hand_and_pairs_references():
    from scipy.stats import binomtest

    from vrs_symbolic.campaign.statistics import claim_holds_count
    from vrs_symbolic.scenarios import load_scenario

    own = next(c for c in load_scenario("fig10").claims if c.metric == "mean_pos_err_after_5s_m")  # <= 0.06
    values = [0.01, 0.05, 0.06, 0.07, float("nan"), 0.2]  # holds: 0.01, 0.05, 0.06 (<=); NaN does not
    k, n, ci = claim_holds_count(own, values)
    ref = binomtest(3, 6).proportion_ci(confidence_level=0.95, method="wilson")
    assert (k, n) == (3, 6) and ci == pytest.approx((ref.low, ref.high), rel=1e-12)
    paired = next(c for c in load_scenario("fig11").claims if c.compare_to == "fig10" and c.op == "between")
    # baseline / fig10 within 5-20, run by run: 0.5 / 0.04 = 12.5 yes, 0.5 / 0.02 = 25 no, 0.5 / 0.06 = 8.3 yes
    assert claim_holds_count(paired, [0.5, 0.5, 0.5], [0.04, 0.02, 0.06])[:2] == (2, 3)
    with pytest.raises(ParamError, match=r"refs: expected one reference per value \(2\), got 1"):
        claim_holds_count(paired, [0.5, 0.5], [0.04])


def test_quantiles_and_their_bootstrap_intervals():
    rng = np.random.default_rng(0)
    x = rng.normal(size=2000)
    for q in (0.5, 0.9, 0.99):
        assert quantile(x, q) == pytest.approx(np.quantile(x, q), rel=1e-14, abs=1e-15)
    est = bootstrap_quantile_intervals(x, [0.5], resamples=1000, seed=1)[0]
    # the median's asymptotic standard error is 1 / (2 f(0) sqrt(n)) = sqrt(pi / 2n) for N(0, 1)
    half = Z95 * math.sqrt(math.pi / (2 * len(x)))
    assert est.ci95[1] - est.ci95[0] == pytest.approx(2 * half, rel=0.25)
    assert est.ci95[0] < est.value < est.ci95[1]
    from scipy.stats import ttest_1samp

    from vrs_symbolic.campaign.statistics import mean_interval

    m, ci = mean_interval(x[:30])
    ref = ttest_1samp(x[:30], 0.0).confidence_interval(0.95)
    assert m == pytest.approx(np.mean(x[:30])) and ci == pytest.approx((ref.low, ref.high), rel=1e-12)
    with_inf = np.array([1.0, 2.0, 3.0, np.inf])
    assert quantile(with_inf, 0.5) == 2.5 and quantile(with_inf, 0.9) == math.inf


# ---------------------------------------------------------------- the runner


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_fewer_trials_are_the_first_rows_of_more(tmp_path):
    # issue 14: a 40-trial campaign is the first 40 rows of a 200-trial one (other chunking too)
    small = run_campaign(_spec(40, chunk_size=15, duration_s=5.5), tmp_path / "a", workers=1, plots=False,
                         progress=False)
    run_campaign(_spec(200, chunk_size=25, duration_s=5.5), tmp_path / "b", workers=1, plots=False, progress=False)
    ha, a = read_trials(tmp_path / "a" / TRIALS_FILE)
    hb, b = read_trials(tmp_path / "b" / TRIALS_FILE)
    assert ha == hb and np.array_equal(a, b[:40], equal_nan=True)
    assert small.summary["completed"] == 40 and list(a[:, 0]) == list(range(40))
    lines_a = (tmp_path / "a" / TRIALS_FILE).read_text().splitlines()
    assert lines_a == (tmp_path / "b" / TRIALS_FILE).read_text().splitlines()[:41]  # the text too
    # the rows are the single runs
    sc, gs, _ = trial_inputs(_spec(8, duration_s=5.5), 5)
    m = compute_metrics(simulate(sc, gains=gs))
    for key in ("max_pos_err_after_5s_m", "mean_pos_err_m", "rms_pos_err_m", "mean_speed_err_mps"):
        assert a[5, ha.index(key)] == m[key], key


@pytest.mark.slow
def test_summary_counts_match_the_rows(tmp_path):
    res = run_campaign(_spec(12, chunk_size=5, threshold_m=0.3), tmp_path, workers=1, plots=True, progress=False)
    header, data = read_trials(tmp_path / TRIALS_FILE)
    max_err = data[:, header.index("max_pos_err_after_5s_m")]
    bounded = int(np.sum((max_err < 0.3) & (data[:, header.index("diverged")] == 0)))
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s == res.summary and s["bounded"] == bounded and s["completed"] == 12
    assert s["bounded_fraction"]["ci95"] == list(wilson_interval(bounded, 12))
    assert s["worst_trial"]["trial"] == int(np.argmax(max_err))
    claim = next(c for c in s["claims"] if c["metric"] == "mean_pos_err_after_5s_m")  # fig10's <= 0.06 m
    assert claim["holds"] == int(np.sum(data[:, header.index("mean_pos_err_after_5s_m")] <= claim["value"]))
    assert claim["ci95"] == list(wilson_interval(claim["holds"], 12))
    assert s["metric_means"]["mean_pos_err_m"]["mean"] == pytest.approx(np.mean(data[:, header.index("mean_pos_err_m")]))
    mean_err = data[:, header.index("mean_pos_err_after_5s_m")]
    assert s["mean_pos_err_after_5s_m"]["p50"]["value"] == pytest.approx(np.median(mean_err), rel=1e-14)
    assert (tmp_path / "figures" / "ecdf_error.png").exists()
    assert (tmp_path / "figures" / "error_vs_resistance_scale.png").exists()
    # a fresh run into the same folder (force: it replaces a campaign, issue 25) with other variations leaves no
    # figure of the first one
    run_campaign(_spec(6, vary="mass=0.3", chunk_size=5), tmp_path, workers=1, plots=True, progress=False, force=True)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["ecdf_error.png", "error_vs_mass_scale.png"]


def _vrs(*args, **kw):
    env = checkout_env()
    # Ctrl-C's default action in the child even when this run was started in the background
    # (where SIGINT is ignored, and the ignoring is inherited)
    return subprocess.Popen([sys.executable, "-m", "vrs_symbolic.cli", *args], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


@pytest.mark.slow
@pytest.mark.parametrize("workers, stop_signal", [("1", signal.SIGINT), ("2", signal.SIGTERM)], ids=["1-int", "2-term"])
def test_interrupt_then_resume_gives_the_files_of_an_uninterrupted_run(tmp_path, workers, stop_signal):
    args = ["campaign", "fig10", "--trials", "60", "--chunk-size", "5", "--duration", "6", "--seed", "7", "--links", "off",
            "--workers", workers, "--no-progress"]
    whole = _vrs(*args, "--out", str(tmp_path / "whole"))
    assert whole.wait(timeout=300) == 0, whole.stderr.read()
    proc = _vrs(*args, "--out", str(tmp_path / "cut"))
    trials = tmp_path / "cut" / TRIALS_FILE
    deadline = time.time() + 200
    while time.time() < deadline and not (trials.exists() and trials.read_text().count("\n") >= 6):
        time.sleep(0.05)
    proc.send_signal(stop_signal)  # SIGTERM (a kill, a scheduler's stop) as Ctrl-C: the chunks are kept
    assert proc.wait(timeout=120) == 130, proc.stderr.read()
    assert "finish with --resume" in proc.stderr.read()
    done = trials.read_text().count("\n") - 1
    assert 5 <= done < 60 and done % 5 == 0  # the running chunks were finished, not cut
    assert json.loads((tmp_path / "cut" / "summary.json").read_text())["completed"] == done
    with open(trials, "a") as fh:  # a torn write: half a row
        fh.write("99,0.5,")
    resumed = _vrs(*args, "--out", str(tmp_path / "cut"), "--resume")
    assert resumed.wait(timeout=300) == 0, resumed.stderr.read()
    assert _files(tmp_path / "cut") == _files(tmp_path / "whole")
    other = _vrs(*args[:-3], "--seed", "8", "--out", str(tmp_path / "cut"), "--resume")
    assert other.wait(timeout=120) == 2 and "other settings (seed)" in other.stderr.read()


@pytest.mark.slow
def test_executors_give_identical_files(tmp_path):
    pytest.importorskip("distributed")
    spec = _spec(12, chunk_size=4)
    for name, kw in (("w1", {"workers": 1}), ("w2", {"workers": 2}), ("dask", {"workers": 2, "dask": "local"})):
        run_campaign(spec, tmp_path / name, plots=False, progress=False, **kw)
    ref = _files(tmp_path / "w1")
    assert set(ref) == {"campaign.json", "trials.csv", "summary.json"}
    assert _files(tmp_path / "w2") == ref and _files(tmp_path / "dask") == ref


@pytest.mark.parametrize("links", [False, None])
def test_replay_of_a_trial_through_the_cli(tmp_path, capsys, links):
    from vrs_symbolic.cli import main

    run_campaign(_spec(4, chunk_size=2, links=links), tmp_path / "c", workers=1, plots=False, progress=False)
    assert main(["simulate", "fig10", "--campaign", str(tmp_path / "c"), "--trial", "3", "--out",
                 str(tmp_path / "r"), "--no-plots"]) == 0
    assert "identical to its row of trials.csv" in capsys.readouterr().out
    assert main(["simulate", "fig10", "--campaign", str(tmp_path / "c"), "--trial", "4", "--out", str(tmp_path / "r")]) == 2
    assert "trial: expected an integer in [0, 3], got 4" in capsys.readouterr().err
    assert main(["simulate", "fig9", "--campaign", str(tmp_path / "c"), "--trial", "1", "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.strip() == (f"vrs simulate: error: scenario: the campaign in {tmp_path / 'c'} ran "
                                               "'fig10', got 'fig9'")
    assert main(["simulate", "fig10", "--trial", "1"]) == 2
    assert capsys.readouterr().err.strip() == "vrs simulate: error: --campaign and --trial go together"
    assert main(["simulate", "fig10", "--campaign", str(tmp_path / "c")]) == 2
    assert capsys.readouterr().err.strip() == "vrs simulate: error: --campaign and --trial go together"


def test_campaign_cli_bad_input(tmp_path, capsys):
    from vrs_symbolic.cli import main

    assert main(["campaign", "fig10", "--trials", "3", "--out", str(tmp_path), "--vary", "weight=0.1"]) == 2
    assert "--vary: unknown variation 'weight'" in capsys.readouterr().err
    assert main(["campaign", "fig10", "--trials", "0", "--out", str(tmp_path)]) == 2
    assert "--trials: expected an integer >= 1, got 0" in capsys.readouterr().err
    assert main(["campaign", "fig6", "--trials", "2", "--out", str(tmp_path)]) == 2
    assert "needs a scenario with a formation" in capsys.readouterr().err


def test_vary_from_a_toml_table(tmp_path):
    from vrs_symbolic.cli.campaign import read_vary

    f = tmp_path / "vary.toml"
    f.write_text('[vary]\nmass = 0.3\noffset_rad = { spread = 0.2 }\ninertia = { spread = 0.4, kind = "absolute" }\n')
    spec = CampaignSpec("fig10", 3, vary=read_vary(str(f)))
    assert spec.vary == parse_variations("mass=0.3,offset_rad=0.2,inertia=0.4:absolute")
    assert read_vary("mass=0.1") == "mass=0.1"
    with pytest.raises(FileNotFoundError, match="vary: no file"):
        read_vary(str(tmp_path / "none.toml"))


def test_plant_rate_of_the_trials():
    from vrs_symbolic.campaign.trials import CampaignSpec, campaign_setup, trial_rows
    from vrs_symbolic.params import ParamError

    assert "plant_rate_hz" not in CampaignSpec("exp1", 2).to_dict()  # an older campaign.json reads back equal
    spec = CampaignSpec("exp1", 2, vary="mass=0.2", duration_s=6.0, plant_rate_hz=500)
    assert CampaignSpec.from_dict(spec.to_dict()) == spec
    assert campaign_setup(spec).scenario.plant_substeps == 50
    reference = CampaignSpec("exp1", 2, vary="mass=0.2", duration_s=6.0)
    coarse, fine = trial_rows(spec, range(2)), trial_rows(reference, range(2))
    for a, b in zip(coarse, fine):  # the rate acts, and moves the error by far less than a micrometre
        assert a["mean_pos_err_m"] != b["mean_pos_err_m"]
        assert abs(a["mean_pos_err_m"] - b["mean_pos_err_m"]) < 1e-6
    with pytest.raises(ParamError, match="plant_rate_hz: expected a positive number"):
        CampaignSpec("exp1", 2, plant_rate_hz="abc")
    with pytest.raises(ParamError, match="plant_rate_hz: .*whole multiple"):
        campaign_setup(CampaignSpec("exp1", 2, plant_rate_hz=15.0))
