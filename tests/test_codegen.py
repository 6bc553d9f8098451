"""C code generation: generation, strict host build, parity, wrapper, provenance, ARM.

One ``run_check`` per precision (module-scoped fixture) builds the bundle on the host, runs the
parity harness, the closed loop, and the ARM steps where the toolchains exist; the tests assert
on its report and on the kept build. ARM tests skip with the reason the check recorded.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from vrs_symbolic import __version__
from vrs_symbolic.codegen import postprocess as pp
from vrs_symbolic.codegen.bundle import BundleConfig, generate_bundle, render_bundle, write_bundle
from vrs_symbolic.codegen.check import DOUBLE_SYMBOL, run_check
from vrs_symbolic.codegen.functions import (
    ExportOptions,
    exported_functions,
    graph_digest,
    layout_digest,
    undocumented_parameters,
)
from vrs_symbolic.codegen.parity import TOLERANCES, sample_count
from vrs_symbolic.symbolic.backstepping import kinematic_law_function
from vrs_symbolic.symbolic.controller import module_step_function
from vrs_symbolic.symbolic.pursuit import lookahead_function, ppc_pid_step_function
from vrs_symbolic.symbolic.smc import asmc_step_function

STRICT = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion", "-O2"]
HAVE_CC = shutil.which("cc") is not None and shutil.which("make") is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no host C compiler (cc) and make on PATH")


# --- fixtures ----------------------------------------------------------------------------------

#: The host builds of run_check (the ``checked`` fixture) and their checks are the slow tier.
PRECISIONS = [pytest.param("double", marks=pytest.mark.slow), pytest.param("float", marks=pytest.mark.slow)]

@pytest.fixture(scope="module")
def checked(tmp_path_factory):
    """precision -> (bundle, report, scratch build folder), built once per module."""
    if not HAVE_CC:
        pytest.skip("no host C compiler (cc) and make on PATH")
    cache = {}

    def get(precision: str):
        if precision not in cache:
            out = tmp_path_factory.mktemp(f"bundle_{precision}")
            work = tmp_path_factory.mktemp(f"work_{precision}")
            bundle = generate_bundle(out / "c", BundleConfig(precision=precision))
            report = run_check(bundle, samples=10_000, keep_work=work)
            cache[precision] = (bundle, report, work)
        return cache[precision]

    return get


def _step(report, name):
    step = report.step(name)
    if step.status == "skipped":
        pytest.skip(f"{name}: {step.summary}")
    return step


# --- generation ---------------------------------------------------------------------------------

def test_exports_are_the_symbolic_layer_functions():
    from vrs_symbolic.symbolic.estimator import estimator_step_function
    from vrs_symbolic.codegen.onboard import PATH_TABLE_POINTS, PATH_WINDOW_SEGMENTS, VRS_STEP_SUBSTEPS
    from vrs_symbolic.symbolic.loop import vrs_step_function
    from vrs_symbolic.symbolic.frames import admittance_step_function, admitted_reference_function, module_reference_function
    from vrs_symbolic.symbolic.pathsearch import path_search_function

    # One source of truth: the exported graphs are byte-identical to the simulator's Functions.
    built = {"kinematic_law": kinematic_law_function(), "asmc_step": asmc_step_function(),
             "module_step": module_step_function(), "ppc_pid_step": ppc_pid_step_function(),
             "lookahead": lookahead_function(), "admittance_step": admittance_step_function(),
             "estimator_step": estimator_step_function(), "module_reference": module_reference_function(),
             "admitted_reference": admitted_reference_function(),
             "path_search": path_search_function(PATH_TABLE_POINTS, PATH_WINDOW_SEGMENTS, PATH_WINDOW_SEGMENTS),
             "vrs_step": vrs_step_function(VRS_STEP_SUBSTEPS)}
    exports = {e.key: e.function for e in exported_functions()}
    assert set(exports) == set(built)
    for key, f in built.items():
        assert graph_digest(exports[key]) == graph_digest(f), key


def test_exported_reference_is_eq_2_and_its_time_derivative():
    # Independent reference: the slot point p_F + R(th_F) l [cos th_i, sin th_i] of a VRS on a circle in
    # closed form, differentiated by central differences, gives the exported q_r and V_r (no force).
    exports = {e.key: e.function for e in exported_functions()}
    v_F, omega_F, l, th_i, t = 1.3, 0.4, 2.0, 0.7, 0.9

    def vrs(t):
        th = omega_F * t
        return np.array([v_F / omega_F * np.sin(th), v_F / omega_F * (1 - np.cos(th)), th])

    def slot_point(t):
        x, y, th = vrs(t)
        return np.array([x + l * np.cos(th + th_i), y + l * np.sin(th + th_i)])

    h = 1e-5
    p_dot = (slot_point(t + h) - slot_point(t - h)) / (2 * h)
    for key, state in (("module_reference", [0.5, 0.0]), ("admitted_reference", [0.5, 0.0, 0.0, 0.0])):
        f = exports[key]
        args = [vrs(t), [v_F, omega_F], [l, th_i], [0.0, 0.0], state]
        args += ([[0.0, 0.0]] if key == "admitted_reference" else []) + [[1.0, 1.0], 0.1, 1e-3]
        q_r, V_r, _ = (np.asarray(o).ravel() for o in f(*args))
        np.testing.assert_allclose(q_r[:2], slot_point(t), atol=1e-12)
        np.testing.assert_allclose(V_r[0], np.hypot(*p_dot), rtol=1e-8)
        np.testing.assert_allclose(q_r[2], np.arctan2(p_dot[1], p_dot[0]), atol=1e-8)
        assert V_r[1] == omega_F  # eq (12), the "vrs" reading


def test_options_select_the_law_variant():
    exports = {e.key: e for e in exported_functions(ExportOptions(resolution="previous", mapping="direct"))}
    assert graph_digest(exports["module_step"].function) == graph_digest(module_step_function("previous", "direct"))
    with pytest.raises(ValueError, match="mapping"):
        ExportOptions(mapping="swapped_tracks")  # exists only to show a wrong mapping fails


def test_every_parameter_has_a_documented_unit():
    assert undocumented_parameters() == []


def test_render_is_deterministic_and_complete():
    a = render_bundle(BundleConfig(precision="float"))
    b = render_bundle(BundleConfig(precision="float"))
    assert a.files == b.files
    for key in ("kinematic_law", "asmc_step", "module_step", "ppc_pid_step", "lookahead", "admittance_step",
                "estimator_step", "module_reference", "admitted_reference", "path_search", "vrs_step"):
        assert f"vrs_{key}.c" in a.files and f"vrs_{key}.h" in a.files
    for name in ("vrs_module.h", "vrs_module.c", "vrs_layout.h", "main.c", "Makefile", "README.md",
                 "vrs_parity.c", "MANIFEST.json"):
        assert name in a.files
    # the module wrapper takes the measured force and direction per connector
    assert "vrs_real F[VRS_ADMITTANCE_MAX_LINKS];" in a.files["vrs_module.h"]
    assert "vrs_admittance_update(" in a.files["vrs_module.c"]


def test_provenance_at_the_top_of_every_file():
    bundle = render_bundle(BundleConfig(precision="double"))
    prov = bundle.provenance
    assert prov["casadi"] == ca.__version__ and prov["toolkit"] == f"vrs-symbolic {__version__}"
    assert prov["layout_sha256"] == layout_digest()
    for name, text in bundle.files.items():
        head = text[:1500]
        if name.endswith(".json"):
            assert next(iter(json.loads(text))) == "provenance"
            continue
        start = {"Makefile": "# Generated by vrs codegen", "README.md": "<!--\n  Generated by vrs codegen"}.get(
            name, "/*\n * Generated by vrs codegen")
        assert text.startswith(start), name
        assert f"casadi: {ca.__version__}" in head and f"vrs-symbolic {__version__}" in head, name
        assert f"layout sha256: {layout_digest()}" in head, name
        assert f"bundle graph sha256: {prov['bundle_graph_sha256']}" in head, name
    for exported in bundle.functions:
        c_name = exported.c_name("vrs_")
        for ext in ("c", "h"):
            assert f"graph sha256 ({c_name}): {graph_digest(exported.function)}" in bundle.files[f"{c_name}.{ext}"][:1500]


def test_header_documents_every_port_with_units():
    bundle = render_bundle()
    header = bundle.files["vrs_module_step.h"]
    for port in ("q[3]", "V[2]", "q_r[3]", "V_r[2]", "ctrl_state[7]", "gains[8]", "model[13]", "dt[1]",
                 "tau[2]", "ctrl_state_next[7]", "V_c[2]", "e[3]", "s[2]", "tau_cmd[2]"):
        assert port in header, port
    assert re.search(r"tau_max\s+N m", header) and re.search(r"K_y\s+1/m\^2", header)
    kin = bundle.files["vrs_kinematic_law.h"]
    assert re.search(r"gains\[3\].*\n.*K_x.*\n.*K_y.*\n.*K_th", kin)
    assert "#ifndef VRS_MODULE_STEP_H" in header


# --- post-processing ------------------------------------------------------------------------------

def test_postprocess_passes():
    src = ("/* CasADi 3.8.2. sin(x) 1.5 */\nstatic int f(const double** arg, double** res, int* iw, double* w, int mem) {\n"
           "  double a0;\n  a0=sin(arg[0][0]);\n  a0=(1./a0)+2.5e-07+fabs(a0);\n  res[0][0]=a0;\n  return 0;\n}\n"
           'const char* g(int i) { return "1.0 cos(";}\n')
    out = pp.silence_unused_parameters(src)
    assert "  double a0;\n  (void)iw; (void)w; (void)mem;\n" in out  # after the declarations
    flt = pp.to_float_profile(out)
    assert "sinf(arg[0][0])" in flt and "(1.F/a0)+2.5e-07F+fabsf(a0)" in flt
    assert "/* CasADi 3.8.2. sin(x) 1.5 */" in flt and '"1.0 cos("' in flt  # comments, strings untouched
    assert pp.double_literals(flt) == [] and pp.double_math_calls(flt) == []
    assert pp.rename_function("int module_step(x); module_step_work(); vrs_module_step_f0",
                              "module_step", "vrs_module_step") == \
        "int vrs_module_step(x); vrs_module_step_work(); vrs_module_step_f0"


@needs_cc
def test_raw_casadi_output_needs_the_post_processing(tmp_path):
    # CasADi's raw output fails the strict flags (unused parameters): the reason for the passes.
    cg = ca.CodeGenerator("raw.c", {"with_header": True, "main": False, "mex": False, "casadi_int": "int"})
    cg.add(module_step_function())
    cg.generate(str(tmp_path) + "/")
    proc = subprocess.run(["cc", *STRICT, "-c", str(tmp_path / "raw.c"), "-o", str(tmp_path / "raw.o")],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "unused parameter" in proc.stderr


def test_float_profile_has_no_double_constructs():
    bundle = render_bundle(BundleConfig(precision="float"))
    for exported in bundle.functions:
        text = bundle.files[f"vrs_{exported.key}.c"]
        assert pp.double_literals(text) == [] and pp.double_math_calls(text) == [], exported.key
        assert "#define casadi_real float" in text


# --- host build, symbols, parity ------------------------------------------------------------------

@pytest.mark.parametrize("precision", PRECISIONS)
def test_host_build_with_strict_flags(checked, precision):
    bundle, report, work = checked(precision)
    step = report.step("host-build")
    assert step.status == "ok", step.summary
    assert "status 2 (rejected)" in step.details["example_output"]


@pytest.mark.parametrize("precision", PRECISIONS)
def test_no_heap_no_stdio_no_writable_data(checked, precision):
    bundle, report, work = checked(precision)
    step = report.step("symbols")
    assert step.status == "ok", step.summary
    undefined = step.details["host_symbols"]["undefined"]
    assert set(undefined) == {f"vrs_{k}.o" for k in ("kinematic_law", "asmc_step", "module_step",
                                                     "ppc_pid_step", "lookahead", "admittance_step",
                                                     "estimator_step", "module_reference", "admitted_reference",
                                                     "path_search", "vrs_step", "module")}
    for obj, symbols in undefined.items():
        assert not {"malloc", "free", "calloc", "realloc", "printf", "puts"} & set(symbols), obj
    assert all(not w for w in step.details["host_symbols"]["writable"].values())
    if precision == "float":
        math = {s for symbols in undefined.values() for s in symbols}
        assert {"atan2f", "tanhf"} <= math and {"cosf", "sincosf"} & math  # gcc may fuse sinf+cosf
        assert not {s for s in math if DOUBLE_SYMBOL.match(s) or s == "sincos"}


@pytest.mark.parametrize("precision", PRECISIONS)
def test_parity_with_casadi_vm(checked, precision):
    bundle, report, work = checked(precision)
    step = report.step("parity-host")
    assert step.status == "ok", "\n".join(step.details.get("lines", [step.summary]))
    results = step.details["results"]
    assert {r["function"] for r in results} == {"kinematic_law", "asmc_step", "module_step", "ppc_pid_step", "lookahead",
                                                "admittance_step", "estimator_step", "module_reference",
                                                "admitted_reference", "path_search", "vrs_step"}
    for r in results:
        assert r["n_samples"] >= sample_count(r["function"], 10_000) and r["n_excluded"] < 0.01 * r["n_samples"]
        assert r["max_error_well_conditioned"] <= TOLERANCES[precision], r
        if precision == "double":
            assert r["max_error"] <= 1e-12, r


@pytest.mark.parametrize("precision", PRECISIONS)
def test_closed_loop_c_reproduces_casadi(checked, precision):
    bundle, report, work = checked(precision)
    step = report.step("closed-loop")
    assert step.status == "ok", step.summary
    if precision == "double":
        assert step.details["max_state_deviation"] <= 1e-9
    else:
        assert step.details["max_state_deviation"] <= 1e-3  # float: close, not bit-exact


WRAPPER_TEST = r"""
#include <string.h>
#include <math.h>
#include "vrs_module.h"

static int same(const void *a, const void *b, size_t n) { return memcmp(a, b, n) == 0; }

int main(void)
{
  vrs_module_config config = {{0.6, 3.2, 0.8, 0.1, 0.01, 2.1, 0.2, 0.2},
                              {30, 2, 0.1, 0.25, 0.5, 0.05, 0.3, 2, 1, 0.05, 0.05, 20, 9.81}, 0.1};
  vrs_module_input input = {{0, 0, 0}, {0.5, 0}, {0.3, 0.1, 0.05}, {1, 0.1}};
  vrs_module_state state, state_before;
  vrs_module_output output, output_before;
  vrs_pursuit_config pconf = {{2, 0.12, 0.9, 1, 1.9, 0.01, 0, 5, 0.5, 0.5, 20, 1, 3, 1}, 0.1};
  vrs_pursuit_input pin = {{0, 0, 0}, 1, {3, 1}, 0};
  vrs_pursuit_state pstate;
  vrs_pursuit_output pout;
  volatile vrs_real zero = 0;
  vrs_real L_d = -1;
  int failures = 0;

  if (vrs_module_init(&state) != VRS_OK) return 100;
  if (vrs_module_update(&config, &input, &state, &output) != VRS_OK) return 101;
  if (state.ctrl[VRS_CTRL_STATE_STARTED] != 1) return 102;
  memcpy(&state_before, &state, sizeof state);
  memcpy(&output_before, &output, sizeof output);

  input.V[0] = zero / zero; /* NaN measurement */
  failures += vrs_module_update(&config, &input, &state, &output) != VRS_ERR_NONFINITE_INPUT;
  input.V[0] = 1 / zero;    /* infinite measurement */
  failures += vrs_module_update(&config, &input, &state, &output) != VRS_ERR_NONFINITE_INPUT;
  input.V[0] = 0.5;
  config.model[VRS_MODEL_M] = zero / zero;
  failures += vrs_module_update(&config, &input, &state, &output) != VRS_ERR_NONFINITE_INPUT;
  config.model[VRS_MODEL_M] = 0; /* m > 0 required */
  failures += vrs_module_update(&config, &input, &state, &output) != VRS_ERR_INVALID_CONFIG;
  config.model[VRS_MODEL_M] = 30;
  config.dt = 0;
  failures += vrs_module_update(&config, &input, &state, &output) != VRS_ERR_INVALID_CONFIG;
  config.dt = 0.1;
  input.q_r[0] = (vrs_real)(sizeof(vrs_real) == 4 ? 3e37 : 1e307); /* finite input, overflowing law */
  failures += vrs_module_update(&config, &input, &state, &output) != VRS_ERR_NONFINITE_OUTPUT;
  input.q_r[0] = 0.3;
  failures += vrs_module_update(0, &input, &state, &output) != VRS_ERR_NULL;
  /* every rejected call left output and state untouched */
  failures += !same(&state, &state_before, sizeof state) || !same(&output, &output_before, sizeof output);
  failures += vrs_module_update(&config, &input, &state, &output) != VRS_OK;

  vrs_pursuit_init(&pstate);
  pin.s_remaining = 1 / zero; /* closed path: +inf is valid */
  failures += vrs_pursuit_update(&pconf, &pin, &pstate, &pout) != VRS_OK;
  pin.s_remaining = zero / zero;
  failures += vrs_pursuit_update(&pconf, &pin, &pstate, &pout) != VRS_ERR_NONFINITE_INPUT;
  pconf.pursuit[VRS_PURSUIT_L_MIN] = 30; /* L_min >= L_max */
  pin.s_remaining = 10;
  failures += vrs_pursuit_update(&pconf, &pin, &pstate, &pout) != VRS_ERR_INVALID_CONFIG;
  pconf.pursuit[VRS_PURSUIT_L_MIN] = 0.5;
  failures += vrs_pursuit_lookahead(&pconf, 2, 0.1, &L_d) != VRS_OK || !(L_d > 0.5 && L_d < 20);
  return failures;
}
"""


@pytest.mark.parametrize("precision", PRECISIONS)
def test_wrapper_status_codes_leave_outputs_untouched(checked, precision, tmp_path):
    bundle, report, work = checked(precision)
    source = tmp_path / "wrapper_test.c"
    source.write_text(WRAPPER_TEST)
    exe = tmp_path / "wrapper_test"
    flags = [f for f in STRICT if f != "-Wdouble-promotion"]  # the test's own literals are double
    subprocess.run(["cc", *flags, f"-I{work}", str(source), str(work / "build" / "libvrs_bundle.a"), "-lm",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, f"{proc.returncode} wrapper checks failed"


SPEED_CAP_DRIVER = r"""
#include <stdio.h>
#include "vrs_module.h"

/* records of ppc_pid_step's inputs in, (status, its seven outputs) out: through vrs_pursuit_update */
int main(int argc, char **argv)
{
  double rec[3 + 1 + 2 + 1 + VRS_PID_STATE_SIZE + VRS_PURSUIT_SIZE + 1 + VRS_SPEED_CAP_SIZE];
  FILE *in, *out;
  if (argc != 3 || (in = fopen(argv[1], "rb")) == 0 || (out = fopen(argv[2], "wb")) == 0) return 2;
  while (fread(rec, sizeof rec, 1, in) == 1) {
    vrs_pursuit_config config;
    vrs_pursuit_input input;
    vrs_pursuit_state state;
    vrs_pursuit_output output = {0, 0, 0, 0, 0};
    const double *r = rec;
    double row[8];
    int i;
    for (i = 0; i < 3; ++i) input.q_F[i] = *r++;
    input.v_F = *r++;
    input.target[0] = *r++;
    input.target[1] = *r++;
    input.s_remaining = *r++;
    for (i = 0; i < VRS_PID_STATE_SIZE; ++i) state.pid[i] = *r++;
    for (i = 0; i < VRS_PURSUIT_SIZE; ++i) config.pursuit[i] = *r++;
    config.dt = *r++;
    for (i = 0; i < VRS_SPEED_CAP_SIZE; ++i) input.speed_cap[i] = *r++;
    row[0] = (double)vrs_pursuit_update(&config, &input, &state, &output);
    row[1] = output.accel;
    row[2] = output.delta;
    row[3] = output.omega_F;
    row[4] = output.v_set;
    row[5] = state.pid[0];
    row[6] = state.pid[1];
    row[7] = output.kappa_pp;
    if (fwrite(row, sizeof row, 1, out) != 1) return 3;
  }
  fclose(out);
  return 0;
}
"""


def _speed_cap_bundle(tmp_path):
    from vrs_symbolic.params import load_gains

    gs = load_gains("paper-rate-aware")
    options = ExportOptions.for_gain_set(gs)
    assert options.speed_cap and options.rate_aware.kinematic
    return generate_bundle(tmp_path / "c", BundleConfig(options=options, gains=gs))


def _library_sources(bundle):
    return [str(bundle.directory / n) for n in sorted(bundle.files)
            if n.endswith(".c") and n not in ("main.c", "vrs_parity.c")]


@pytest.mark.slow
@needs_cc
def test_wrapper_passes_the_speed_cap_to_ppc_pid_step(tmp_path):
    """With speed_cap, vrs_pursuit_update takes the cap and agrees with the CasADi Function."""
    from vrs_symbolic.codegen import parity as par

    bundle = _speed_cap_bundle(tmp_path)
    capped = bundle.function("ppc_pid_step").function
    assert capped.n_in() == 8 and "speed_cap[VRS_SPEED_CAP_SIZE]" in bundle.files["vrs_module.h"]
    driver, exe = tmp_path / "driver.c", tmp_path / "driver"
    driver.write_text(SPEED_CAP_DRIVER)
    subprocess.run(["cc", *STRICT, f"-I{bundle.directory}", str(driver), *_library_sources(bundle), "-lm",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    n = 2000
    inputs = par.sample_inputs("ppc_pid_step", capped, n, np.random.default_rng(11), bundle.config.gains)
    inputs[7][-1, 5] = np.nan  # the last sample: a NaN in the speed cap
    (tmp_path / "in.bin").write_bytes(par.pack_records(inputs))
    subprocess.run([str(exe), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")], check=True)
    rows = np.frombuffer((tmp_path / "out.bin").read_bytes(), "<f8").reshape(n, 8)
    assert rows[-1, 0] == 2  # VRS_ERR_NONFINITE_INPUT
    assert np.all(rows[:-1, 0] == 0)
    ok = [a[:-1] for a in inputs]
    reference = np.hstack(par.reference_outputs(capped, ok))
    np.testing.assert_allclose(rows[:-1, 1:], reference, rtol=1e-12, atol=1e-12)
    # the cap matters: without it the set-point differs on many samples (it is not read as zeros either)
    uncapped = par.reference_outputs(ppc_pid_step_function(False), ok[:7])[3][:, 0]
    assert np.mean(rows[:-1, 4] < uncapped - 1e-6) > 0.1


@needs_cc
def test_fuzz_harness_in_range_configurations_pass_with_rate_aware_gains(tmp_path):
    """The harness fills the module gains as the bundle's module_step takes them (13 with the rate-aware layer)."""
    from vrs_symbolic.codegen.sanitize import parse_fuzz_counts, render_fuzz_harness

    bundle = _speed_cap_bundle(tmp_path)
    harness, exe = tmp_path / "fuzz.c", tmp_path / "fuzz"
    harness.write_text(render_fuzz_harness(bundle))
    assert "static const double gains0[VRS_MODULE_GAINS_SIZE]" in harness.read_text()
    subprocess.run(["cc", "-std=c99", "-O1", f"-I{bundle.directory}", str(harness), *_library_sources(bundle), "-lm",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    proc = subprocess.run([str(exe), "2000", "5"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    counts = parse_fuzz_counts(proc.stdout.strip().splitlines()[-1])
    assert counts["broken"] == 0 and counts["in_range"] > 500
    assert counts["module_config_ok"] == counts["in_range"]
    assert counts["pursuit_config_ok"] == counts["in_range"]


def test_wrapper_has_no_mutable_globals():
    text = render_bundle().files["vrs_module.c"]
    code = "".join(piece for is_code, piece in pp.split_code(text) if is_code)
    assert "malloc" not in code and "printf" not in code
    assert not re.search(r"^static (?!int|vrs_status|const)", code, re.M)  # only static functions
    assert not re.search(r"^(?!static|#|\s|\{|\}|vrs_status|$).*;\s*$", code, re.M)  # no file-scope objects


# --- native, simulator --------------------------------------------------------------------------

@pytest.mark.slow
def test_c_module_step_drives_the_simulator(checked):
    bundle, report, work = checked("double")
    try:
        from vrs_symbolic.sim import simulate
        from vrs_symbolic.scenarios import load_scenario

        load_scenario("fig10")
    except (ImportError, FileNotFoundError, ValueError) as exc:
        pytest.skip(f"simulator or scenario fig10 not available: {exc}")
    from vrs_symbolic.codegen.native import NativeBundle

    native = NativeBundle(next((work / "build-pic").glob("lib*bundle.so")), "vrs_", "double", bundle.functions)
    with_c = simulate("fig10", module_loop="python", module_step=native.function("module_step"), duration_s=20.0)
    with_casadi = simulate("fig10", duration_s=20.0)
    assert with_c.modules.X.shape == with_casadi.modules.X.shape
    assert np.max(np.abs(with_c.modules.X - with_casadi.modules.X)) <= 1e-9


# --- ARM ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("precision", PRECISIONS)
def test_cortex_m4f_build(checked, precision):
    bundle, report, work = checked(precision)
    step = _step(report, "m4")
    assert step.status == "ok", step.summary
    undefined = {s for syms in step.details["symbols"]["undefined"].values() for s in syms}
    assert not {"malloc", "free", "printf"} & undefined
    if precision == "float":
        # The float profile calls only float math: no sin/cos/..., no soft-double helper.
        assert {"sinf", "cosf", "atan2f", "tanhf"} <= undefined
        assert not {s for s in undefined if DOUBLE_SYMBOL.match(s)}, undefined
        assert step.details["image"]["text"] <= 8 * 1024
        assert step.details["stack_image_module_update"]["bytes"] <= 1024
    assert all(s["data"] == 0 and s["bss"] == 0 for s in step.details["objects"].values())


@pytest.mark.parametrize("precision", PRECISIONS)
def test_parity_on_32bit_arm_under_qemu(checked, precision):
    bundle, report, work = checked(precision)
    step = _step(report, "parity-qemu")
    assert step.status == "ok", "\n".join(step.details.get("lines", [step.summary]))
    for r in step.details["results"]:
        assert r["max_error_well_conditioned"] <= TOLERANCES[precision], r


@pytest.mark.slow
@needs_cc
def test_arm_steps_skip_with_a_reason_without_toolchains(tmp_path, monkeypatch):
    from vrs_symbolic.codegen import check

    real = check.toolchains()
    monkeypatch.setattr(check, "toolchains", lambda: {**real, "m4_cc": None, "armhf_cc": None, "qemu": None})
    bundle = generate_bundle(tmp_path / "c", BundleConfig(precision="float"))
    report = run_check(bundle, samples=200)
    assert report.passed
    assert report.step("m4").status == "skipped" and "arm-none-eabi-gcc" in report.step("m4").summary
    qemu = report.step("parity-qemu")
    assert qemu.status == "skipped" and "qemu-arm" in qemu.summary and "arm-linux-gnueabihf-gcc" in qemu.summary


# --- CLI and writing ------------------------------------------------------------------------------

def test_write_keeps_unrelated_files_and_is_atomic(tmp_path, monkeypatch):
    out = tmp_path / "c"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    bundle = render_bundle()
    write_bundle(bundle, out)
    assert (out / "notes.txt").read_text() == "mine" and (out / "vrs_module_step.c").exists()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # A failure while staging leaves the folder exactly as it was, and no staging folder behind.
    import pathlib

    real_write = pathlib.Path.write_text

    def failing_write(self, *args, **kwargs):
        if self.name == "vrs_module.c":
            raise OSError("disk full")
        return real_write(self, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "write_text", failing_write)
    changed = render_bundle(BundleConfig(precision="float"))
    with pytest.raises(OSError):
        write_bundle(changed, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["c"]


def _codegen_main(argv):
    """``vrs codegen`` through this package's own parser and the exit-code rules of vrs_symbolic.cli."""
    import argparse
    import sys

    from vrs_symbolic.cli import codegen as cli

    parser = argparse.ArgumentParser(prog="vrs codegen")
    cli.add_arguments(parser)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code)
    try:
        return int(cli.run(args) or 0)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"vrs codegen: error: {exc}", file=sys.stderr)
        return 2


def test_cli_bad_input_exits_2(tmp_path, capsys):
    assert _codegen_main(["--out", str(tmp_path / "c"), "--prefix", "9bad"]) == 2
    assert "prefix" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert _codegen_main(["--out", str(tmp_path / "file")]) == 2
    assert _codegen_main(["--out", str(tmp_path / "c"), "--samples", "0", "--check"]) == 2
    assert _codegen_main(["--out", str(tmp_path / "c"), "--precision", "half"]) == 2
    assert not (tmp_path / "c").exists()


def test_vrs_command_dispatches_codegen(tmp_path, capsys):
    from vrs_symbolic import cli

    try:
        cli.build_parser()
    except Exception as exc:  # another command's module is broken: not this package's contract
        if "codegen" in repr(exc):
            raise
        pytest.skip(f"the vrs parser cannot be built for another command: {exc!r}")
    assert cli.main(["codegen", "--out", str(tmp_path / "c"), "--prefix", "9bad"]) == 2
    assert cli.main(["codegen", "--out", str(tmp_path / "c")]) == 0
    assert (tmp_path / "c" / "vrs_module_step.c").exists()


@pytest.mark.slow
@needs_cc
def test_cli_custom_prefix_builds(tmp_path, capsys):
    out = tmp_path / "c"
    assert _codegen_main(["--out", str(out), "--prefix", "trk_", "--precision", "float"]) == 0
    assert (out / "trk_module_step.c").exists() and (out / "trk_module.h").exists()
    subprocess.run(["make", "-C", str(out), "lib"], check=True, capture_output=True)
    symbols = subprocess.run(["nm", "-P", str(out / "build" / "libtrk_bundle.a")], capture_output=True, text=True).stdout
    assert re.search(r"^trk_module_step T", symbols, re.M) and re.search(r"^trk_module_update T", symbols, re.M)
    assert not re.search(r"^vrs_", symbols, re.M)


@pytest.mark.slow
@needs_cc
def test_cli_check_end_to_end(tmp_path):
    out = tmp_path / "c"
    assert _codegen_main(["--out", str(out), "--precision", "float", "--check"]) == 0
    report = json.loads((out / "check_report.json").read_text())
    assert report["passed"] and next(iter(report)) == "provenance"
    # the bundle's README has the table of what the check measured, its numbers those of the report
    timing = next(s for s in report["steps"] if s["name"] == "host-timing")
    assert timing["status"] == "ok" and 0 < timing["ns"]["module_step_min"] <= timing["ns"]["module_step"]
    readme = (out / "README.md").read_text()
    assert readme.count("## Measured by `vrs codegen --check`") == 1
    assert f"| host `vrs_module_update`, ns per call (median; fastest) | {timing['ns']['module_update']:.0f};" in readme
    m4 = next(s for s in report["steps"] if s["name"] == "m4")
    if m4["status"] == "ok":
        assert f"| {m4['image']['text']} / {m4['image']['data']} / {m4['image']['bss']} |" in readme


def test_every_exported_function_has_a_sampler_and_an_unknown_key_is_named():
    from vrs_symbolic.codegen import parity as par
    from vrs_symbolic.codegen.functions import ExportOptions, exported_functions
    from vrs_symbolic.params import load_gains

    for name in ("paper", "paper-robust-rate-aware"):
        keys = {e.key for e in exported_functions(ExportOptions.for_gain_set(load_gains(name)))}
        assert keys <= set(par.SAMPLERS), keys - set(par.SAMPLERS)
    with pytest.raises(KeyError, match="no sampler for 'warp_drive'"):
        par.sample_inputs("warp_drive", None, 3, np.random.default_rng(0))
