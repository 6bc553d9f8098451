"""The defects of issue 13 run through the ``vrs`` command: exit code and message of each.

Exit codes (``vrs_symbolic.cli``): 0 success, 1 a failed check, 2 bad usage / bad input / an
output that cannot be written (one line on stderr, no traceback), 130 Ctrl-C, 143 SIGTERM.
Each test names the defect it shows (D1 ... D12, the numbering of the issue).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest


from helpers import REPO, checkout_env, vrs

SCENARIOS = REPO / "vrs_symbolic" / "scenarios"
FORMATIONS = REPO / "vrs_symbolic" / "formations"


def vrs_process(*argv, timeout: float = 120, env=None) -> subprocess.CompletedProcess:
    """``vrs ARGV`` as a child process (for hangs and signals): a hang fails the test, not the run."""
    full_env = checkout_env(**(env or {}))
    return subprocess.run([sys.executable, "-m", "vrs_symbolic.cli", *map(str, argv)], capture_output=True, text=True,
                          timeout=timeout, env=full_env)


def one_line_error(err: str, *needles: str) -> None:
    """stderr is one ``vrs CMD: error: ...`` line (no traceback) that contains every needle."""
    lines = [ln for ln in err.strip().splitlines() if ln.strip() and "warning:" not in ln]
    assert "Traceback" not in err, err
    assert len(lines) == 1 and ": error: " in lines[0], err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def formation_file(tmp_path: Path, l_value: str, name: str = "a", extra: str = "") -> Path:
    path = tmp_path / "formation.toml"
    path.write_text(f'name = "f"\n{extra}\n[[slot]]\nname = "{name}"\nl = {l_value}\ntheta = 0\n\n'
                    '[[slot]]\nname = "b"\nl = 2.0\ntheta = 1.0\n', encoding="utf-8")
    return path


def scenario_file(tmp_path: Path, base: str, edit) -> Path:
    """A copy of a shipped scenario with ``edit(text) -> text`` applied (path files resolve next to it)."""
    text = edit((SCENARIOS / f"{base}.toml").read_text(encoding="utf-8"))
    for csv in SCENARIOS.glob("*.csv"):
        shutil.copy(csv, tmp_path / csv.name)
    path = tmp_path / f"{base}-edited.toml"
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------- D1 evaluator


@pytest.mark.parametrize("expression, reason", [
    ('"10.0**400"', "overflows"),
    ('"2**2000"', "overflows"),
    ('"' + "+".join(["1"] * 100_000) + '"', "too long"),
    ('"' + "-" * 30 + "1" + '"', "deeper"),
    ("1" + "0" * 400, "digits"),
], ids=["float-power", "int-power", "sum-of-100k-terms", "nested-30", "400-digit-integer"])
def test_d1_number_evaluator_failures_name_file_and_key(tmp_path, capsys, expression, reason):
    path = formation_file(tmp_path, expression)
    code, _, err = vrs(capsys, "simulate", "fig9", "--formation", path, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, str(path), "slot 1 l", reason)


def test_d1_tower_of_powers_fails_at_once_instead_of_hanging(tmp_path):
    path = formation_file(tmp_path, '"9**9**9"')
    proc = vrs_process("simulate", "fig9", "--formation", path, "--out", tmp_path / "o", "--no-plots", timeout=60)
    assert proc.returncode == 2
    one_line_error(proc.stderr, str(path), "slot 1 l", "overflows")


# ---------------------------------------------------------------------------- D2 hairpin

HAIRPINS = {
    "hairpin": ("0,0\n50,0\n0,0\n", []),  # out 50 m along x, back on the same line
    "uturn_1cm": ("0,0\n50,0\n50,0.01\n0,0.01\n", []),
    "two_points_closed": ("0,0\n50,0\n", ["--closed"]),
}


@pytest.mark.parametrize("name", sorted(HAIRPINS))
def test_d2_zero_radius_turns_are_followed(tmp_path, capsys, name):
    rows, flags = HAIRPINS[name]
    csv = tmp_path / f"{name}.csv"
    csv.write_text("x,y\n" + rows, encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = vrs(capsys, "simulate", "fig6", "--path", csv, *flags, "--out", out, "--no-plots")
    assert code == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    # Steering at the limit behind the VRS turns on a circle of diameter ~L_d (<= 2 * 2.6 m at
    # the hairpin speed): the VRS stays within a few metres of the path, not hundreds.
    assert metrics["vrs_max_cross_track_m"] < 5.0, metrics["vrs_max_cross_track_m"]
    assert metrics["vrs_lost_path"] is False and metrics["diverged"] is False
    table = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    if "--closed" in flags:  # a lap is 100 m: the run (to the end of one lap) goes round the tip
        assert metrics["vrs_reached_end"] is True and table["s"][-1] >= 100.0
    else:
        assert metrics["vrs_reached_end"] is True
        end = np.array([float(v) for v in rows.strip().splitlines()[-1].split(",")])
        assert np.hypot(table["vrs_x"][-1] - end[0], table["vrs_y"][-1] - end[1]) < 0.5


def test_d2_target_straight_behind_steers_at_the_limit():
    from vrs_symbolic.params import PursuitGains
    from vrs_symbolic.symbolic.pursuit import ppc_pid_step_function

    f = ppc_pid_step_function()
    p = PursuitGains().to_vector()
    # VRS at the origin heading +x; target 3 m straight behind, with path left beyond it
    out = f(q_F=[0, 0, 0], v_F=2.0, target=[-3.0, 0.0], s_remaining=40.0, pid_state=[0, 0], pursuit=p, dt=0.1)
    assert abs(float(out["kappa_pp"])) == pytest.approx(2 / 3.0, rel=1e-12)  # 2 |sin| / chord with |sin| = 1
    assert abs(float(out["delta"])) == pytest.approx(math.atan(2 / 3.0), rel=1e-12)
    # slightly left behind -> turns left, slightly right behind -> turns right
    left = f(q_F=[0, 0, 0], v_F=2.0, target=[-3.0, 0.1], s_remaining=40.0, pid_state=[0, 0], pursuit=p, dt=0.1)
    right = f(q_F=[0, 0, 0], v_F=2.0, target=[-3.0, -0.1], s_remaining=40.0, pid_state=[0, 0], pursuit=p, dt=0.1)
    assert float(left["kappa_pp"]) > 0 > float(right["kappa_pp"])
    # past the end of an open path (s_remaining < chord) eq (3) applies: 2 sin(alpha) / chord
    end = f(q_F=[0, 0, 0], v_F=0.1, target=[-0.3, 0.1], s_remaining=0.0, pid_state=[0, 0], pursuit=p, dt=0.1)
    alpha = math.atan2(0.1, -0.3)
    assert float(end["kappa_pp"]) == pytest.approx(2 * math.sin(alpha) / math.hypot(0.3, 0.1), rel=1e-12)


def test_d2_lost_path_is_flagged():
    from vrs_symbolic.sim.vrs import lost_path

    assert lost_path([0.0, 1.0, 25.0, 3.0], L_max=20.0)  # farther than the look-ahead reach
    assert not lost_path([0.0, 1.0, 19.0, 3.0], L_max=20.0)
    assert not lost_path([30.0, 25.0, 10.0], L_max=20.0)  # started far off and closing in
    assert lost_path([30.0, 31.0], L_max=20.0)  # started far off and getting farther


# ---------------------------------------------------------------------------- D3 seed


@pytest.mark.parametrize("seed", [7, 8])
def test_d3_config_seed_records_the_seed_used(tmp_path, capsys, seed):
    out = tmp_path / "o"
    code, _, err = vrs(capsys, "simulate", "fig10", "--seed", seed, "--duration", "2", "--out", out, "--no-plots")
    assert code == 0, err
    assert json.loads((out / "metrics.json").read_text())["config"]["seed"] == seed


def test_d3_different_seeds_draw_different_noise():
    from vrs_symbolic.sim import simulate

    a, b = simulate("fig10", seed=7, duration_s=2.0), simulate("fig10", seed=8, duration_s=2.0)
    assert a.seed == 7 and b.seed == 8
    assert not np.array_equal(a.modules.X, b.modules.X)


# ---------------------------------------------------------------------------- D4 resources


def test_d4_huge_path_is_refused_before_allocating(tmp_path, capsys):
    csv = tmp_path / "far.csv"
    csv.write_text("0,0\n1e8,0\n1e8,1e8\n", encoding="utf-8")
    code, _, err = vrs(capsys, "simulate", "fig6", "--path", csv, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, "far.csv", "xy", "limit 2000000")
    csv.write_text("0,0\n1e12,0\n1e12,1e12\n", encoding="utf-8")
    code, _, err = vrs(capsys, "simulate", "fig6", "--path", csv, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, "|x|, |y| <= 1e+09")


def test_d4_huge_scale_is_refused(tmp_path, capsys):
    csv = tmp_path / "p.csv"
    csv.write_text("0,0\n50,0\n50,50\n", encoding="utf-8")
    code, _, err = vrs(capsys, "simulate", "fig6", "--path", csv, "--scale", "1e9", "--out", tmp_path / "o")
    assert code == 2
    one_line_error(err, "p.csv", "after scale = 1000000000.0")


@pytest.mark.parametrize("argv, needles", [
    (["--duration", "1e7"], ["duration_s * control_rate_hz", "200000"]),
    (["--rate", "0.001"], ["plant_rate_hz / control_rate_hz", "10000"]),
])
def test_d4_duration_and_rate_are_bounded(tmp_path, capsys, argv, needles):
    code, _, err = vrs(capsys, "simulate", "fig9", *argv, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, *needles)


def test_d4_verify_rate_is_bounded(capsys):
    code, _, err = vrs(capsys, "verify", "--rate", "1e9")
    assert code == 2
    one_line_error(err, "--rate", "10000 Hz")


def test_d4_verify_trajectories_iterate_a_bounded_number_of_periods():
    from vrs_symbolic.params import ModuleGains
    from vrs_symbolic.verify.discrete import MAX_TRAJECTORY_STEPS, discrete_trajectory_check
    from vrs_symbolic.verify.inputs import OperatingRegion

    fast = discrete_trajectory_check(ModuleGains(), OperatingRegion(), 1000.0, n_starts=4)
    assert fast["duration_s"] == pytest.approx(MAX_TRAJECTORY_STEPS / 1000.0)
    slow = discrete_trajectory_check(ModuleGains(), OperatingRegion(), 10.0, n_starts=4)
    assert slow["duration_s"] == 60.0  # up to 100 Hz the full 60 s, as before


# ---------------------------------------------------------------------------- D5 exit 2


@pytest.fixture
def no_simulation(monkeypatch):
    """``vrs simulate`` must fail before simulating: a simulation here fails the test."""
    import vrs_symbolic.cli.simulate as cli_simulate

    def refuse(*args, **kwargs):
        raise AssertionError("the simulation ran before the output was checked")

    monkeypatch.setattr(cli_simulate, "plan_run", refuse)  # the run starts with its plan


@pytest.mark.parametrize("target, needle", [("afile", "exists and is not a folder"),
                                            ("/dev/null", "'/dev/null' exists and is not a folder"),
                                            ("/proc/vrs-out", "cannot write into the folder '/proc'"),
                                            ("", "expected a folder name, got ''")])
def test_d5_unwritable_out_fails_before_the_simulation(tmp_path, capsys, no_simulation, target, needle):
    (tmp_path / "afile").write_text("x")
    out = tmp_path / target if target == "afile" else target
    code, _, err = vrs(capsys, "simulate", "fig6", "--out", out, "--no-plots")
    assert code == 2
    one_line_error(err, "--out", needle)
    assert err.strip().startswith("vrs simulate: error: --out: "), err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_d5_read_only_out_folder(tmp_path, capsys, no_simulation):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    code, _, err = vrs(capsys, "simulate", "fig6", "--out", folder / "sub", "--no-plots")
    assert code == 2
    one_line_error(err, "--out", "cannot write")


def test_d5_gains_and_formation_that_are_folders(tmp_path, capsys):
    for option in ("--gains", "--formation"):
        code, _, err = vrs(capsys, "simulate", "fig9", option, tmp_path, "--out", tmp_path / "o", "--no-plots")
        assert code == 2
        one_line_error(err, option, "not a file")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads unreadable files")
def test_d5_unreadable_gains(tmp_path, capsys):
    gains = tmp_path / "g.toml"
    gains.write_text("[module]\nK_x = 1.0\n")
    gains.chmod(0)
    code, _, err = vrs(capsys, "simulate", "fig6", "--gains", gains, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, "g.toml", "cannot read")


def test_d5_400_digit_integer_in_a_gain_file(tmp_path, capsys):
    gains = tmp_path / "big.toml"
    gains.write_text("[module]\nK_x = 1" + "0" * 400 + "\n")
    code, _, err = vrs(capsys, "simulate", "fig6", "--gains", gains, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, "big.toml [module]", "K_x", "401 digits")


def test_d5_far_initial_pose(tmp_path, capsys):
    sc = scenario_file(tmp_path, "fig6", lambda t: t.replace('initial_pose = [0.0, -3.0, "pi/2"]',
                                                               "initial_pose = [1e300, 0, 0]"))
    code, _, err = vrs(capsys, "simulate", sc, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, "vrs.initial_pose", "1e+09")


@pytest.mark.parametrize("argv, needles", [
    (["--max-iter", "-1"], ["--max-iter", ">= 1"]),
    (["--time-limit", "0"], ["--time-limit"]),
    (["--file", "AFILE/x.toml"], ["--file", "not a folder"]),
    (["--out", "AFILE"], ["--out", "not a folder"]),
    (["--out", "AFILE/sub"], ["--out", "not a folder"]),
    (["--out", "AFILE/x.toml"], ["--out", "not a folder"]),  # the deprecated file form
    (["--file", "x.txt"], ["--file", "expected a .toml file name", "x.txt"]),
    (["--file", "x.toml", "--out", "o"], ["--file", "not both", "x.toml"]),
])
def test_d5_tune_refuses_before_the_tuning(tmp_path, capsys, monkeypatch, argv, needles):
    import vrs_symbolic.cli.tune as cli_tune

    def refuse(*args, **kwargs):
        raise AssertionError("the tuning set-up ran before the options were checked")

    monkeypatch.setattr(cli_tune, "prepare_tuning", refuse)
    (tmp_path / "afile").write_text("x")
    argv = [a.replace("AFILE", str(tmp_path / "afile")) for a in argv]
    code, _, err = vrs(capsys, "tune", "--scenario", "fig9", *argv)
    assert code == 2
    one_line_error(err, *needles)


def test_d5_verify_json_is_a_folder(tmp_path, capsys, monkeypatch):
    import vrs_symbolic.cli.verify as cli_verify

    monkeypatch.setattr(cli_verify, "verify", lambda *a, **k: (_ for _ in ()).throw(AssertionError("verified")))
    code, _, err = vrs(capsys, "verify", "--json", tmp_path)
    assert code == 2
    one_line_error(err, "--json", "is a folder")


def test_d5_codegen_and_reproduce_out(tmp_path, capsys):
    code, _, err = vrs(capsys, "codegen", "--out", "/proc/vrs-bundle")
    assert code == 2
    one_line_error(err, "--out", "cannot write")
    (tmp_path / "afile").write_text("x")
    code, _, err = vrs(capsys, "reproduce", "--out", tmp_path / "afile", "--scenario", "fig6")
    assert code == 2
    one_line_error(err, "--out", "not a folder")
    assert (tmp_path / "afile").read_text() == "x"


def test_d5_derive_out_is_a_file(tmp_path, capsys, monkeypatch):
    import vrs_symbolic.cli.derive as cli_derive

    monkeypatch.setattr(cli_derive, "derivation_items", lambda *a: (_ for _ in ()).throw(AssertionError("derived")))
    (tmp_path / "afile").write_text("x")
    code, _, err = vrs(capsys, "derive", "--out", tmp_path / "afile")
    assert code == 2
    one_line_error(err, "--out", "not a folder")


def test_d5_cache_dir_that_is_a_file(tmp_path):
    cache = tmp_path / "cache-file"
    cache.write_text("x")
    proc = vrs_process("simulate", "fig9", "--duration", "1", "--out", tmp_path / "o", "--no-plots",
                       env={"VRS_CACHE_DIR": str(cache)})
    assert proc.returncode == 2
    one_line_error(proc.stderr, "VRS_CACHE_DIR", "not a folder")


def test_d5_unexpected_errors_are_one_line_and_not_exit_1(tmp_path, capsys, monkeypatch):
    import vrs_symbolic.cli.simulate as cli_simulate

    def bug(*args, **kwargs):
        raise KeyError("a bug")

    monkeypatch.setattr(cli_simulate, "plan_run", bug)
    monkeypatch.delenv("VRS_TRACEBACK", raising=False)
    code, _, err = vrs(capsys, "simulate", "fig6", "--out", tmp_path / "o")
    assert code == 3 and "internal error: KeyError" in err and "Traceback" not in err


# ---------------------------------------------------------------------------- D6 file modes


def test_d6_new_files_follow_the_umask_and_existing_files_keep_their_mode(tmp_path, capsys):
    old = os.umask(0o002)
    try:
        out = tmp_path / "o"
        out.mkdir()
        (out / "metrics.json").write_text("{}")
        os.chmod(out / "metrics.json", 0o640)
        code, _, err = vrs(capsys, "simulate", "fig6", "--duration", "6", "--out", out)
        assert code == 0, err
        assert stat.S_IMODE(os.stat(out / "metrics.json").st_mode) == 0o640  # kept
        assert stat.S_IMODE(os.stat(out / "trajectory.csv").st_mode) == 0o664  # 0666 & ~umask
        assert stat.S_IMODE(os.stat(out / "fig6_vrs.png").st_mode) == 0o664
        assert not list(out.glob(".*"))  # no temporaries left
    finally:
        os.umask(old)


def test_d6_stale_temporaries_of_a_killed_writer_are_removed(tmp_path):
    from vrs_symbolic.params import atomic_write_text

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".metrics.json.{dead.pid}.abcd.tmp"
    stale.write_text("")
    alive = tmp_path / f".metrics.json.{os.getppid()}.efgh.tmp"  # a live writer's: kept
    alive.write_text("")
    atomic_write_text(tmp_path / "metrics.json", "{}\n")
    assert not stale.exists() and alive.exists()


# ---------------------------------------------------------------------------- D7 shared library


@pytest.mark.slow
def test_d7_casadi_external_loads_the_host_shared_library(tmp_path):
    if not (shutil.which("cc") and shutil.which("make")):
        pytest.skip("no host C compiler or make")
    from vrs_symbolic.codegen.bundle import generate_bundle
    from vrs_symbolic.codegen.check import _casadi_external

    bundle = generate_bundle(tmp_path / "b")
    work = tmp_path / "work"
    shutil.copytree(tmp_path / "b", work)
    subprocess.run(["make", "-s", "-C", str(work), "shared"], check=True, capture_output=True)
    step = _casadi_external(bundle, work)
    assert step.status == "ok", step.summary
    assert step.details["max_deviation"] <= 1e-12
    readme = (tmp_path / "b" / "README.md").read_text()
    assert "`long long`" in readme and "make shared" in readme and "MCU profile" in readme
    # the loader really is what the step tests: with int in the shared library it fails
    shutil.rmtree(work / "build-pic")
    subprocess.run(["make", "-s", "-C", str(work), "shared", "CASADI_INT_SHARED=int"], check=True, capture_output=True)
    assert _casadi_external(bundle, work).status == "FAIL"


@pytest.mark.slow
def test_d7_codegen_check_with_sanitize(tmp_path, capsys):
    if not (shutil.which("cc") and shutil.which("make")):
        pytest.skip("no host C compiler or make")
    code, out, err = vrs(capsys, "codegen", "--out", tmp_path / "b", "--check", "--no-cross", "--samples", "50",
                         "--sanitize", "--fuzz-calls", "3000")
    if "sanitizer build failed" in out:
        pytest.skip("the C compiler has no ASan/UBSan runtime")
    assert code == 0, out + err
    report = json.loads((tmp_path / "b" / "check_report.json").read_text())
    steps = {s["name"]: s["status"] for s in report["steps"]}
    assert steps["casadi-external"] == "ok" and steps["sanitize"] == "ok"


@pytest.mark.slow
def test_d7_sanitizer_finds_an_out_of_bounds_write(tmp_path):
    if not shutil.which("cc"):
        pytest.skip("no host C compiler")
    from vrs_symbolic.codegen.bundle import generate_bundle
    from vrs_symbolic.codegen.sanitize import sanitizer_step

    bundle = generate_bundle(tmp_path / "b")
    module_c = tmp_path / "b" / "vrs_module.c"
    text = module_c.read_text()
    marker = "vrs_status vrs_module_init(vrs_module_state *state)\n{"
    assert marker in text
    module_c.write_text(text.replace(marker, marker + "\n  { volatile int k = 9; state->ctrl[k] = 0; }"))
    step = sanitizer_step(bundle, tmp_path / "b", "cc", calls=10)
    if "sanitizer build failed" in step.summary:
        pytest.skip("the C compiler has no ASan/UBSan runtime")
    assert step.status == "FAIL" and "exit" in step.summary


def test_d7_sanitize_needs_check(tmp_path, capsys):
    code, _, err = vrs(capsys, "codegen", "--out", tmp_path / "b", "--sanitize")
    assert code == 2
    one_line_error(err, "--sanitize", "--check")


# ---------------------------------------------------------------------------- D8 ignored input


@pytest.mark.parametrize("edit, needles", [
    (lambda t: t.replace("[noise]\n", "[noise]\nsed = 5\n"), ["unknown [noise] key(s) ['sed']"]),
    (lambda t: t.replace("[modules]\n", "[modules]\ninitial_pose = [[0, 0, 0]]\n"),
     ["unknown [modules] key(s) ['initial_pose']"]),
    (lambda t: t.replace('gains = "paper"', 'gains = "paper"\nvrs_substeps = 1.5'), ["vrs_substeps", "1.5"]),
    (lambda t: t.replace("[noise]\n", "[noise]\nseed = 1.5\n").replace("seed = 1\n", ""), ["noise.seed", "1.5"]),
])
def test_d8_scenario_keys_are_checked(tmp_path, capsys, edit, needles):
    sc = scenario_file(tmp_path, "fig10", edit)
    code, _, err = vrs(capsys, "simulate", sc, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, *needles)


def test_d8_formation_top_level_keys_are_checked(tmp_path, capsys):
    path = formation_file(tmp_path, "5.0", extra='descripton = "typo"')
    code, _, err = vrs(capsys, "simulate", "fig9", "--formation", path, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, str(path), "unknown key(s) ['descripton']")


def test_d8_overridden_user_gains_are_reported(tmp_path, capsys):
    gains = tmp_path / "g.toml"
    gains.write_text("[pursuit]\nv_max = 3.0\n")
    out = tmp_path / "o"
    code, _, err = vrs(capsys, "simulate", "fig6", "--gains", gains, "--duration", "2", "--out", out, "--no-plots")
    assert code == 0
    assert "warning: gains: scenario 'fig6' sets pursuit.v_max = 5 (the gain set has 3)" in err
    config = json.loads((out / "metrics.json").read_text())["config"]
    assert config["gains_overrides"] == {"pursuit": {"v_max": 5.0}} and config["gains"]["pursuit"]["v_max"] == 5.0


def test_d8_api_seed_is_not_truncated():
    from vrs_symbolic.params import ParamError
    from vrs_symbolic.sim import simulate

    with pytest.raises(ParamError, match=r"seed: expected an integer >= 0, got 1\.5"):
        simulate("fig10", seed=1.5, duration_s=1.0)


@pytest.mark.parametrize("argv", [["--scale", "2"], ["--closed"]])
def test_d8_path_options_without_path(tmp_path, capsys, argv):
    code, _, err = vrs(capsys, "simulate", "fig6", *argv, "--out", tmp_path / "o")
    assert code == 2
    one_line_error(err, "--path")


# ---------------------------------------------------------------------------- D9 slot names


@pytest.mark.parametrize("name", ["vrs", "a,b", "a\\nb", "", "1x"])
def test_d9_slot_names_are_validated(tmp_path, capsys, name):
    path = formation_file(tmp_path, "5.0", name=name)
    code, _, err = vrs(capsys, "simulate", "fig9", "--formation", path, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, "slot name")


# ---------------------------------------------------------------------------- D10 interruptions


# the child runs `vrs ARGV` and writes STARTED when the simulation's first period is done: the
# sign that the signal lands in the simulation (not in the imports, nor after the run)
_SIGNAL_DURING_THE_SIMULATION = """
import sys
from pathlib import Path

from vrs_symbolic.cli import main
from vrs_symbolic.sim.modules import DivergenceWatch

started, step = Path(sys.argv[1]), DivergenceWatch.step

def step_and_tell(self, *args, **kwargs):
    if not started.exists():
        started.write_text("running")
    return step(self, *args, **kwargs)

DivergenceWatch.step = step_and_tell
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.slow
def test_d10_sigterm_is_handled_like_ctrl_c(tmp_path):
    env = checkout_env()
    out, started = tmp_path / "o", tmp_path / "started"
    # fig10 for 3000 s: 30000 periods of 9 linked modules, far longer than the wait for the signal
    proc = subprocess.Popen([sys.executable, "-c", _SIGNAL_DURING_THE_SIMULATION, str(started), "simulate", "fig10",
                             "--duration", "3000", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    while not started.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert started.exists() and proc.poll() is None, "the simulation did not start (or had finished)"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "terminated (SIGTERM)" in err and "Traceback" not in err
    leftovers = [p.name for p in out.glob(".*.tmp")] if out.exists() else []
    assert leftovers == []
    assert not (out / "metrics.json").exists()  # stopped in the simulation: nothing was written


def test_d10_ctrl_c_after_the_optimiser_finished_is_not_swallowed(tmp_path, capsys, monkeypatch):
    from types import SimpleNamespace

    import vrs_symbolic.cli.tune as cli_tune

    setup = SimpleNamespace(stability=[], case_names=["fig9"], cases=[SimpleNamespace(label="fig9")],
                            timings={"setup_s": 0.0, "compile_s": 0.0}, theta_start=[1.0],
                            gains_dict=lambda theta: {"K_x": 1.0}, options={})

    def fake_run_tuning(setup_, *, stop, out, **kwargs):
        opt = SimpleNamespace(status="converged", iterations=1, n_evaluations=1, wall_time_s=0.0, value0=1.0,
                              value=0.5, x=[1.0], interrupted=False)
        Path(out).write_text("[module]\n")
        stop.request("interrupted (Ctrl-C)")  # the first Ctrl-C, during the exact re-simulation
        return SimpleNamespace(optimization=opt, gains=SimpleNamespace(provenance={}), exact=[], heldout_rows=[],
                               interrupted=False, robust=None, verification=None)

    monkeypatch.setattr(cli_tune, "prepare_tuning", lambda *a, **k: setup)
    monkeypatch.setattr(cli_tune, "run_tuning", fake_run_tuning)
    code, _, err = vrs(capsys, "tune", "--scenario", "fig9", "--file", tmp_path / "t.toml", "--no-heldout")
    assert code == 130 and "after the optimisation had finished" in err


# ---------------------------------------------------------------------------- D11 messages


@pytest.mark.parametrize("argv, needles", [
    (["simulate", "fig6", "--seed", "-1"], ["--seed", "-1"]),
    (["verify", "--vr-max", "1e300"], ["--vr-max", "1e+300"]),
])
def test_d11_messages_name_the_option(tmp_path, capsys, argv, needles):
    code, _, err = vrs(capsys, *argv, *(["--out", tmp_path / "o"] if argv[0] == "simulate" else []))
    assert code == 2
    one_line_error(err, *needles)


@pytest.mark.parametrize("content, needles", [
    (b"module = 5\n", ["g.toml [module]", "expected a table"]),
    (bytes(range(256)) * 4, ["g.toml", "not a UTF-8 text file"]),
], ids=["module-is-a-number", "binary-file"])
def test_d11_bad_gain_files_are_named(tmp_path, capsys, content, needles):
    gains = tmp_path / "g.toml"
    gains.write_bytes(content)
    code, _, err = vrs(capsys, "simulate", "fig6", "--gains", gains, "--out", tmp_path / "o", "--no-plots")
    assert code == 2
    one_line_error(err, *needles)


@pytest.mark.parametrize("kwargs, needle", [
    ({"gains": [1.0, 2.0]}, "gains: expected a GainSet"),
    ({"formation": {"slot": []}}, "formation: expected a Formation"),
    ({"path": "f.csv"}, "path: expected a vrs_symbolic.paths.Path"),
], ids=["gains-list", "formation-dict", "path-str"])
def test_d11_api_arguments_are_named(kwargs, needle):
    from vrs_symbolic.sim import simulate

    with pytest.raises(TypeError, match=needle):
        simulate("fig9", **kwargs)


def test_d11_a_bad_row_is_cut(tmp_path, capsys):
    csv = tmp_path / "big.csv"
    csv.write_text("x,y\n0,0\n1,1\n" + "z" * 5_000_000 + "\n", encoding="utf-8")
    code, _, err = vrs(capsys, "simulate", "fig6", "--path", csv, "--out", tmp_path / "o")
    assert code == 2
    one_line_error(err, "big.csv, line 4", "(5000002 characters)")
    assert len(err) < 1000


def test_d11_rows_of_files_outside_the_scenario_folder_are_not_echoed(tmp_path, capsys):
    secret = tmp_path / "elsewhere" / "secret.txt"
    secret.parent.mkdir()
    secret.write_text("header\nTOP-SECRET-LINE\n", encoding="utf-8")
    folder = tmp_path / "scenarios"
    folder.mkdir()
    sc = scenario_file(folder, "fig6", lambda t: t.replace('kind = "paper32"\nt_start = 0.0\nt_end = 150.0',
                                                           f'kind = "csv"\nfile = "{secret}"'))
    code, _, err = vrs(capsys, "simulate", sc, "--out", tmp_path / "o")
    assert code == 2
    one_line_error(err, "secret.txt, line 2", "row not shown")
    assert "TOP-SECRET" not in err


# ---------------------------------------------------------------------------- D12 minor


def test_d12_a_corrupt_cached_library_is_rebuilt(tmp_path, monkeypatch):
    if not shutil.which("cc"):
        pytest.skip("no host C compiler")
    import casadi as ca

    from vrs_symbolic.sim.compiled import compile_function, function_digest

    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x")
    f = ca.Function("vrs_test_corrupt_cache", [x], [3 * x + 1])
    so = tmp_path / f"vrs_test_corrupt_cache_{function_digest(f)}.so"
    so.write_bytes(b"\x7fELF truncated")
    with pytest.warns(RuntimeWarning, match="rebuilding"):
        g = compile_function(f)
    assert float(g(2.0)) == 7.0
    assert so.stat().st_size > 1000 and isinstance(g, ca.Function)


def test_d12_empty_out(capsys):
    code, _, err = vrs(capsys, "simulate", "fig6", "--out", "")
    assert code == 2
    one_line_error(err, "--out", "expected a folder name")


def test_d12_landscape_target_nan(capsys, monkeypatch):
    import vrs_symbolic.cli.landscape as cli_landscape

    monkeypatch.setattr(cli_landscape, "gain_landscape",
                        lambda *a, **k: (_ for _ in ()).throw(AssertionError("the landscape ran")))
    code, _, err = vrs(capsys, "landscape", "--scenario", "fig9", "--params", "K_x", "--target", "nan")
    assert code == 2
    one_line_error(err, "--target", "nan")
