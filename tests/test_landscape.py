"""Tests of ``vrs landscape``: the grid, refinement and scans on functions with a known minimum,
bad input, the JSON round trip, and one small exact run through the CLI."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from vrs_symbolic.cli import main as vrs_main
from vrs_symbolic.params import load_gains
from vrs_symbolic.tune.landscape import LandscapeResult, _count_local_minima, gain_landscape, landscape_markdown

PAPER = load_gains("paper")
PARAMS = ("K_x", "K_y", "K_th")
# a smooth bowl in log gains with its minimum 0.05 at (1, 2, 1) ...
OPT = np.log([1.0, 2.0, 1.0])
# ... and a constraint that excludes it: K_th <= 0.8 (log K_th <= log 0.8)
TH_MAX = math.log(0.8)


def bowl(thetas):
    d = np.atleast_2d(thetas) - OPT
    return list(0.05 + np.sum(d**2, axis=1))


def below_th_max(theta):
    return bool(theta[2] <= TH_MAX)


def run(**kw):
    opts = dict(gains=PAPER, points=5, span=4.0, refine_evals=120, refine_starts=1, scan_points=5, workers=1,
                evaluate=bowl, feasible=below_th_max, progress=False)
    opts.update(kw)
    return gain_landscape("fig9", PARAMS, **opts)


def test_grid_and_refinement_find_the_known_minima():
    res = run()
    # unconstrained: the bowl's minimum
    assert res.best_any["value"] == pytest.approx(0.05, abs=2e-3)
    np.testing.assert_allclose(np.log([res.best_any["gains"][p] for p in PARAMS]), OPT, atol=0.05)
    # constrained: on the boundary K_th = 0.8, the other two at their optimum (closed form)
    expected = 0.05 + (TH_MAX - OPT[2]) ** 2
    assert res.best_feasible["value"] == pytest.approx(expected, abs=2e-3)
    assert res.best_feasible["gains"]["K_th"] <= 0.8 + 1e-12
    assert res.best_feasible["value"] > res.best_any["value"]
    # refinement never does worse than the grid, and the grid counts are consistent
    assert res.best_feasible["value"] <= res.best_grid_feasible["value"]
    assert len(res.grid_values) == 5**3 == len(res.grid_feasible)
    grid_th = np.log(np.array(res.axes["K_th"]))
    n_feasible_th = int(np.sum(grid_th <= TH_MAX))
    assert sum(res.grid_feasible) == n_feasible_th * 25


def test_grid_axes_span_the_base_gains():
    res = run(refine_evals=0, scan_points=0)
    for p in PARAMS:
        base = getattr(PAPER.module, p)
        assert res.axes[p][0] == pytest.approx(base / 4.0)
        assert res.axes[p][-1] == pytest.approx(base * 4.0)
        assert np.allclose(np.diff(np.log(res.axes[p])), math.log(16.0) / 4)
    assert res.refinements == [] and res.scans == {}


def test_scans_measure_ruggedness():
    rng = np.random.default_rng(0)

    def rugged(thetas):  # the bowl plus a spike every other point along K_x
        vals = bowl(thetas)
        return [v + (1.0 if rng.random() < 0.5 else 0.0) for v in vals]

    smooth = run(refine_evals=0, scan_points=9)
    assert all(s["local_minima"] <= 1 for s in smooth.scans.values())
    assert all(s["max_jump"] < 1e-2 for s in smooth.scans.values())
    spiky = run(refine_evals=0, scan_points=21, evaluate=rugged)
    assert max(s["max_jump"] for s in spiky.scans.values()) > 0.9
    assert max(s["local_minima"] for s in spiky.scans.values()) >= 2


def test_local_minima_count():
    assert _count_local_minima([3, 2, 1, 2, 3]) == 1
    assert _count_local_minima([1, 2, 1, 2, 1]) == 3
    assert _count_local_minima([1, 1, 1]) == 0


def test_diverged_points_never_win():
    def diverging(thetas):
        vals = bowl(thetas)
        # the bowl's own minimum region diverges
        return [math.inf if np.linalg.norm(t - OPT) < 0.3 else v for t, v in zip(np.atleast_2d(thetas), vals)]

    res = run(evaluate=diverging, feasible=lambda th: True)
    assert math.isfinite(res.best_any["value"])
    best = np.log([res.best_any["gains"][p] for p in PARAMS])
    assert np.linalg.norm(best - OPT) >= 0.3 - 1e-9


def test_json_round_trip_and_markdown():
    res = run(refine_evals=30)
    text = res.to_json()
    back = LandscapeResult.from_json(text)
    assert back.best_feasible == json.loads(text)["best_feasible"]
    assert back.grid_values == pytest.approx(res.grid_values)
    md = landscape_markdown(back, target=0.06, source="x.json")
    assert "NOT reached" in md and "| grid + CMA-ES refinement |" in md
    # nothing feasible at all: said so, not "diverged"
    none = run(refine_evals=10, scan_points=0, feasible=lambda th: False)
    assert none.best_feasible["gains"] is None and none.best_any["gains"] is not None
    assert "no such point" in landscape_markdown(none)


@pytest.mark.parametrize("kw, name", [
    (dict(points=1), "points"), (dict(points=2.5), "points"), (dict(span=1.0), "span"),
    (dict(span=math.nan), "span"), (dict(refine_evals=-1), "refine_evals"), (dict(refine_starts=0), "refine_starts"),
    (dict(scan_points=1), "scan_points"), (dict(scan_step=0.0), "scan_step"), (dict(metric="diverged"), "metric"),
    (dict(metric="nope"), "metric"), (dict(metric="mean_speed_err_mps"), "metric"), (dict(workers=0), "workers"),
])
def test_bad_options_name_the_argument(kw, name):
    with pytest.raises(ValueError, match=name):
        run(**kw)


def test_unknown_gain_name():
    with pytest.raises(ValueError, match="K_q"):
        gain_landscape("fig9", "K_x,K_q", gains=PAPER, evaluate=bowl, feasible=below_th_max, progress=False)


def test_progress_lines_go_to_the_stream():
    buf = io.StringIO()
    run(refine_evals=0, scan_points=0, progress=True, stream=buf)
    assert "vrs landscape: fig9: grid of 125 points" in buf.getvalue()


@pytest.mark.slow
def test_cli_small_exact_run(tmp_path, capsys):
    """Exact simulations of fig10 on a 2^2 grid; the best value is one of the grid's, checked
    against a direct simulation."""
    from vrs_symbolic.tune.evaluate import evaluate_case

    out = tmp_path / "fig10-landscape.json"  # the name in the --out folder
    rc = vrs_main(["landscape", "--scenario", "fig10", "--params", "K_y,K_th", "--points", "2", "--refine-evals", "0",
                   "--scan-points", "0", "--workers", "2", "--out", str(tmp_path), "--target", "0.06", "--no-progress"])
    assert rc == 0
    res = LandscapeResult.from_json(out.read_text())
    assert len(res.grid_values) == 4
    g = res.best_grid_any["gains"]
    direct = evaluate_case("fig10", PAPER.with_module_gains(**g))["mean_pos_err_after_5s_m"]
    assert res.best_grid_any["value"] == pytest.approx(direct, rel=1e-12)
    assert "Target <= 0.06" in capsys.readouterr().out
    assert vrs_main(["landscape", "--scenario", "fig10", "--file", str(tmp_path / "l.txt")]) == 2
