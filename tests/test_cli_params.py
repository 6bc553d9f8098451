"""CLI contract (exit codes, outputs) and parameter files."""

import json
import subprocess
import sys

import numpy as np
import pytest

from vrs_symbolic.cli import main
from vrs_symbolic.params import GainSet, ModuleGains, ParamError, load_gains, save_gains


def test_simulate_writes_metrics_and_trajectory(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "fig10", "--duration", "3", "--out", str(out), "--no-plots"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == "fig10" and m["n_modules"] == 9 and m["diverged"] is False
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["vrs_x", "vrs_y", "t"] and "centre_pos_err" in header
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temp files


def test_simulate_with_a_waypoint_path_starts_on_it(tmp_path):
    csv = tmp_path / "track.csv"
    csv.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,7.5,7.5\n20,0,7.5,7.5\n20,20,7,7\n")
    out = tmp_path / "o"
    assert main(["simulate", "fig10", "--path", str(csv), "--scale", "0.5", "--duration", "5", "--out", str(out), "--no-plots"]) == 0
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert rows[0, 0] == pytest.approx(0.0) and rows[0, 1] == pytest.approx(0.0)  # VRS on the first point
    assert rows[0, header.index("vrs_th")] == pytest.approx(0.0)  # heading along the first leg
    err0 = [rows[0, i] for i, c in enumerate(header) if c.endswith("_pos_err")]
    assert len(err0) == 9 and max(err0) < 1e-12  # modules start in their slots
    m = json.loads((out / "metrics.json").read_text())
    assert m["config"]["path_length_m"] == pytest.approx(20.0, rel=1e-6)  # scaled by 0.5


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "fig99"], "known scenarios"),
    (["simulate", "fig6", "--gains", "nope"], "known gain sets"),
    (["simulate", "fig6", "--rate", "-1"], "--rate"),
    (["simulate", "fig10", "--formation", "hexagon"], "known"),
])
def test_bad_input_exits_2_with_a_one_line_reason(argv, needle, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_bad_csv_names_the_line(tmp_path, capsys):
    csv = tmp_path / "bad.csv"
    csv.write_text("x,y\n0,0\n1,abc\n2,2\n")
    assert main(["simulate", "fig6", "--path", str(csv), "--out", str(tmp_path)]) == 2
    assert "3" in capsys.readouterr().err


def test_console_script_help_and_usage_error():
    r = subprocess.run([sys.executable, "-m", "vrs_symbolic.cli", "simulate", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "--path" in r.stdout
    r = subprocess.run([sys.executable, "-m", "vrs_symbolic.cli", "simulate"], capture_output=True, text=True)
    assert r.returncode == 2


def test_gain_file_round_trip(tmp_path):
    g = load_gains("paper").with_module_gains(K_x=1.25)
    save_gains(g, tmp_path / "g.toml")
    back = load_gains(tmp_path / "g.toml")
    assert back.module.K_x == 1.25 and back.to_dict() == g.to_dict()
    assert load_gains("paper").module == ModuleGains()  # the paper's values are the defaults


@pytest.mark.parametrize("bad", [dict(K_y=0.0), dict(K_y=-3.2), dict(K_x=float("nan")), dict(gamma=-1.0), dict(K_x="1")])
def test_bad_gains_are_refused_with_their_name(bad):
    with pytest.raises(ParamError) as exc:
        ModuleGains(**bad)
    assert next(iter(bad)) in str(exc.value)


def test_unknown_gain_keys_are_refused(tmp_path):
    (tmp_path / "g.toml").write_text("[module]\nK_z = 1.0\n")
    with pytest.raises(ParamError, match="K_z"):
        load_gains(tmp_path / "g.toml")
    with pytest.raises(ParamError, match="unknown table"):
        GainSet.from_dict({"modul": {}})
