"""The whole controller on the module (vrs_onboard_update) and the path search wrapper (vrs_path_update).

The generated C is built on the host and driven by a small harness; the reference is the
simulator's own wiring of the linked loop (``controller_period_function``: the admitted
reference then the controller) and the numpy path code of ``paths/``.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from vrs_symbolic.codegen.bundle import BundleConfig, generate_bundle
from vrs_symbolic.codegen.onboard import PATH_TABLE_POINTS
from vrs_symbolic.params import GainSet
from vrs_symbolic.paths import Path
from vrs_symbolic.paths.table import default_window, path_table
from vrs_symbolic.symbolic.controllers import LawOptions
from vrs_symbolic.symbolic.frames import admittance_step_function
from vrs_symbolic.symbolic.loop import controller_period_function
from vrs_symbolic.symbolic.pursuit import lookahead_function

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="no host C compiler (cc) and make on PATH")

HARNESS = r"""
#include <stdio.h>
#include "vrs_module.h"

/* stdin: the configuration (gains, model, admittance, slot, v_hold, dt), then records of
   q V q_F V_F F phi ctrl ref (doubles); stdout: status, tau q_r V_r ctrl_next ref_next per record */
static int get(double *x, int n) { return (int)fread(x, sizeof(double), (size_t)n, stdin) == n; }
static void set(vrs_real *y, const double *x, int n) { int i; for (i = 0; i < n; ++i) y[i] = (vrs_real)x[i]; }
static void put(const vrs_real *y, int n) { int i; for (i = 0; i < n; ++i) { double v = (double)y[i]; fwrite(&v, sizeof v, 1, stdout); } }

int main(void)
{
  vrs_onboard_config config;
  vrs_onboard_input in;
  vrs_onboard_state state;
  vrs_onboard_output out;
  double buf[128];
  int L = VRS_ADMITTANCE_MAX_LINKS;
  if (!get(buf, VRS_MODULE_GAINS_SIZE + VRS_MODEL_SIZE + VRS_ADMITTANCE_SIZE + 4)) return 2;
  set(config.gains, buf, VRS_MODULE_GAINS_SIZE);
  set(config.model, buf + VRS_MODULE_GAINS_SIZE, VRS_MODEL_SIZE);
  set(config.admittance, buf + VRS_MODULE_GAINS_SIZE + VRS_MODEL_SIZE, VRS_ADMITTANCE_SIZE);
  set(config.slot, buf + VRS_MODULE_GAINS_SIZE + VRS_MODEL_SIZE + VRS_ADMITTANCE_SIZE, 2);
  config.v_hold = (vrs_real)buf[VRS_MODULE_GAINS_SIZE + VRS_MODEL_SIZE + VRS_ADMITTANCE_SIZE + 2];
  config.dt = (vrs_real)buf[VRS_MODULE_GAINS_SIZE + VRS_MODEL_SIZE + VRS_ADMITTANCE_SIZE + 3];
  while (get(buf, 10 + 2 * L + VRS_CTRL_STATE_SIZE + VRS_ADMITTED_REFERENCE_STATE_SIZE)) {
    double status;
    set(in.q, buf, 3); set(in.V, buf + 3, 2); set(in.q_F, buf + 5, 3); set(in.V_F, buf + 8, 2);
    set(in.F, buf + 10, L); set(in.phi, buf + 10 + L, L);
    set(state.ctrl, buf + 10 + 2 * L, VRS_CTRL_STATE_SIZE);
    set(state.ref, buf + 10 + 2 * L + VRS_CTRL_STATE_SIZE, VRS_ADMITTED_REFERENCE_STATE_SIZE);
    status = (double)vrs_onboard_update(&config, &in, &state, &out);
    fwrite(&status, sizeof status, 1, stdout);
    put(out.tau, 2); put(out.q_r, 3); put(out.V_r, 2);
    put(state.ctrl, VRS_CTRL_STATE_SIZE); put(state.ref, VRS_ADMITTED_REFERENCE_STATE_SIZE);
  }
  return 0;
}
"""

PATH_HARNESS = r"""
#include <stdio.h>
#include "vrs_module.h"

static vrs_real table_xy[2 * VRS_PATH_TABLE_POINTS];
static vrs_path_work work;

/* stdin: path_info, window, pursuit, the table; then records p v_F s_prev; stdout: status, projection kappa L_d
   target s_target s_remaining s_prev_next */
static int get(double *x, int n) { return (int)fread(x, sizeof(double), (size_t)n, stdin) == n; }
static void put(double v) { fwrite(&v, sizeof v, 1, stdout); }

int main(void)
{
  static double buf[2 * VRS_PATH_TABLE_POINTS];
  vrs_path_table table;
  vrs_path_config config;
  vrs_path_input in;
  vrs_path_state state;
  vrs_path_output out;
  int i;
  if (!get(buf, VRS_PATH_INFO_SIZE + VRS_PATH_WINDOW_SIZE + VRS_PURSUIT_SIZE)) return 2;
  for (i = 0; i < VRS_PATH_INFO_SIZE; ++i) table.info[i] = (vrs_real)buf[i];
  for (i = 0; i < VRS_PATH_WINDOW_SIZE; ++i) config.window[i] = (vrs_real)buf[VRS_PATH_INFO_SIZE + i];
  for (i = 0; i < VRS_PURSUIT_SIZE; ++i) config.pursuit[i] = (vrs_real)buf[VRS_PATH_INFO_SIZE + VRS_PATH_WINDOW_SIZE + i];
  if (!get(buf, 2 * VRS_PATH_TABLE_POINTS)) return 2;
  for (i = 0; i < 2 * VRS_PATH_TABLE_POINTS; ++i) table_xy[i] = (vrs_real)buf[i];
  table.xy = table_xy;
  if (vrs_path_table_check(&table) != VRS_OK) return 3;
  while (get(buf, 4)) {
    in.p[0] = (vrs_real)buf[0]; in.p[1] = (vrs_real)buf[1]; in.v_F = (vrs_real)buf[2];
    state.s_prev = (vrs_real)buf[3];
    put((double)vrs_path_update(&table, &config, &in, &state, &out, &work));
    for (i = 0; i < VRS_PATH_PROJECTION_SIZE; ++i) put((double)out.projection[i]);
    put((double)out.kappa); put((double)out.L_d); put((double)out.target[0]); put((double)out.target[1]);
    put((double)out.s_target); put((double)out.s_remaining); put((double)state.s_prev);
  }
  return 0;
}
"""


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    cache = {}

    def get(precision):
        if precision not in cache:
            out = tmp_path_factory.mktemp(f"onboard_{precision}")
            generate_bundle(out, BundleConfig(precision=precision))
            subprocess.run(["make", "-s", "-C", str(out), "lib"], check=True, capture_output=True)
            exes = {}
            for name, src in (("onboard", HARNESS), ("path", PATH_HARNESS)):
                (out / f"{name}_harness.c").write_text(src)
                exe = out / f"{name}_harness"
                subprocess.run(["cc", "-std=c99", "-O2", "-Wall", "-Werror", "-I", str(out), str(out / f"{name}_harness.c"),
                                str(out / "build" / "libvrs_bundle.a"), "-lm", "-o", str(exe)], check=True)
                exes[name] = exe
            cache[precision] = exes
        return cache[precision]

    return get


def _run(exe, data: np.ndarray, n_out: int) -> np.ndarray:
    proc = subprocess.run([str(exe)], input=np.ascontiguousarray(data, "<f8").tobytes(), capture_output=True, check=True)
    return np.frombuffer(proc.stdout, "<f8").reshape(-1, n_out)


def _onboard_samples(rng, n, gains):
    q = np.column_stack([rng.uniform(-20, 20, n), rng.uniform(-20, 20, n), rng.uniform(-np.pi, np.pi, n)])
    V = np.column_stack([rng.uniform(0, 3, n), rng.uniform(-1, 1, n)])
    q_F = q + np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(-0.5, 0.5, n)])
    V_F = np.column_stack([rng.uniform(0, 3, n), rng.uniform(-0.5, 0.5, n)])
    F = rng.uniform(0, 50, (n, 4)) * (rng.uniform(size=(n, 4)) < 0.7)
    phi = rng.uniform(-np.pi, np.pi, (n, 4))
    ctrl = np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), V + rng.uniform(-0.3, 0.3, (n, 2)),
                            rng.uniform(-0.3, 0.3, (n, 2)), np.ones(n)])
    ref = np.column_stack([q[:, 2] + rng.uniform(-0.3, 0.3, n), rng.uniform(0, 0.3, n), rng.uniform(-0.2, 0.2, (n, 2))])
    return q, V, q_F, V_F, F, phi, ctrl, ref


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "float"])
def test_onboard_update_is_the_linked_loops_controller_period(built, precision):
    gains = GainSet()
    rng = np.random.default_rng(5)
    n, dt, slot = 300, 0.1, np.array([1.5, 0.8])
    q, V, q_F, V_F, F, phi, ctrl, ref = _onboard_samples(rng, n, gains)
    if precision == "float":  # both sides see the same (rounded) numbers
        q, V, q_F, V_F, F, phi, ctrl, ref = (np.asarray(a, np.float32).astype(float)
                                             for a in (q, V, q_F, V_F, F, phi, ctrl, ref))
    config = np.concatenate([gains.module.to_vector(), gains.model.to_vector(), gains.admittance.to_vector(), slot,
                             [1e-3, dt]])
    records = np.column_stack([q, V, q_F, V_F, F, phi, ctrl, ref])
    c = _run(built(precision)["onboard"], np.concatenate([config, records.ravel()]), 1 + 2 + 3 + 2 + 7 + 4)
    assert np.all(c[:, 0] == 0), "every call succeeds"
    # reference: the simulator's controller period (linked loop) on the force the sensing gives
    sense = admittance_step_function().map(n)
    force = np.asarray(sense(ref[:, 2:4].T, F.T, phi.T, q[:, 2:3].T, gains.admittance.to_vector(), dt)[1]).T
    period = controller_period_function(LawOptions()).map(n)
    outs = period(np.column_stack([q, V]).T, ctrl.T, ref.T, q_F.T, V_F.T, force.T, np.zeros((5, n)),
                  np.tile(slot[:, None], (1, n)), gains.module.to_vector(), gains.model.to_vector(),
                  gains.admittance.to_vector(), dt)
    C_next, R_next, q_r, V_r, e, V_c, s, tau, tau_cmd = (np.asarray(o).T for o in outs)
    expected = np.column_stack([tau, q_r, V_r, C_next, R_next])
    err = np.abs(c[:, 1:] - expected) / np.maximum(np.abs(expected), 1.0)
    if precision == "double":
        assert err.max() <= 1e-12
    else:
        # the torques' backward difference of V_c amplifies float rounding (see parity.py): held loosely
        assert np.quantile(err, 0.99) <= 1e-4 and err.max() <= 1e-2


def _fig10_path():
    return Path.from_spec({"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1})


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "float"])
def test_path_update_follows_the_numpy_path_code(built, precision):
    path = _fig10_path()
    gains = GainSet()
    xy, info = path_table(path, PATH_TABLE_POINTS)
    rng = np.random.default_rng(6)
    n = 200
    s_prev = rng.uniform(0, 2 * path.length, n)
    p = path.point_at(s_prev) + rng.normal(0, 0.5, (n, 2))
    v = rng.uniform(0, 3, n)
    head = np.concatenate([info, default_window(path), gains.pursuit.to_vector()])
    c = _run(built(precision)["path"], np.concatenate([head, xy, np.column_stack([p, v, s_prev]).ravel()]), 1 + 4 + 6 + 1)
    assert np.all(c[:, 0] == 0)
    look = lookahead_function()
    for k in range(n):
        s_proj, _, cross = path.project(p[k], s_prev[k])
        kappa = path.curvature_ahead(s_proj)
        L_d = float(look(v[k], kappa, gains.pursuit.to_vector()))
        target, _ = path.lookahead_point(p[k], s_proj, L_d)
        tol = 1e-9 if precision == "double" else 2e-3  # float: metres of arc length up to 550 m, in float
        np.testing.assert_allclose(c[k, [1, 3, 5, 6, 7, 8, 11]], [s_proj, cross, kappa, L_d, *target, s_proj],
                                   rtol=0, atol=tol)
        assert np.isinf(c[k, 10])


def test_path_update_reports_a_window_it_cannot_search(built):
    path = Path.from_waypoints(np.column_stack([np.linspace(0, 30, 10), np.zeros(10)]), ds=0.05)  # 600 points
    gains = GainSet()
    xy, info = path_table(path, PATH_TABLE_POINTS)
    head = np.concatenate([info, default_window(path), gains.pursuit.to_vector()])
    c = _run(built("double")["path"], np.concatenate([head, xy, [5.0, 0.2, 1.0, 5.0]]), 12)
    assert c[0, 0] == 6  # VRS_ERR_PATH_WINDOW: 12 m of window at ds = 0.05 m is 242 segments, more than 64
    # the look-ahead (L_d = L0 = 2 m at rest: 3 L_d + 2 ds = 6.1 m) does not fit 64 segments of 0.05 m either
    small = np.concatenate([info, [0.5, 1.0], gains.pursuit.to_vector()])
    assert _run(built("double")["path"], np.concatenate([small, xy, [5.0, 0.2, 0.0, 5.0]]), 12)[0, 0] == 6
    coarse = path.resampled(0.25)  # the same line at 0.25 m: both searches fit
    xy, info = path_table(coarse, PATH_TABLE_POINTS)
    head = np.concatenate([info, default_window(coarse), gains.pursuit.to_vector()])
    ok = _run(built("double")["path"], np.concatenate([head, xy, [5.0, 0.2, 0.0, 5.0]]), 12)
    s_proj, _, _ = coarse.project([5.0, 0.2], 5.0)
    L_d = float(lookahead_function()(0.0, coarse.curvature_ahead(s_proj), gains.pursuit.to_vector()))
    target, _ = coarse.lookahead_point([5.0, 0.2], s_proj, L_d)
    assert ok[0, 0] == 0 and abs(ok[0, 1] - s_proj) < 1e-12 and np.allclose(ok[0, 7:9], target, rtol=0, atol=1e-12)


def test_a_copy_of_an_exported_function_calls_the_exported_symbol():
    # vrs_step holds CasADi's copy of ppc_pid_step: the bundle forwards it to vrs_ppc_pid_step (one copy of the code
    # in an image); a copy whose body differs from the exported one (here: one constant changed) is left alone
    from vrs_symbolic.codegen.bundle import render_bundle
    from vrs_symbolic.codegen.generated_c import share_exported_copies

    files = render_bundle(BundleConfig(precision="float")).files
    step = files["vrs_vrs_step.c"]
    assert re.search(r"int mem\) \{\n  return vrs_ppc_pid_step\(arg, res, iw, w, mem\);\n\}", step)
    sig = "(a)->(b)"
    head = "static int casadi_f{}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {{"
    exported = f"/* vrs_g:{sig} */\n{head.format(0)}\n  x = 1.F;\n  return 0;\n}}\n"
    same = f"/* g:{sig} */\n{head.format(3)}\n  x = 1.F;\n  return 0;\n}}\n"
    other = f"/* g:{sig} */\n{head.format(3)}\n  x = 2.F;\n  return 0;\n}}\n"
    out = share_exported_copies({"vrs_g": exported, "vrs_h": same, "vrs_k": other}, {"g": "vrs_g"})
    assert "return vrs_g(arg, res, iw, w, mem);" in out["vrs_h"] and "x = 1.F" not in out["vrs_h"]
    assert out["vrs_k"] == other and out["vrs_g"] == exported


def test_the_path_table_is_read_without_a_table_of_zeros():
    # CasADi reads a NULL input as zeros from a static array as large as its largest input: for path_xy
    # 2 x 2000 reals of flash. path_xy must not be NULL (the wrapper checks it): read directly; the other
    # inputs keep the fallback, from an array the size of the largest of them (here of a mapped window)
    from vrs_symbolic.codegen.bundle import render_bundle

    bundle = render_bundle(BundleConfig(precision="float"))
    c, h = bundle.files["vrs_path_search.c"], bundle.files["vrs_path_search.h"]
    zeros = int(re.search(r"static const casadi_real casadi_zeros\[(\d+)\]", c).group(1))
    assert 64 <= zeros < 2 * PATH_TABLE_POINTS // 4
    main = c[c.index("/* vrs_path_search:("):]
    assert re.search(r"= arg\[3\];", main) and "arg[3] ? arg[3] : casadi_zeros" not in main
    assert "arg[0] ? arg[0] : casadi_zeros" in c  # the others keep it
    assert "except path_xy: it must not be NULL" in h


@pytest.fixture(scope="module")
def onboard_m4(tmp_path_factory):
    """The float bundle's on-board image on a Cortex-M4F (footprint.onboard_footprint)."""
    from vrs_symbolic.codegen.check import _newlib_libm
    from vrs_symbolic.codegen.footprint import onboard_footprint

    cc = shutil.which("arm-none-eabi-gcc")
    if not (cc and shutil.which("arm-none-eabi-objdump") and _newlib_libm(cc)):
        pytest.skip("no arm-none-eabi-gcc with newlib (and objdump): the Cortex-M4F image cannot be linked")
    out = tmp_path_factory.mktemp("onboard_m4")
    generate_bundle(out, BundleConfig(precision="float"))
    subprocess.run(["make", "-s", "-C", str(out), "m4"], check=True, capture_output=True)
    return onboard_footprint(out / "build-m4")


@pytest.mark.slow
def test_onboard_image_stack_within_2_kib(onboard_m4):
    from vrs_symbolic.codegen.footprint import ONBOARD_STACK_TARGET

    stacks = onboard_m4["stack_bytes"]
    assert set(stacks) == {"vrs_onboard_update", "vrs_path_update", "vrs_pursuit_update", "vrs_estimator_step",
                           "vrs_vrs_step"}
    assert 0 < max(stacks.values()) <= ONBOARD_STACK_TARGET, stacks
    # every function of the image is accounted for by an object or the library: the parts sum to the .text,
    # in the -flto image and in the one linked from make m4's objects
    assert onboard_m4["lto"]
    for image in (onboard_m4, onboard_m4["objects"]):
        assert 0 <= image["image"]["text"] - sum(image["text_by_part"].values()) < 64, image
    # link-time optimisation drops code (cross-file inlining, identical functions merged), never adds it
    assert onboard_m4["image"]["text"] < onboard_m4["objects"]["image"]["text"]
    # no zeros for a NULL path table in flash (2 x 2000 floats = 16000 B): the image's constants are small
    assert onboard_m4["image"]["rodata"] < 4 * PATH_TABLE_POINTS, onboard_m4["image"]


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the on-board image is 31300 B of .text with -flto (33176 B from the objects: "
                                      "path_search 13.4 KB, libm 7.9 KB, estimator 4.1 KB); without path_search and "
                                      "the estimator it is already 12692 B, leaving 3.7 KB for 17.5 KB of them "
                                      "(docs/firmware.rst): over issue 24's 16 KiB")
def test_onboard_image_text_within_16_kib(onboard_m4):
    from vrs_symbolic.codegen.footprint import ONBOARD_TEXT_TARGET

    assert onboard_m4["image"]["text"] <= ONBOARD_TEXT_TARGET, onboard_m4["text_by_part"]
