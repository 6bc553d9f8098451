"""A path of one's own runs to its end (open) or for one lap (closed) unless a duration is given."""

import json
import math

import numpy as np
import pytest

from vrs_symbolic.cli import main
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import PursuitGains
from vrs_symbolic.paths import Path
from vrs_symbolic.sim import PATH_TIME_CAP_S, duration_to_path_end, simulate
from vrs_symbolic.sim.vrs import END_TOLERANCE_M


def _circle(radius=25.0, n=120):
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return Path.from_waypoints(np.column_stack([radius * np.cos(th), radius * np.sin(th)]), closed=True)


def test_duration_bound_closed_form():
    # 1.5 * 1000 m / 5 m/s + 20 s; and the cap for a very long path
    straight = Path.from_waypoints([[0.0, 0.0], [1000.0, 0.0]])
    assert duration_to_path_end(straight, PursuitGains(v_max=5.0)) == pytest.approx(1.5 * 200.0 + 20.0)
    far = Path.from_waypoints([[0.0, 0.0], [4e5, 0.0]])  # within the resampling limit of 2e6 samples
    assert duration_to_path_end(far, PursuitGains(v_max=1.0)) == PATH_TIME_CAP_S  # 1.5 * 4e5 s + 20 s > the cap


def test_open_path_runs_to_its_end_past_the_scenario_duration():
    # fig6 lasts 150 s; 900 m at 5 m/s need more than that
    end = np.array([900.0, 0.0])
    path = Path.from_waypoints([[0.0, 0.0], [450.0, 20.0], end])
    m = compute_metrics(simulate("fig6", path=path))
    assert m["vrs_reached_end"] is True
    assert m["duration_s"] > 150.0
    assert m["config"]["duration_source"] == "path end"
    r = simulate("fig6", path=path)
    last = np.array([r.vrs["x"][-1], r.vrs["y"][-1]])
    assert np.linalg.norm(last - end) < END_TOLERANCE_M + 0.05


def test_closed_path_stops_after_one_lap():
    path = _circle()
    r = simulate("fig6", path=path)
    m = compute_metrics(r)
    assert m["vrs_reached_end"] is True
    s = r.vrs["s"]
    assert s[-1] >= path.length and s[-2] < path.length  # stopped at the first instant past one lap
    # one lap cannot be faster than at the top speed
    assert m["duration_s"] >= path.length / r.gains.pursuit.v_max


def test_duration_overrides_the_path_end():
    m = compute_metrics(simulate("fig6", path=_circle(), duration_s=12.0))
    assert m["duration_s"] == pytest.approx(12.0)
    assert m["vrs_reached_end"] is False
    assert m["config"]["duration_source"] == "duration_s"


def test_scenario_without_path_keeps_its_duration():
    m = compute_metrics(simulate("fig8a"))
    assert m["config"]["duration_source"] == "scenario"
    assert m["config"]["duration_bound_s"] == 150.0


def test_cli_notes_an_unreached_end(tmp_path, capsys):
    csv = tmp_path / "track.csv"
    th = np.linspace(0.0, 2 * math.pi, 60, endpoint=False)
    rows = "\n".join(f"{30 * math.cos(t):.6f},{30 * math.sin(t):.6f},5.0,5.0" for t in th)
    csv.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + rows + "\n")
    assert main(["simulate", "fig6", "--path", str(csv), "--closed", "--duration", "5", "--no-plots",
                 "--out", str(tmp_path / "o")]) == 0
    assert "did not reach the end" in capsys.readouterr().err
    assert main(["simulate", "fig6", "--path", str(csv), "--closed", "--no-plots", "--out", str(tmp_path / "o2")]) == 0
    metrics = json.loads((tmp_path / "o2" / "metrics.json").read_text())
    assert metrics["vrs_reached_end"] is True
    assert "did not reach the end" not in capsys.readouterr().err
