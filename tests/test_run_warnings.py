"""A run that is bad but did not diverge says so: one line on stderr, recorded in metrics.json."""

import json
import subprocess
import sys

import numpy as np

from vrs_symbolic.formation import Formation
from vrs_symbolic.metrics import WARN_ERROR_FLOOR_M, WARN_SATURATION_FRACTION, run_warnings

from helpers import REPO, checkout_env

LINE = Formation(names=("a", "b"), l=(0.0, 1.5), theta=(0.0, np.pi))


def _m(**kw):
    return {"diverged": False, "torque_saturation_fraction": 0.0, "max_pos_err_after_5s_m": 0.1} | kw


def test_thresholds():
    assert run_warnings(_m(), LINE) == []
    assert run_warnings(_m(torque_saturation_fraction=WARN_SATURATION_FRACTION), LINE) == []  # not more than
    (w,) = run_warnings(_m(torque_saturation_fraction=0.36), LINE)
    assert "36 %" in w and "saturate" in w
    assert run_warnings(_m(max_pos_err_after_5s_m=1.5), LINE) == []  # the scale is max(l) = 1.5 m
    (w,) = run_warnings(_m(max_pos_err_after_5s_m=16.8), LINE)
    assert "16.8 m" in w and "1.5 m" in w
    tight = Formation(names=("a",), l=(0.0,), theta=(0.0,))  # the floor applies below it
    assert run_warnings(_m(max_pos_err_after_5s_m=WARN_ERROR_FLOOR_M * 1.01), tight) != []
    assert len(run_warnings(_m(torque_saturation_fraction=0.5, max_pos_err_after_5s_m=9.0), LINE)) == 2
    assert run_warnings(_m(diverged=True, max_pos_err_after_5s_m=99.0), LINE) == []  # diverged has its own flag
    assert run_warnings(_m(max_pos_err_after_5s_m=99.0), None) == []  # VRS only


def _simulate(tmp_path, *args):
    proc = subprocess.run([sys.executable, "-m", "vrs_symbolic.cli", "simulate", *args, "--no-plots",
                           "--out", str(tmp_path / "run")], cwd=tmp_path, env=checkout_env(), capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc, json.loads((tmp_path / "run" / "metrics.json").read_text())


def test_a_saturated_run_warns(tmp_path):
    # the paper's gains with a tenth of the torque: the tracks saturate, the modules fall behind
    paper = (REPO / "gains" / "paper.toml").read_text(encoding="utf-8")
    assert "tau_max = 20.0" in paper
    (tmp_path / "weak.toml").write_text(paper.replace("tau_max = 20.0", "tau_max = 2.0"), encoding="utf-8")
    proc, metrics = _simulate(tmp_path, "exp1", "--gains", str(tmp_path / "weak.toml"), "--duration", "20")
    assert not metrics["diverged"] and metrics["torque_saturation_fraction"] > WARN_SATURATION_FRACTION
    assert metrics["run_warnings"] and "saturate" in metrics["run_warnings"][0]
    lines = proc.stderr.splitlines()
    for warning in metrics["run_warnings"]:  # each one line on stderr, as recorded
        assert f"vrs simulate: warning: {warning}" in lines


def test_a_good_run_does_not_warn(tmp_path):
    proc, metrics = _simulate(tmp_path, "exp1", "--duration", "20")
    assert metrics["run_warnings"] == [] and "torque" not in proc.stderr and "scale" not in proc.stderr
