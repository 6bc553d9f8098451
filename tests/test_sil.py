"""Software in the loop: ``vrs simulate --controller c`` steps the plant with the generated C controllers.

The reference is the same run with the CasADi controllers (the simulator's own loop); the C
comes from the bundle of ``vrs codegen`` built as the host shared library.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from vrs_symbolic.codegen.sil import c_module_step, controller_label
from vrs_symbolic.sim import law_options, plan_loop, simulate

needs_cc = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                              reason="no host C compiler (cc) and make on PATH")


@pytest.fixture(scope="module")
def c_steps(tmp_path_factory):
    cache = tmp_path_factory.mktemp("sil_cache")
    built = {}

    def get(scenario, precision):
        sc, gs, _, _ = plan_loop(scenario).inputs
        key = (law_options(sc, gs), precision)
        if key not in built:
            built[key] = c_module_step(key[0], precision, cache=cache)
        return built[key]

    return get



def test_controller_label_and_bad_input():
    assert controller_label("casadi", None) == "casadi"
    assert controller_label("c", None) == "c-double" and controller_label("c", "float") == "c-float"
    with pytest.raises(ValueError, match="precision"):
        controller_label("casadi", "float")
    with pytest.raises(ValueError, match="controller"):
        controller_label("fortran", None)
    with pytest.raises(ValueError, match="precision"):
        controller_label("c", "half")


@needs_cc
@pytest.mark.parametrize("scenario", ["fig10", "exp2"])
def test_c_double_loop_equals_the_casadi_loop(c_steps, scenario):
    ref = simulate(scenario, duration_s=8.0)
    c_step = c_steps(scenario, "double")
    assert c_step.name() == "vrs_module_step"  # casadi.external on the bundle's shared library, not the CasADi law
    sil = simulate(scenario, duration_s=8.0, module_loop="python", module_step=c_step)
    a, b = np.asarray(ref.modules.X), np.asarray(sil.modules.X)
    assert a.shape == b.shape and np.all(np.isfinite(a))
    assert np.max(np.abs(a - b)) <= 1e-9  # metres, radians, m/s


@pytest.mark.slow
@needs_cc
def test_c_float_loop_tracks_the_double_one(c_steps):
    ref = simulate("fig10", duration_s=8.0)
    sil = simulate("fig10", duration_s=8.0, module_loop="python", module_step=c_steps("fig10", "float"))
    a, b = np.asarray(ref.modules.X), np.asarray(sil.modules.X)
    assert np.all(np.isfinite(b))
    deviation = np.max(np.abs(a[..., :2] - b[..., :2]))
    assert 0 < deviation <= 1e-3  # float: not bit-equal, and close (metres)


@pytest.mark.slow
@needs_cc
def test_cli_records_the_controller(tmp_path, monkeypatch, capsys):
    from vrs_symbolic.cli import main

    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["simulate", "fig10", "--duration", "2", "--controller", "c", "--out", str(tmp_path / "c"),
                 "--no-plots"]) == 0
    assert json.loads((tmp_path / "c" / "metrics.json").read_text())["config"]["controller"] == "c-double"
    assert main(["simulate", "fig10", "--duration", "2", "--out", str(tmp_path / "casadi"), "--no-plots"]) == 0
    assert json.loads((tmp_path / "casadi" / "metrics.json").read_text())["config"]["controller"] == "casadi"
    assert main(["simulate", "fig10", "--precision", "float", "--out", str(tmp_path / "bad")]) == 2
    assert "precision" in capsys.readouterr().err
