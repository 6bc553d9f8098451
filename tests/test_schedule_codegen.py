"""The slot schedule's C reaching the user (issue 21, item 5): ``vrs codegen --schedule`` writes the
interpolation next to the bundle and ``--check`` proves its parity at both precisions. The C is
held against the schedule's own splines (scipy), not only against the CasADi Function."""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess

import numpy as np
import pytest

from vrs_symbolic.formation import load_formation
from vrs_symbolic.paths import Path
from vrs_symbolic.paths.corridor import Corridor
from vrs_symbolic.schedule import PlannerSettings, plan_passage

from helpers import vrs

needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def door_schedule():
    """arrow3-compact through a 1.6 m door on a straight 40 m path (a planned schedule of one window)."""
    path = Path.from_waypoints([[0.0, 0.0], [40.0, 0.0]], ds=0.1)
    corridor = Corridor.from_passages([{"s_start_m": 15.0, "s_end_m": 25.0, "width_m": 1.6}], 40.0)
    res = plan_passage(load_formation("arrow3-compact"), path, corridor, v_vrs=1.0, v_module_max=4.0,
                       settings=PlannerSettings(margin_m=0.05))
    assert res.feasible
    return res.schedule


@pytest.fixture()
def slots_file(tmp_path, door_schedule):
    f = tmp_path / "slots.toml"
    door_schedule.save(f)
    return f


def _compiled(c_file, tmp_path, precision):
    lib = tmp_path / f"{precision}.so"
    cc = shutil.which("cc") or shutil.which("gcc")
    flags = ["-Werror=double-promotion"] if precision == "float" else []
    subprocess.run([cc, "-O2", "-shared", "-fPIC", *flags, "-o", str(lib), str(c_file), "-lm"], check=True)
    return ctypes.CDLL(str(lib))


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_exported_c_gives_the_splines_slot_and_its_rates(tmp_path, door_schedule, precision):
    """The C at s against the schedule's cubic splines: l = |p|, th = atan2(y, x), l-dot = p . p' s-dot / l."""
    from vrs_symbolic.codegen.schedule_export import _c_function, export_schedule_c

    w = door_schedule.windows[0]
    K = len(w.stations)
    export_schedule_c(door_schedule, tmp_path / "c", precision=precision)
    real = ctypes.c_float if precision == "float" else ctypes.c_double
    call = _c_function(_compiled(tmp_path / "c" / f"vrs_scheduled_slot_k{K}.c", tmp_path, precision),
                       f"scheduled_slot_k{K}", real)
    tol = 1e-4 if precision == "float" else 1e-9
    s_dot = 0.9
    for s in np.linspace(w.s_start + 0.3, w.s_end - 0.3, 9):
        p, dp, _ = w.positions(s)  # scipy's splines
        for i in range(len(door_schedule.names)):
            cx, cy = w.coefficients(i)
            th0 = math.atan2(*door_schedule.nominal[i, ::-1])
            out = call([[s], [s_dot], [0.0], w.stations, cx.ravel(order="F"), cy.ravel(order="F"), [th0]], 6)
            l = math.hypot(*p[i])
            assert out[0] == pytest.approx(l, abs=tol)
            assert math.remainder(out[1] - math.atan2(p[i, 1], p[i, 0]), 2 * math.pi) == pytest.approx(0.0, abs=tol)
            assert out[2] == pytest.approx(float(p[i] @ dp[i]) * s_dot / l, abs=10 * tol)


def test_codegen_writes_the_schedule_c_next_to_the_bundle(tmp_path, capsys, slots_file, door_schedule):
    out = tmp_path / "c-out"
    code, stdout, err = vrs(capsys, "codegen", "--out", out, "--schedule", slots_file)
    assert code == 0, err
    K = len(door_schedule.windows[0].stations)
    names = sorted(p.name for p in (out / "schedule").iterdir())
    assert names == sorted([f"vrs_scheduled_slot_k{K}.c", f"vrs_scheduled_slot_k{K}.h", "vrs_schedule_data.c",
                            "vrs_schedule_data.h"])
    assert "schedule files" in stdout
    # the data holds the schedule file's breaks to the last digit
    assert repr(float(door_schedule.windows[0].stations[3])) in (out / "schedule" / "vrs_schedule_data.c").read_text()


def test_codegen_schedule_refuses_a_scenario_without_one_before_writing(tmp_path, capsys):
    out = tmp_path / "never"
    code, _, err = vrs(capsys, "codegen", "--out", out, "--schedule", "fig6")
    assert code == 2 and "--schedule" in err and "formation_schedule" in err
    assert not out.exists()


def test_export_refuses_an_unknown_precision(tmp_path, door_schedule):
    from vrs_symbolic.codegen.schedule_export import export_schedule_c, schedule_parity

    with pytest.raises(ValueError, match=r"precision: expected one of \('double', 'float'\), got 'half'"):
        export_schedule_c(door_schedule, tmp_path, precision="half")
    with pytest.raises(ValueError, match="precision"):
        schedule_parity(door_schedule, tmp_path, precision="single")


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "float"])
def test_codegen_check_proves_the_schedule_parity(tmp_path, capsys, precision):
    """A scenario with [formation_schedule] plan = true: planned, written and checked (the bundle too)."""
    import json

    out = tmp_path / "c-out"
    code, stdout, err = vrs(capsys, "codegen", "--out", out, "--schedule", "passage-arrow3", "--check", "--no-cross",
                            "--samples", "20", "--precision", precision)
    assert code == 0, stdout + err
    line = next(x for x in stdout.splitlines() if "schedule-parity" in x)
    assert line.startswith("[     ok]") and f"({precision})" in line
    report = json.loads((out / "check_report.json").read_text())
    step = next(s for s in report["steps"] if s["name"] == "schedule-parity")
    assert step["max_error"] <= (1e-12 if precision == "double" else 1e-5)


def test_an_unknown_schedule_source_is_named_after_the_argument():
    from vrs_symbolic.params import ParamError
    from vrs_symbolic.sim.scenario_plan import schedule_for

    with pytest.raises(ParamError, match=r"--schedule: 'nosuch' is neither a schedule file .* nor a scenario"):
        schedule_for("nosuch", where="--schedule")
