"""The main job, end to end: `vrs reproduce` writes the report with every scenario's row."""

import json
import re

import pytest

from vrs_symbolic.cli import main
from vrs_symbolic.scenarios import known_scenarios

from helpers import REPO, checkout_env


@pytest.mark.slow
def test_reproduce_writes_report_metrics_and_figures(tmp_path):
    out = tmp_path / "reports"
    assert main(["reproduce", "--out", str(out)]) == 0
    report = (out / "REPORT.md").read_text()
    for name in known_scenarios():
        assert f"`{name}`" in report
        m = json.loads((out / "metrics" / f"{name}.json").read_text())
        assert m["scenario"] == name
    assert (out / "figures" / "fig6_vrs.png").stat().st_size > 10_000
    assert (out / "figures" / "fig10_modules.png").stat().st_size > 10_000
    # the paper's fig9 diverges with its own gains at 10 Hz: the report must say so, not hide it
    assert json.loads((out / "metrics" / "fig9.json").read_text())["diverged"] is True
    assert "diverges" in report
    assert "## Stability verification" in report


def test_reproduce_rejects_unknown_scenario(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--scenario", "fig99"]) == 2
    assert "known scenarios" in capsys.readouterr().err


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_reproduce_refuses_bad_worker_counts(tmp_path, workers):
    from vrs_symbolic.report import reproduce

    with pytest.raises(ValueError, match="workers"):
        reproduce(tmp_path, ["fig6"], workers=workers)
    with pytest.raises(ValueError, match=r"^workers: expected a positive integer, got " + re.escape(repr(workers)) + "$"):
        reproduce(tmp_path, ["fig6"], workers=workers)


@pytest.mark.slow
def test_ctrl_c_stops_reproduce_and_its_workers(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it): exit 130, workers gone,
    no partial files in the output folder."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "reports"
    proc = subprocess.Popen([sys.executable, "-m", "vrs_symbolic.cli", "reproduce", "--out", str(out), "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=checkout_env(), cwd=REPO,
                            preexec_fn=lambda: (signal.signal(signal.SIGINT, signal.SIG_DFL), os.setpgrp()))
    deadline = time.monotonic() + 120
    while not (out / "metrics").is_dir() and time.monotonic() < deadline:  # the workers are busy by then
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    text, _ = proc.communicate(timeout=300)
    assert proc.returncode == 130, text
    assert "interrupted" in text

    def workers_left():
        ps = subprocess.run(["ps", "-eo", "pgid=,args="], capture_output=True, text=True).stdout.splitlines()
        return [line for line in ps if line.split(None, 1)[0] == str(proc.pid) and "spawn_main" in line]

    # the workers exit on their own after the parent: poll (a generous deadline), never one look after a sleep
    deadline = time.monotonic() + 60
    while workers_left() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not workers_left()
    assert not [p for p in out.rglob(".*") if p.is_file()], "partial files left behind"


def test_claims_carry_their_spread_over_seeds_paired_by_run():
    """The claims table's interval cells against scipy's t interval and the Wilson closed form."""
    from types import SimpleNamespace

    import numpy as np
    from scipy import stats

    from vrs_symbolic.report import CLAIM_REPEATS, claims_table
    from vrs_symbolic.scenarios import load_scenario

    def result(name, **metrics):
        return SimpleNamespace(scenario=load_scenario(name)), metrics

    fig10 = [0.04 + 0.001 * k for k in range(CLAIM_REPEATS)]
    fig11 = [0.5 + 0.05 * k for k in range(CLAIM_REPEATS)]
    fig11[0] = 0.1  # 2.5 x fig10's run 0 (0.04), below the band 5-20 of "about 10 %": the one run where it fails
    rows = lambda values: [{"mean_pos_err_after_5s_m": v, "diverged": 0, "mean_abs_speed_err_after_5s_mps": 1.0}
                           for v in values]
    results = {"fig10": result("fig10", mean_pos_err_after_5s_m=0.041, diverged=False),
               "fig11": result("fig11", mean_pos_err_after_5s_m=2.0, diverged=False,
                               mean_abs_speed_err_after_5s_mps=1.0),
               "fig6": result("fig6", steering_total_variation_rad=4.0)}
    table = claims_table(results, from_paper=True, repeats={"fig10": rows(fig10), "fig11": rows(fig11)})
    line = next(x for x in table.splitlines() if "about 10 %" in x)
    cells = [c.strip() for c in line.split("|")[1:-1]]
    lo, hi = stats.t.interval(0.95, len(fig11) - 1, loc=np.mean(fig11), scale=stats.sem(fig11))
    assert cells[6] == f"{np.mean(fig11):.3g} [{lo:.3g}, {hi:.3g}]"
    n, k, z = CLAIM_REPEATS, CLAIM_REPEATS - 1, stats.norm.ppf(0.975)
    centre, half = (k + z * z / 2) / (n + z * z), z * np.sqrt(k * (n - k) / n + z * z / 4) / (n + z * z)
    assert cells[7] == f"{k} of {n} [{centre - half:.2f}, {centre + half:.2f}]"
    fig6 = next(x for x in table.splitlines() if x.startswith("| `fig6`"))
    assert fig6.rstrip(" |").endswith("deterministic | deterministic")
    assert "over 10 seeds" not in claims_table(results, from_paper=True)  # without repeats: the plain table


@pytest.mark.parametrize("interval, verdict", [((0.2, 0.48), "does not hold"), ((0.992, 1.0), "holds"),
                                               ((0.95, 0.995), "is not settled by these trials")])
def test_robustness_verdict_follows_the_interval_of_the_bounded_fraction(interval, verdict):
    from vrs_symbolic.report import ROBUSTNESS_CAMPAIGNS, section_robustness

    def summary(value, ci):
        quantiles = {"p50": {"value": 0.05}, "p90": {"value": 0.07}}
        drivers = {"resistance_scale": {"spearman_rho_with_max_err": 0.5, "mean_bounded": 0.9, "mean_not_bounded": 1.2},
                   "offset_m_max": {"spearman_rho_with_max_err": -0.7, "mean_bounded": 0.1, "mean_not_bounded": 0.2}}
        return {"threshold_m": 0.5, "completed": 40, "bounded": round(40 * value), "diverged": 0,
                "bounded_fraction": {"value": value, "ci95": list(ci)}, "mean_pos_err_after_5s_m": quantiles,
                "failure_drivers": drivers}

    text = section_robustness([summary(0.33, interval)] + [summary(0.8, (0.6, 0.9))] * (len(ROBUSTNESS_CAMPAIGNS) - 1))
    assert f"The 99 % target **{verdict}**" in text
    assert "`offset_m_max` (rho = -0.70)" in text  # the strongest driver by |rho|
