"""Issue 25 (hardening, second pass), item by item through the ``vrs`` command and the API.

Each test names its item (I1 ... I17, the issue's numbering). Exit codes as in
``vrs_symbolic.cli``: 0 success, 1 a failed check, 2 bad input, 130 Ctrl-C, 143 SIGTERM.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import re

import pytest


from helpers import REPO, checkout_env, vrs

FORMATIONS = REPO / "vrs_symbolic" / "formations"
PAPER_GAINS = REPO / "gains" / "paper.toml"


def vrs_process(*argv, cwd=None, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "vrs_symbolic.cli", *map(str, argv)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=checkout_env(), cwd=cwd, **kw)


def error_line(err: str, *needles: str) -> str:
    """stderr holds exactly one ``error:`` line, no traceback, with every needle."""
    lines = [ln for ln in err.strip().splitlines() if ": error: " in ln]
    assert "Traceback" not in err and len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


CAMPAIGN = ("campaign", "exp1", "--trials", "4", "--chunk-size", "2", "--workers", "1", "--duration", "6",
            "--no-progress")


# ------------------------------------------------------------------------ I1 outputs


@pytest.fixture
def fifo(tmp_path) -> Path:
    path = tmp_path / "p"
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("make_argv, flag", [
    (lambda p: ["verify", "--map", "--map-scenario", "none", "--out", p.with_suffix(".png")], "--out"),
    (lambda p: ["verify", "--derive-schedule", "--write-gains", p.with_suffix(".toml")], "--write-gains"),
    (lambda p: ["tune", "--scenario", "exp1", "--params", "M_a,B_a", "--file", p.with_suffix(".toml")], "--file"),
    (lambda p: ["tune", "--scenario", "fig9", "--file", p.with_suffix(".toml")], "--file"),
    (lambda p: ["tune", "--scenario", "fig9", "--out", p.with_suffix(".toml")], "--out"),  # deprecated: a file
    (lambda p: ["landscape", "--scenario", "fig9", "--file", p.with_suffix(".json")], "--file"),
    (lambda p: ["landscape", "--scenario", "fig9", "--out", p.with_suffix(".json")], "--out"),  # deprecated: a file
    (lambda p: ["verify", "--json", p.with_suffix(".json"), "--no-figure"], "--json"),
], ids=["verify-map", "write-gains", "tune-admittance", "tune", "tune-out-file", "landscape", "landscape-out-file", "verify-json"])
def test_i1_a_fifo_output_is_refused_before_the_work(tmp_path, capsys, make_argv, flag):
    argv = make_argv(tmp_path / "p")
    target = Path(argv[argv.index(flag) + 1])
    os.mkfifo(target)
    code, out, err = vrs(capsys, *argv)
    assert code == 2
    error_line(err, flag, str(target), "not a regular file")
    assert stat.S_ISFIFO(os.lstat(target).st_mode)  # not replaced
    assert "preparing" not in err and out == ""  # refused before the work started


def test_i1_a_symlink_to_a_fifo_and_a_device_are_refused(tmp_path, capsys, fifo):
    link = tmp_path / "map.png"
    link.symlink_to(fifo)
    code, _, err = vrs(capsys, "verify", "--map", "--map-scenario", "none", "--out", link)
    assert code == 2 and link.is_symlink() and stat.S_ISFIFO(os.stat(link).st_mode)
    error_line(err, "--out", "not a regular file")
    dev = tmp_path / "null.gif"
    dev.symlink_to("/dev/null")
    run = tmp_path / "run"
    run.mkdir()
    code, _, err = vrs(capsys, "animate", run, "--file", dev)
    assert code == 2 and os.path.realpath(dev) == "/dev/null" and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    error_line(err, "--file", "not a regular file")
    (tmp_path / "gifs").mkdir()
    (tmp_path / "gifs" / "animation.gif").symlink_to("/dev/null")  # the documented name in the --out folder
    code, _, err = vrs(capsys, "animate", run, "--out", tmp_path / "gifs")
    assert code == 2 and os.path.realpath(tmp_path / "gifs" / "animation.gif") == "/dev/null"
    error_line(err, "--out", "animation.gif", "not a regular file")


# ------------------------------------------------------------------ I2-I5, I7 campaigns


def test_i2_a_second_campaign_into_a_locked_folder_gets_exit_2(tmp_path, capsys):
    out = tmp_path / "C"
    first = vrs_process(*CAMPAIGN[:3], "40", *CAMPAIGN[4:], "--out", out)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (out / "trials.csv").exists():  # written once the run has started
            time.sleep(0.05)
        assert (out / "trials.csv").exists(), first.stderr.read() if first.poll() is not None else "not started"
        code, _, err = vrs(capsys, *CAMPAIGN, "--seed", "2", "--out", out, "--force")
        assert code == 2
        error_line(err, "another campaign", str(out))
    finally:
        first.send_signal(signal.SIGINT)
        first.wait(timeout=120)
    header, *rows = (out / "trials.csv").read_text().splitlines()
    assert [int(r.split(",")[0]) for r in rows] == list(range(len(rows)))  # one campaign's rows, in order


def test_i3_a_folder_that_is_not_a_campaigns_is_refused(tmp_path, capsys):
    out = tmp_path / "U"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "mine.png").write_bytes(b"mine")
    (out / "trials.csv").write_text("my data\n")
    before = snapshot(out)
    code, _, err = vrs(capsys, *CAMPAIGN, "--out", out)
    assert code == 2
    error_line(err, "--out", "not empty", "campaign.json")
    assert snapshot(out) == before


def test_i3_a_rerun_needs_force_and_removes_only_the_campaigns_own_files(tmp_path, capsys):
    out = tmp_path / "C"
    assert vrs(capsys, *CAMPAIGN, "--out", out)[0] == 0
    manifest = json.loads((out / "campaign.json").read_text())
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert sorted(Path(f).name for f in manifest["files"]) == figures and "ecdf_error.png" in figures
    (out / "figures" / "mine.png").write_bytes(b"mine")
    (out / "notes.txt").write_text("mine")
    before = snapshot(out)
    code, _, err = vrs(capsys, *CAMPAIGN, "--out", out)
    assert code == 2
    error_line(err, "holds a campaign", "--force", "--resume")
    assert snapshot(out) == before
    # --force with one varied parameter: the figures of the others go, the user's files stay
    code, _, err = vrs(capsys, *CAMPAIGN, "--out", out, "--force", "--vary", "mass=0.3")
    assert code == 0, err
    assert sorted(p.name for p in (out / "figures").glob("*.png")) == ["ecdf_error.png", "error_vs_mass_scale.png",
                                                                       "mine.png"]
    assert (out / "notes.txt").read_text() == "mine" and (out / "figures" / "mine.png").read_bytes() == b"mine"


@pytest.mark.slow  # dask retries a refused connection until its connect timeout (about 20 s)
def test_i4_a_failed_rerun_keeps_the_finished_campaign(tmp_path, capsys):
    out = tmp_path / "C"
    assert vrs(capsys, *CAMPAIGN, "--out", out, "--no-plots")[0] == 0
    before = snapshot(out)
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code, _, err = vrs(capsys, *CAMPAIGN, "--out", out, "--no-plots", "--force", "--dask", f"tcp://127.0.0.1:{port}")
    assert code == 2
    error_line(err, f"tcp://127.0.0.1:{port}")
    assert snapshot(out) == before


def test_i5_an_empty_out_is_refused_and_the_current_folder_untouched(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "trials.csv").write_text("mine\n")
    (tmp_path / "summary.json").write_text("{}")
    code, _, err = vrs(capsys, *CAMPAIGN, "--out", "")
    assert code == 2
    error_line(err, "--out", "''")
    assert (tmp_path / "trials.csv").read_text() == "mine\n" and (tmp_path / "summary.json").read_text() == "{}"


def test_i7_resume_refuses_a_changed_gain_file(tmp_path, capsys):
    gains = tmp_path / "g.toml"
    gains.write_text(PAPER_GAINS.read_text())
    out = tmp_path / "R"
    argv = (*CAMPAIGN, "--no-plots", "--gains", gains, "--out", out)
    assert vrs(capsys, *argv)[0] == 0
    digests = json.loads((out / "campaign.json").read_text())["digests"]
    assert set(digests) == {"scheme", "gains", "scenario", "formation", "path"}
    assert vrs(capsys, *argv, "--resume")[0] == 0  # unchanged: resumes (nothing left to run)
    gains.write_text(PAPER_GAINS.read_text().replace("K_x = 0.6", "K_x = 0.7"))
    assert "K_x = 0.7" in gains.read_text()
    before = snapshot(out)
    code, _, err = vrs(capsys, *argv, "--resume")
    assert code == 2
    error_line(err, "--resume", "gains", "changed")
    assert snapshot(out) == before


def test_i15_a_corrupt_campaign_json_is_named(tmp_path, capsys):
    out = tmp_path / "C"
    out.mkdir()
    (out / "campaign.json").write_text("[1, 2]")
    code, _, err = vrs(capsys, *CAMPAIGN, "--out", out, "--resume")
    assert code == 2
    error_line(err, "campaign.json", "not a campaign file")


def test_i15_a_too_short_campaign_fails_before_any_trial(tmp_path, capsys):
    out = tmp_path / "D"
    code, _, err = vrs(capsys, *CAMPAIGN[:-2], "3", "--no-progress", "--out", out)
    assert code == 2
    error_line(err, "--duration", "longer than 5 s")
    assert not (out / "trials.csv").exists()


# --------------------------------------------------------------------------- I6 codegen


def test_i6_codegen_keeps_a_users_main_c(tmp_path, capsys):
    out = tmp_path / "K"
    out.mkdir()
    (out / "main.c").write_text("int main(void) { return 42; }\n")
    (out / "other.txt").write_text("mine")
    code, _, err = vrs(capsys, "codegen", "--out", out)
    assert code == 2
    error_line(err, "main.c", "not written by vrs codegen")
    assert sorted(p.name for p in out.iterdir()) == ["main.c", "other.txt"]
    assert (out / "main.c").read_text() == "int main(void) { return 42; }\n"
    (out / "main.c").unlink()
    assert vrs(capsys, "codegen", "--out", out)[0] == 0
    first = snapshot(out)
    assert vrs(capsys, "codegen", "--out", out)[0] == 0  # its own files are regenerated
    assert snapshot(out).keys() == first.keys() and (out / "other.txt").read_text() == "mine"


# ------------------------------------------------------------------ I8 Kalman sigmas


@pytest.mark.parametrize("zero", ["position_sigma_m", "speed_sigma_mps", "heading_sigma_rad"])
def test_i8_a_kalman_filter_with_a_zero_sigma_is_refused(tmp_path, zero):
    from vrs_symbolic.params import ParamError
    from vrs_symbolic.scenarios import load_scenario

    sigmas = {"position_sigma_m": 0.05, "speed_sigma_mps": 0.02, "heading_sigma_rad": 0.02, zero: 0.0}
    path = tmp_path / "kf.toml"
    path.write_text('base = "exp1-sensors"\n[sensors]\nestimator = "kalman"\n'
                    + "".join(f"{k} = {v}\n" for k, v in sigmas.items()), encoding="utf-8")
    with pytest.raises(ParamError, match=f"sensors.{zero}: the Kalman filter"):
        load_scenario(path)
    path.write_text(path.read_text().replace(f"{zero} = 0.0", f"{zero} = 0.01"))
    assert load_scenario(path).sensors.estimator == "kalman"


# ------------------------------------------------------------------ I9 stiff links


def _stiff_formation(tmp_path, stiffness: str) -> Path:
    text = (FORMATIONS / "parallel2.toml").read_text()
    lines = [f"stiffness_n_per_m = {stiffness}" if ln.strip().startswith("stiffness_n_per_m") else ln
             for ln in text.splitlines()]
    path = tmp_path / "stiff.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_i9_the_stiffest_link_mode_matches_the_two_mass_spring():
    # reference: two 36 kg modules (mass_scale of the plant) on one pin of stiffness k, damping c: the relative mode
    # has lambda^2 + (2c/m) lambda + 2k/m = 0, |lambda| = sqrt(2k/m) when underdamped
    from vrs_symbolic.sim import initial_module_states, loop_parameters, plan_loop
    from vrs_symbolic.verify.links import linked_step_check

    sc, gs, _, fm = plan_loop("exp1").inputs
    plant = loop_parameters(sc, gs).plant
    poses = initial_module_states(sc, fm, np.asarray(sc.initial_pose, float))[:, :3]
    stiff = fm.with_link_stiffness_scaled(1e4)
    k, c = stiff.links[0].stiffness_n_per_m, stiff.links[0].damping_ns_per_m
    check = linked_step_check(stiff, plant, poses, 1e-3)
    closed_form = abs(np.roots([1.0, 2 * c / plant.m, 2 * k / plant.m])).max()
    assert check.max_rate == pytest.approx(closed_form, rel=1e-3)
    assert not check.stable and check.max_rate * 1e-3 > 2.78


def test_i9_a_plant_step_past_rk4s_limit_is_refused_by_name(tmp_path, capsys):
    stiff = _stiff_formation(tmp_path, "2e8")
    code, _, err = vrs(capsys, "simulate", "exp1", "--formation", stiff, "--duration", "6", "--no-plots",
                       "--out", tmp_path / "S")
    assert code == 2
    line = error_line(err, "plant_rate_hz", "2e+08 N/m", "RK4")
    needed = float(line.split("plant_rate_hz >= ")[1].split(" Hz")[0])
    assert needed == 1200  # sqrt(2 * 2e8 / 36) / 2.78 = 1199 Hz, a multiple of the 10 Hz control rate
    assert not (tmp_path / "S" / "metrics.json").exists()


# ------------------------------------------------------------------ I10 admittance


@pytest.mark.slow
def test_i10_an_admittance_past_its_euler_limit_fails_verify_and_warns_in_simulate(tmp_path, capsys):
    gains = tmp_path / "adm.toml"
    gains.write_text(PAPER_GAINS.read_text().replace("M_a = 200.0", "M_a = 1.0").replace("B_a = 150.0", "B_a = 30.0"))
    # 1 - dt B_a / M_a = 1 - 0.1 * 30 = -2: |pole| > 1 at 10 Hz; the same at 20 Hz: -0.5, stable
    code, out, _ = vrs(capsys, "verify", "--gains", gains, "--samples", "1000", "--starts", "1", "--vr-max", "2")
    assert code == 1 and "[admittance_discrete_stability]" in out and "dt B_a / M_a = 3" in out
    code, out, _ = vrs(capsys, "verify", "--gains", gains, "--samples", "1000", "--starts", "1", "--vr-max", "2",
                       "--rate", "20")
    assert "admittance_discrete_stability" not in out
    code, _, err = vrs(capsys, "simulate", "exp1", "--gains", gains, "--duration", "6", "--no-plots",
                       "--out", tmp_path / "S")
    assert code == 0 and "warning: admittance: the Euler step of eq (9) at 10 Hz is unstable" in err


def test_i9_a_blow_up_is_reported_as_such_not_as_a_controller_failure():
    from types import SimpleNamespace

    from vrs_symbolic.metrics import compute_metrics, divergence_cause
    from vrs_symbolic.sim import simulate

    fig9 = simulate("fig9", duration_s=40.0)  # the paper's gains at 10 Hz: a module leaves the 50 m bound
    assert compute_metrics(fig9)["divergence_cause"] == "module_error_above_bound"
    assert compute_metrics(simulate("fig10", duration_s=6.0))["divergence_cause"] is None
    # the plant state gone non-finite (an integrator blow-up): told apart from the controller's failures
    mods = SimpleNamespace(X_end=np.array([[1.0, 2.0, np.nan, 0.0, 0.0]]), k_end=2,
                           logs={"q_r": np.zeros((2, 1, 3))}, position_error=np.zeros((2, 1)))
    blown = SimpleNamespace(diverged=True, vrs=SimpleNamespace(lost_path=False, diverged=False), modules=mods,
                            scenario=SimpleNamespace(divergence_bound_m=50.0))
    assert divergence_cause(blown) == "plant_state_not_finite"


# ------------------------------------------------------------------ I11 no-op options


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "fig9", "--links", "on", "--duration", "6"], "--links: on, but formation 'arrow3' has no links"),
    (["simulate", "exp1", "--links", "off", "--admittance", "on", "--duration", "6"], "--admittance"),
    (["simulate", "fig9", "--admittance", "on", "--duration", "6"], "--admittance"),
    (["verify", "--write-gains", "x.toml"], "--write-gains: applies to --derive-schedule only"),
    (["tune", "--scenario", "fig9", "--w-link-force", "3"], "--w-link-force"),
    (["campaign", "fig9", "--trials", "2", "--vary", "link_stiffness=0.2", "--duration", "6"], "--vary: link_stiffness"),
    (["campaign", "fig9", "--trials", "2", "--links", "on", "--duration", "6"], "--links"),
])
def test_i11_options_that_would_do_nothing_are_refused(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    extra = ["--out", out] if argv[0] in ("simulate", "campaign") else []
    code, _, err = vrs(capsys, *argv, *extra)
    assert code == 2
    error_line(err, needle)
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("kwargs, needle", [
    ({"links": True}, "links: True, but formation 'arrow3' has no links"),
    ({"admittance": True}, "admittance: True, but formation 'arrow3' has no links"),
])
def test_i11_the_library_refuses_the_same_no_op_switches(kwargs, needle):
    from vrs_symbolic.sim import simulate

    with pytest.raises(ValueError, match=re.escape(needle)):
        simulate("fig9", duration_s=1.0, **kwargs)


def test_i11_the_library_refuses_admittance_on_a_run_with_its_links_off():
    from vrs_symbolic.sim import simulate

    with pytest.raises(ValueError, match="admittance: True, but links=False"):
        simulate("exp1", duration_s=1.0, links=False, admittance=True)


# ------------------------------------------------------------------ I12 dask


class _SilentServer:
    """A TCP port that accepts connections and never answers (not a dask scheduler)."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.conns = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                self.conns.append(self.sock.accept()[0])
            except OSError:
                return

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.slow
def test_i12_a_silent_dask_address_gives_exit_2_naming_it(tmp_path):
    pytest.importorskip("distributed")
    server = _SilentServer()
    try:
        address = f"tcp://127.0.0.1:{server.port}"
        proc = vrs_process(*CAMPAIGN, "--out", tmp_path / "C", "--dask", address)
        _, err = proc.communicate(timeout=120)  # the connect timeout is 20 s (limit dask.connect_timeout_s)
        assert proc.returncode == 2
        error_line(err, address, "dask.connect_timeout_s")
    finally:
        server.close()


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_i12_a_signal_while_connecting_ends_the_campaign(tmp_path, sig, code):
    pytest.importorskip("distributed")
    server = _SilentServer()
    try:
        proc = vrs_process(*CAMPAIGN, "--out", tmp_path / "C", "--dask", f"tcp://127.0.0.1:{server.port}",
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        deadline = time.time() + 60
        while time.time() < deadline and len(server.conns) == 0:  # connected: now in the handshake
            time.sleep(0.05)
        assert server.conns, "the campaign never connected"
        proc.send_signal(sig)
        proc.communicate(timeout=10)
        assert proc.returncode == code
    finally:
        server.close()


# ------------------------------------------------------------------ I13 signals through ipopt


@pytest.mark.slow
@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")])
def test_i13_a_signal_during_the_ipopt_search_of_verify_ends_it(sig, code, word):
    # 5000 ipopt starts: about a minute of adversarial search after the 1000 samples
    proc = vrs_process("verify", "--starts", "5000", "--samples", "1000", "--no-figure",
                       preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(8.0)
    assert proc.poll() is None
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=15)  # before the fix: the rest of the search ran (40-80 s), exit 1
    assert proc.returncode == code and word in err and "KeyboardInterruptException" not in err


def test_i13_deferred_signals_delivers_after_the_block():
    from vrs_symbolic.interrupts import deferred_signals

    seen = []
    previous = signal.signal(signal.SIGTERM, lambda s, f: seen.append(("handler", s)))
    try:
        with deferred_signals():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            seen.append("block went on")
        assert seen == ["block went on", ("handler", signal.SIGTERM)]
        with pytest.raises(KeyboardInterrupt):
            with deferred_signals():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
    finally:
        signal.signal(signal.SIGTERM, previous)


# ------------------------------------------------------------------ I14 bounds


@pytest.mark.parametrize("argv, limit_name", [
    (["verify", "--substeps", "1000000000"], "verify.substeps"),
    (["verify", "--samples", "100000000000"], "verify.n_samples"),
    (["campaign", "exp1", "--trials", "1000000000", "--out", "{tmp}/c"], "campaign.trials"),
    (["campaign", "exp1", "--trials", "10", "--dask", "local", "--workers", "1000", "--out", "{tmp}/c"], "workers"),
    (["animate", "{tmp}", "--dpi", "1500"], "animate.dpi"),
    (["animate", "{tmp}", "--dpi", "1e-3"], "animate.dpi"),
    (["landscape", "--scenario", "fig9", "--points", "1000000"], "landscape.points"),
    (["landscape", "--scenario", "fig9", "--points", "100"], "landscape.grid_points"),
    (["tune", "--scenario", "fig9", "--method", "cma", "--popsize", "100000"], "tune.popsize"),
    (["tune", "--scenario", "fig9", "--method", "cma", "--popsize", "0"], "tune.popsize"),
    (["codegen", "--out", "{tmp}/k", "--prefix", "a" + "b" * 249], "codegen.prefix_length"),
])
def test_i14_unbounded_inputs_are_refused_naming_the_limit(tmp_path, capsys, argv, limit_name):
    from vrs_symbolic.limits import LIMITS

    code, _, err = vrs(capsys, *[a.replace("{tmp}", str(tmp_path)) for a in argv])
    assert code == 2
    error_line(err, f"limit {limit_name} = ", "vrs list limits")
    assert limit_name in LIMITS
    assert not (tmp_path / "c").exists() and not (tmp_path / "k").exists()


def test_i14_a_formation_of_30_modules_is_refused():
    from vrs_symbolic.formation import Formation
    from vrs_symbolic.params import ParamError

    n = 30
    with pytest.raises(ParamError, match="formation 'big': modules: 30 is outside limit formation.modules"):
        Formation(tuple(f"m{i}" for i in range(n)), (1.0,) * n, tuple(np.linspace(0, 6, n)), name="big")


def test_i14_api_bounds_name_the_argument():
    from vrs_symbolic.verify import verify

    with pytest.raises(ValueError, match="n_samples: 1000000000.* is outside limit verify.n_samples"):
        verify("paper", n_samples=1e308)
    with pytest.raises(ValueError, match="n_samples: expected a positive integer"):
        verify("paper", n_samples=math.inf)


def test_i14_vrs_list_limits_lists_every_bound_and_readme_cites_it(capsys):
    from vrs_symbolic.limits import LIMITS

    code, out, _ = vrs(capsys, "list", "limits")
    assert code == 0
    listed = [line.split()[0] for line in out.strip().splitlines()]
    assert listed == list(LIMITS)
    readme = (REPO / "README.md").read_text()
    assert "vrs list limits" in readme and "vrs_symbolic/limits.py" in readme


def test_i14_the_chunks_are_made_as_they_are_submitted():
    from vrs_symbolic.campaign.runner import _chunks

    chunks = _chunks(0, 10**7, 4)
    assert not isinstance(chunks, list)
    assert next(chunks) == [0, 1, 2, 3] and next(chunks) == [4, 5, 6, 7]
    assert list(_chunks(8, 11, 4)) == [[8, 9, 10]]


def test_i14_more_local_workers_than_cpus_says_so(monkeypatch):
    import warnings

    from vrs_symbolic.campaign import executors

    monkeypatch.setattr(executors.os, "cpu_count", lambda: 2)
    with pytest.warns(UserWarning, match="workers: 3 local processes on 2 CPUs"):
        ex = executors.open_executor(workers=3)
    ex.shutdown()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        executors.open_executor(workers=2).shutdown()  # up to the CPUs: silent


# ------------------------------------------------------------------ I16 Python API


def test_i16_api_type_errors_name_the_argument(tmp_path):
    from vrs_symbolic import generate_bundle
    from vrs_symbolic.verify import verify

    with pytest.raises(TypeError, match="config: expected a BundleConfig"):
        generate_bundle(tmp_path / "k", config=5)
    with pytest.raises(TypeError, match="region: expected an OperatingRegion"):
        verify("paper", region=0)
    with pytest.raises(TypeError, match="trajectories: expected True or False"):
        verify("paper", trajectories="yes")
    assert not (tmp_path / "k").exists()


# ------------------------------------------------------------------ I17 animate's file mode


def test_i17_the_gif_gets_the_mode_of_an_ordinary_new_file(tmp_path, capsys):
    run = tmp_path / "run"
    t = np.arange(30) * 0.1
    cols = {"t": t, "vrs_x": t, "vrs_y": 0 * t, "vrs_th": 0 * t, "a_x": t, "a_y": 1 + 0 * t, "a_th": 0 * t,
            "a_x_r": t, "a_y_r": 1 + 0 * t, "a_pos_err": 0 * t}
    run.mkdir()
    np.savetxt(run / "trajectory.csv", np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols),
               comments="", fmt="%.9g")
    old = os.umask(0o022)
    try:
        code, _, err = vrs(capsys, "animate", run, "--frames", "5")
    finally:
        os.umask(old)
    assert code == 0, err
    gif = run / "animation.gif"
    assert stat.S_IMODE(os.stat(gif).st_mode) == 0o644  # 0666 less the umask, as open() gives
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert [p.name for p in run.iterdir() if p.name.endswith(".tmp")] == []


def test_i16_integers_beyond_a_double_are_value_errors_naming_the_argument():
    from vrs_symbolic import simulate
    from vrs_symbolic.campaign.trials import CampaignSpec
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.verify import verify

    big = 10**400
    with pytest.raises(ValueError, match="duration_s: expected a finite number, got an integer of 401 digits"):
        simulate("fig6", duration_s=big)
    with pytest.raises(ValueError, match="control_rate_hz: expected a finite number"):
        simulate("fig6", control_rate_hz=big)
    with pytest.raises(ValueError, match="rate_hz: expected a finite number > 0, got an integer of 401 digits"):
        verify("paper", rate_hz=big)
    with pytest.raises(ValueError, match="duration_s: expected a positive number or None, got an integer"):
        CampaignSpec("exp1", 4, duration_s=big)
    with pytest.raises(TypeError, match="result: expected a SimResult"):
        compute_metrics(1)


def test_i15_a_corrupt_trials_csv_is_named_on_resume(tmp_path, capsys):
    out = tmp_path / "C"
    assert vrs(capsys, *CAMPAIGN, "--no-plots", "--out", out)[0] == 0
    lines = (out / "trials.csv").read_text().splitlines()
    lines[2] = "abc," + lines[2].split(",", 1)[1]
    (out / "trials.csv").write_text("\n".join(lines) + "\n")
    code, _, err = vrs(capsys, *CAMPAIGN, "--no-plots", "--out", out, "--resume")
    assert code == 2
    error_line(err, "trials.csv, line 3: not a row of numbers")


@pytest.mark.parametrize("argv, name", [
    (["simulate", "fig6", "--duration", "6", "--no-plots"], "metrics.json"),
    (["simulate", "fig6", "--duration", "6", "--no-plots"], "trajectory.csv"),
    (list(CAMPAIGN), "trials.csv"),
])
def test_i1_a_fifo_in_place_of_a_file_of_the_out_folder_is_refused(tmp_path, capsys, argv, name):
    out = tmp_path / "o"
    out.mkdir()
    os.mkfifo(out / name)
    code, _, err = vrs(capsys, *argv, "--out", out)
    assert code == 2
    error_line(err, "--out", name, "not a regular file")
    assert stat.S_ISFIFO(os.lstat(out / name).st_mode)


def _run_folder(folder: Path, vrs_x) -> Path:
    t = np.arange(len(vrs_x)) * 0.1
    cols = {"t": t, "vrs_x": vrs_x, "vrs_y": 0 * t, "vrs_th": 0 * t, "a_x": vrs_x, "a_y": 1 + 0 * t, "a_th": 0 * t,
            "a_x_r": t, "a_y_r": 1 + 0 * t, "a_pos_err": 0 * t}
    folder.mkdir()
    np.savetxt(folder / "trajectory.csv", np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols),
               comments="", fmt="%.9g")
    return folder


def test_i15_animate_draws_a_diverged_run_and_names_one_with_nothing_finite(tmp_path, capsys):
    x = np.arange(30) * 0.1
    x[20:] = np.inf  # diverged after 2 s
    code, _, err = vrs(capsys, "animate", _run_folder(tmp_path / "diverged", x), "--frames", "10")
    assert code == 0, err
    code, _, err = vrs(capsys, "animate", _run_folder(tmp_path / "nan", np.full(30, np.nan)), "--frames", "10")
    assert code == 2
    error_line(err, "run_dir", "no finite VRS or path position")


@pytest.mark.slow
def test_i13_sigterm_during_a_large_cma_generation_ends_tune_at_once(tmp_path):
    out = tmp_path / "t.toml"
    proc = vrs_process("tune", "--scenario", "fig9", "--method", "cma", "--popsize", "1000", "--max-iter", "50",
                       "--no-heldout", "--no-progress", "--file", out)
    time.sleep(15.0)  # set-up (about 5 s here), then inside the first generation of 1000 candidates
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    # a hang bound, not a speed test: before, the rest of the generation (about 40 s) and the exact re-simulation ran
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert "the best result so far was written" in err and out.exists()


def test_i3_force_on_a_campaign_of_an_older_version_removes_only_campaign_figures(tmp_path, capsys):
    out = tmp_path / "C"
    assert vrs(capsys, *CAMPAIGN, "--out", out)[0] == 0
    manifest = json.loads((out / "campaign.json").read_text())
    del manifest["files"], manifest["digests"]  # as the toolkit wrote it before issue 25
    (out / "campaign.json").write_text(json.dumps(manifest))
    (out / "figures" / "mine.png").write_bytes(b"mine")
    assert vrs(capsys, *CAMPAIGN, "--out", out, "--force", "--vary", "mass=0.3")[0] == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["ecdf_error.png", "error_vs_mass_scale.png",
                                                                   "mine.png"]


def test_i9_a_real_blow_up_reports_its_cause_and_no_link_peak(monkeypatch):
    """Past RK4's limit (the before-run check bypassed), the plant blows up in the first period:
    the cause is the plant, and the link peak is not known (null), not the 0.0 of the logged start."""
    import vrs_symbolic.sim as sim
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.scenarios import load_scenario

    monkeypatch.setattr("vrs_symbolic.sim.step_checks.check_linked_plant_step", lambda *a, **k: None)
    # parallel2 at 2e4 N/m x 1e6 = 2e10 N/m: |lambda| h ~ 3e4 at 1 kHz, far past 2.78
    sc = load_scenario("fig10").replace(link_stiffness_scale=1e6, duration_s=3.0)
    m = compute_metrics(sim.simulate(sc, formation="parallel2"))
    assert m["diverged"] and m["divergence_cause"] == "plant_state_not_finite"
    assert m["link_force_max_n"] is None and m["link_stretch_max_m"] is None and m["link_force_rms_n"] is None
    assert [e["force_max_n"] for e in m["per_link"]] == [None]
    ok = compute_metrics(sim.simulate(load_scenario("fig10").replace(duration_s=3.0), formation="parallel2"))
    assert ok["divergence_cause"] is None and ok["link_force_max_n"] > 0


# ------------------------------------------------------------------ I15, third re-hunt (variants of the new options)


@pytest.mark.parametrize("argv, needle", [
    # an empty spread list would check the nominal plant and give a verdict on nothing
    (["verify", "--uncertainty", ""], "--uncertainty: expected NAME=SPREAD"),
    (["verify", "--uncertainty", "  "], "--uncertainty: expected NAME=SPREAD"),
    (["simulate", "fig10", "--path", os.devnull], "--path: '/dev/null' is not a file"),
    (["simulate", "fig10", "--path", "no-such-file.csv"], "--path: 'no-such-file.csv' is not found"),
    (["verify", "--schedule", os.devnull], "--schedule: /dev/null: missing key 'modules'"),
    (["verify", "--schedule", "no-such-schedule.toml"], "--schedule: slot schedule: cannot read"),
    (["campaign", "fig10", "--trials", "2", "--dask", "tcp://127.0.0.1:notaport"], "--dask: expected a scheduler address"),
    (["campaign", "fig10", "--trials", "2", "--dask", "tcp://:8786"], "--dask: expected a scheduler address"),
    (["verify", "--scenario", "no-such-scenario"], "--scenario: unknown scenario or case 'no-such-scenario'"),
])
def test_i15_rehunt_the_option_is_named(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    extra = ["--out", tmp_path / "out"] if argv[0] in ("simulate", "campaign") else []
    code, _, err = vrs(capsys, *argv, *extra)
    assert code == 2, err
    assert needle in err, err
    assert "Traceback" not in err and not (tmp_path / "out" / "trials.csv").exists()


def test_i16_simulate_names_a_corridor_of_the_wrong_type():
    from vrs_symbolic.sim import simulate

    with pytest.raises(TypeError, match="corridor: expected a vrs_symbolic.paths.corridor.Corridor or None, got int: 5"):
        simulate("fig10", corridor=5, duration_s=1.0)
