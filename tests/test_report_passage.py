"""REPORT's passage section (issue 21, item 6): built on the shipped passage scenarios; its
figures against the runs and the corridor geometry, not against the section's own text."""

from __future__ import annotations

import re

import numpy as np
import pytest


def _distance_to_path(path, points):
    """Distance of each point to the path's polyline (dense samples, numpy: independent of the corridor code)."""
    s = np.linspace(0.0, path.length, 20001)
    xy = path.point_at(s)
    return np.array([np.min(np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1])) for p in points])


@pytest.mark.slow
def test_the_passage_section_and_its_figure_on_the_shipped_scenarios(tmp_path):
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from vrs_symbolic.report.passage import (FIGURE_NAME, PASSAGE_SCENARIOS, passage_cases, passage_shapes_figure,
                                             refused_case, section_passage)

    cases = passage_cases()
    assert [c["name"] for c in cases] == list(PASSAGE_SCENARIOS)
    fig = passage_shapes_figure(cases)
    for ax, case in zip(fig.axes, cases):
        result = case["result"]
        r = result.formation.footprint_radius_m
        discs = [p for p in ax.patches if isinstance(p, Circle)]
        # one footprint per module and shape, of the declared radius
        assert len(discs) == result.formation.n_modules * len(case["stations_drawn_m"]) > 0
        assert all(d.get_radius() == pytest.approx(r) for d in discs)
        # the discs are the run's module positions at the shapes' instants
        k = [int(np.argmin(np.abs(result.vrs["s"] - s))) for s in case["stations_drawn_m"]]
        drawn = np.array([d.center for d in discs])
        assert drawn == pytest.approx(result.modules.X[k, :, :2].reshape(-1, 2))
        # the walls are half the passage's width off the path (centred passages): measured on the drawing
        walls = [ln for ln in ax.get_lines() if ln.get_linewidth() == 2.0]
        assert len(walls) == 2
        for ln in walls:
            pts = np.column_stack([ln.get_xdata(), ln.get_ydata()])
            pts = pts[np.isfinite(pts).all(axis=1)]
            assert _distance_to_path(result.path, pts[:: max(len(pts) // 20, 1)]) == pytest.approx(
                case["width_m"][0] / 2, abs=0.02)
        # every footprint drawn beside the passage is inside it (the targets of issue 21)
        a, b = case["spans"][0]
        beside = [d.center for d, s in zip(discs, np.repeat(case["stations_drawn_m"], result.formation.n_modules))
                  if a <= s <= b]
        if beside:
            assert np.all(_distance_to_path(result.path, beside) + r <= case["width_m"][0] / 2 + 1e-6)
    plt.close(fig)

    refused = refused_case()
    # cross9 nominal needs 4 m between the outer centres + 2 footprints + 2 margins: folding can only help
    assert not refused["feasible"] and 0 < refused["missing_width_m"] < 4.0 + 2 * 0.3 + 2 * 0.15 - refused["width_m"]
    assert 60.0 <= refused["station_m"] <= 75.0

    text = section_passage(None, tmp_path)
    assert (tmp_path / FIGURE_NAME).stat().st_size > 10_000
    assert f"figures/{FIGURE_NAME}" in text
    for case in cases:
        m = case["metrics"]
        row = next(line for line in text.splitlines() if line.startswith(f"| `{case['name']}`"))
        stretch = m["transition_link_stretch_max_m"]  # None: the unlinked run
        assert f"{m['corridor_min_clearance_m']:.3g}" in row and (f"{1e3 * stretch:.3g}" if stretch is not None else " - |") in row
        assert f"{m['transition_mean_pos_err_m']:.3g}" in row
        cols = [c.strip() for c in row.strip("|").split("|")]
        # the planner's time is that of the section's own run (it plans again); how fast it is is measured
        # by bench/bench_planner.py, not here (no timed assertions: the machines are shared and differ)
        assert case["solve_time_s"] > 0 and float(cols[-1]) > 0
        assert (cols[3] == "no") == (not case["vrs_slowed"])
    assert re.search(rf"lacks {refused['missing_width_m']:.3f} m", text)
    # the cases never tuned on: the two on the figure eight meet the targets, the point corner is refused
    rows = {line.split("|")[1].strip(): line for line in text.splitlines() if line.startswith("| ")}
    assert "the targets of issue 21 met" in rows["parallel2 on the figure eight"]
    assert "the targets of issue 21 met" in rows["arrow3-compact, off-centre passage"]
    assert "refused before the modules run" in rows["parallel2 at exp1's 135 deg corner"]
    # the arrow at the same corner runs once planned around the VRS as it runs (the transition's error is the corner's)
    corner = rows["arrow3-compact at exp1's 135 deg corner"]
    assert "planned again around the VRS as it runs" in corner and "refused" not in corner


def test_the_section_takes_the_report_runs_and_draws_atomically(tmp_path, monkeypatch):
    """With the runs given it simulates nothing; the figure file appears whole (save_figure's rename)."""
    import vrs_symbolic.report.passage as rp
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import simulate

    monkeypatch.setattr(rp, "PASSAGE_SCENARIOS", ("passage-arrow3",))
    monkeypatch.setattr(rp, "REFUSED_CASE", ("passage-arrow3", 0.5))
    monkeypatch.setattr(rp, "HELD_OUT_CASES", ())
    result = simulate("passage-arrow3")
    runs = {"passage-arrow3": (result, compute_metrics(result))}
    monkeypatch.setattr("vrs_symbolic.sim.simulate", lambda *a, **k: pytest.fail("simulated again"))
    text = rp.section_passage(runs, tmp_path / "figures")
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == [rp.FIGURE_NAME]
    # arrow3-compact cannot fold below one footprint + margins: a 0.5 m door lacks at least 2 x 0.3 + 2 x 0.1 - 0.5 m
    missing = float(re.search(r"lacks (\d+\.\d+) m", text).group(1))
    assert missing >= 2 * 0.3 + 2 * 0.1 - 0.5 - 1e-3
    assert "`passage-arrow3`" in text and "passage-cross9" not in text.split("\n\n")[1]
