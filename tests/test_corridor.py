"""Corridors (issue 21, step 1): widths from CSV files and [[passage]] tables, checked against
hand-computed references."""

from __future__ import annotations

import io
import math
import pathlib

import numpy as np
import pytest

from vrs_symbolic.paths import Path, PathError
from vrs_symbolic.paths.corridor import Corridor, signed_offsets
from vrs_symbolic.paths.io import read_corridor, read_csv
from vrs_symbolic.scenarios import Scenario

RACETRACKS = pathlib.Path(__file__).resolve().parents[2] / "shared" / "data" / "racetracks"  # ../shared beside the checkout


def test_passage_tables_give_a_step_corridor_with_offset():
    c = Corridor.from_passages([{"s_start_m": 10.0, "s_end_m": 20.0, "width_m": 3.0, "offset_m": 0.5}], 50.0)
    assert c.left_at(5.0) == math.inf and c.right_at(25.0) == math.inf
    assert c.left_at(15.0) == pytest.approx(2.0) and c.right_at(15.0) == pytest.approx(1.0)
    # the bounds hold on the closed interval, ends included
    assert c.left_at(10.0) == pytest.approx(2.0) and c.right_at(20.0) == pytest.approx(1.0)
    assert c.clearance(15.0, 1.5, radius=0.25) == pytest.approx(0.25)
    assert c.clearance(15.0, -1.5, radius=0.0) == pytest.approx(-0.5)
    assert c.bounded_spans() == [(10.0, 20.0)]


@pytest.mark.parametrize("table, match", [
    ({"s_start_m": 10.0, "s_end_m": 5.0, "width_m": 3.0}, "s_end_m"),
    ({"s_start_m": 1.0, "s_end_m": 5.0, "width_m": -3.0}, "width_m"),
    ({"s_start_m": 1.0, "s_end_m": 60.0, "width_m": 3.0}, "path length"),
    ({"s_start_m": 1.0, "width_m": 3.0}, "missing key 's_end_m'"),
    ({"s_start_m": 1.0, "s_end_m": 5.0, "width_m": 3.0, "wdith": 1}, "unknown key"),
])
def test_bad_passage_tables_are_named(table, match):
    with pytest.raises(PathError, match=match):
        Corridor.from_passages([table], 50.0)


def test_overlapping_passages_are_refused():
    with pytest.raises(PathError, match="overlaps passage 1"):
        Corridor.from_passages([{"s_start_m": 1.0, "s_end_m": 5.0, "width_m": 3.0},
                                {"s_start_m": 4.0, "s_end_m": 8.0, "width_m": 3.0}], 50.0)


def test_width_column_of_a_csv():
    text = "x,y,width_m\n0,0,4\n10,0,2\n20,0,2\n"
    c = read_corridor(io.StringIO(text))
    assert c.length == pytest.approx(20.0)
    # linear between the rows: at x = 5 the width is 3, centred
    assert c.width_at(5.0) == pytest.approx(3.0)
    assert c.left_at(15.0) == pytest.approx(1.0) and c.right_at(15.0) == pytest.approx(1.0)
    scaled = read_corridor(io.StringIO(text), scale=2.0)
    assert scaled.length == pytest.approx(40.0) and scaled.width_at(10.0) == pytest.approx(6.0)


def test_a_csv_without_widths_has_no_corridor():
    assert read_corridor(io.StringIO("x,y\n0,0\n1,0\n")) is None
    assert read_corridor(io.StringIO("0,0\n1,0\n")) is None


@pytest.mark.parametrize("text, match", [
    ("# x_m,y_m,w_tr_right_m\n0,0,1\n1,0,1\n", "pair"),
    ("x,y,width_m\n0,0,4\n10,0,-1\n", "line 3.*width_m"),
    ("x,y,width_m\n0,0,4\n10,0\n", "line 3.*width_m"),
])
def test_bad_width_columns_are_named(text, match):
    with pytest.raises(PathError, match=match):
        read_corridor(io.StringIO(text))


@pytest.mark.skipif(not (RACETRACKS / "Monza.csv").is_file(), reason="needs ../shared/data/racetracks")
def test_racetrack_widths_are_kept_per_side():
    file = RACETRACKS / "Monza.csv"
    raw = np.loadtxt(file, delimiter=",", comments="#")
    c = read_corridor(file, closed=True)
    path = read_csv(file, closed=True)
    assert c.length == pytest.approx(path.length, rel=1e-12)
    # at the waypoints themselves the bounds are the file's values (right = column 3, left = column 4)
    s_rows = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(raw[:, :2], axis=0).T))])
    for k in (0, 100, 517):
        assert c.right_at(s_rows[k]) == pytest.approx(raw[k, 2])
        assert c.left_at(s_rows[k]) == pytest.approx(raw[k, 3])


def test_scenario_passage_tables_are_checked_and_build_the_corridor():
    base = {"name": "p", "path": {"kind": "line", "length": 40.0}}
    sc = Scenario.from_dict({**base, "passage": [{"s_start_m": 5, "s_end_m": 15, "width_m": 2.5}]})
    path = Path.from_waypoints([[0, 0], [40, 0]])
    assert sc.corridor(path).width_at(10.0) == pytest.approx(2.5)
    assert Scenario.from_dict(base).corridor(path) is None
    with pytest.raises(ValueError, match="passage 1: unknown key"):
        Scenario.from_dict({**base, "passage": [{"s_start_m": 5, "s_end_m": 15, "width": 2.5}]})
    with pytest.raises(ValueError, match="passage 1: missing key 'width_m'"):
        Scenario.from_dict({**base, "passage": [{"s_start_m": 5, "s_end_m": 15}]})


def test_signed_offsets_on_a_circle():
    R = 10.0
    t = np.linspace(0, 2 * np.pi, 2001)
    path = Path.from_waypoints(np.column_stack([R * np.cos(t), R * np.sin(t)]), closed=True, ds=0.05)
    # counter-clockwise: left is the inside; a point at radius R - 0.7 is 0.7 m to the left
    s, d = signed_offsets(path, [[(R - 0.7) * np.cos(1.0), (R - 0.7) * np.sin(1.0)],
                                 [(R + 0.3) * np.cos(2.0), (R + 0.3) * np.sin(2.0)]], [R * 1.0, R * 2.0])
    assert d == pytest.approx([0.7, -0.3], abs=2e-3)
    assert s == pytest.approx([R * 1.0, R * 2.0], abs=5e-3)
