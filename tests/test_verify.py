"""Lyapunov verification: wrong laws are caught, bad gains refused, the discrete boundary
agrees with the analytic condition, the sampled-data map with an independent simulation."""

from __future__ import annotations

import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vrs_symbolic import derive, verify as V
from vrs_symbolic.params import GainSet, ModuleGains, ParamError, save_gains
from vrs_symbolic.symbolic.backstepping import kinematic_law, pose_error
from vrs_symbolic.verify.sliding_mode import _smc_function
from helpers import checkout_env
from wrong_laws import WRONG_LAWS, kx_flipped

PAPER = ModuleGains()
SMALL_REGION = V.OperatingRegion(vr_max=4.0, e_xy_max=0.3, omega_r_max=0.5)


def _cli(argv, monkeypatch):
    from vrs_symbolic import cli

    # only this sub-command: the CLI imports every sub-command module, others may be in flux
    monkeypatch.setattr(cli, "COMMANDS", {"verify": cli.COMMANDS["verify"]})
    return cli.main(argv)


# ---------------------------------------------------------------- evaluation of CasADi on columns

@pytest.mark.parametrize("backend", V.EVALUATOR_BACKENDS)
@pytest.mark.parametrize("build", [
    lambda: derive.w1_dot_function(),
    lambda: V.sampled_step_function(),
    lambda: V.linearised_step_function(),
    lambda: _smc_function("model"),
])
def test_column_evaluator_matches_casadi(build, backend):
    f = build()
    rng = np.random.default_rng(3)
    ev = V.ColumnEvaluator(f, chunk=16, backend=backend)
    for n in (1, 3, 50, 131):  # fewer than, and not a multiple of, each compiled block
        ins = [np.abs(rng.normal(size=(f.numel_in(i), n))) + 0.1 for i in range(f.n_in())]
        ins[-1] = ins[-1][:, :1]  # one input broadcast to every column
        ours = ev(*ins)
        theirs = f.map(n)(*[x if x.shape[1] == n else np.repeat(x, n, axis=1) for x in ins])
        theirs = theirs if isinstance(theirs, (list, tuple)) else [theirs]
        for i, (a, b) in enumerate(zip(ours, theirs)):
            r, c = f.size1_out(i), f.size2_out(i)
            b = np.array(b).reshape(r, n, c).transpose(1, 2, 0).reshape(n, r * c).T  # column-major per sample
            assert a.shape == (r * c, n)
            assert np.allclose(a, b, rtol=1e-13, atol=1e-13)


def test_column_evaluator_sparse_input_and_output():
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y")
    A = ca.SX(3, 3)  # structurally sparse output: the zeros must come back as zeros
    A[0, 0], A[2, 1] = ca.sin(x[0]) * y, x[1] / x[2]
    f = ca.Function("sparse_out", [x, y], [A, ca.vertcat(x[0] ** 2, ca.fmax(x[1], y))])
    X = np.random.default_rng(0).normal(size=(3, 77))
    expected = np.array([np.array(f(X[:, k], 0.3)[0]).ravel(order="F") for k in range(77)]).T
    for backend in V.EVALUATOR_BACKENDS:
        A_cols, b_cols = V.ColumnEvaluator(f, backend=backend)(X, [0.3])
        assert np.array_equal(A_cols, expected)
        assert np.allclose(b_cols[0], X[0] ** 2) and np.allclose(b_cols[1], np.fmax(X[1], 0.3))


def test_column_evaluator_named_call():
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    f = ca.Function("named", [x, y], [x * y, ca.sum1(x) - y], ["x", "y"], ["scaled", "rest"])
    X = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    out = V.ColumnEvaluator(f, backend="numpy").named(y=[2.0], x=X)  # by name, in any order
    assert set(out) == {"scaled", "rest"}
    assert np.allclose(out["scaled"], 2 * X) and np.allclose(out["rest"], X.sum(axis=0) - 2)
    with pytest.raises(TypeError, match="missing \\['y'\\], unknown \\['z'\\]"):
        V.ColumnEvaluator(f, backend="numpy").named(x=X, z=1.0)


def test_column_evaluator_falls_back_to_numpy_without_a_compiler(monkeypatch):
    from vrs_symbolic.sim import compiled

    monkeypatch.setattr(compiled, "c_compiler", lambda: None)
    ev = V.ColumnEvaluator(derive.w1_dot_function())
    ins = [np.full((ev.in_sizes[i], 2), 0.5) for i in range(ev.n_in)]
    with pytest.warns(RuntimeWarning, match="numpy"):
        out = ev(*ins)
    assert ev.backend == "numpy"
    assert np.allclose(out[0], V.ColumnEvaluator(derive.w1_dot_function(), backend="numpy")(*ins)[0])
    # against CasADi itself, column by column, on distinct columns
    f = derive.w1_dot_function()
    rng = np.random.default_rng(5)
    ins = [np.abs(rng.normal(size=(ev.in_sizes[i], 7))) + 0.1 for i in range(ev.n_in)]
    out = ev(*ins)
    assert len(out) == f.n_out()
    for k in range(7):
        theirs = f(*[x[:, k] for x in ins])
        theirs = theirs if isinstance(theirs, (list, tuple)) else [theirs]
        for i, b in enumerate(theirs):
            np.testing.assert_allclose(out[i][:, k], np.array(b).ravel(order="F"), rtol=1e-13, atol=1e-13)


def test_column_evaluator_refuses_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        V.ColumnEvaluator(derive.w1_dot_function(), backend="gpu")


# ---------------------------------------------------------------- continuous time

def test_paper_law_has_no_continuous_violation_and_matches_eq20():
    c = V.continuous_check(PAPER, V.OperatingRegion(), n_samples=100_000)
    assert c["max_w1dot"] <= 0 and c["fraction_positive"] == 0
    assert c["closed_form_max_abs_dev"] < 1e-12
    a = V.adversarial_search(PAPER, V.OperatingRegion(), n_starts=8)
    assert a["max_w1dot"] <= V.W1DOT_TOL
    # the maximiser sits on the zero set e_x = e_th = 0 (semi-definiteness)
    assert abs(a["where"]["e_x"]) < 1e-5 and abs(a["where"]["e_th"]) < 1e-5


def test_semidefiniteness_is_detected():
    d = V.definiteness_analysis(PAPER, V.OperatingRegion(), sampled_max=0.0)
    assert d["semidefinite"] and d["definiteness"] == "negative semidefinite"
    assert len(d["null_directions"]) == 1
    assert np.allclose(np.abs(d["null_directions"][0]), [0, 1, 0])
    assert d["null_line_max_abs_w1dot"] < 1e-12
    assert "e_y" in d["what_it_does_not_prove"]


@pytest.mark.parametrize("law", list(WRONG_LAWS.values()), ids=list(WRONG_LAWS))
def test_wrong_laws_are_caught(law):
    c = V.continuous_check(PAPER, V.OperatingRegion(), law, n_samples=50_000)
    assert c["max_w1dot"] > 0.01 and c["fraction_positive"] > 0.01
    d = V.definiteness_analysis(PAPER, V.OperatingRegion(), law, sampled_max=c["max_w1dot"])
    assert d["definiteness"] == "indefinite" and not d["semidefinite"]


def test_wrong_law_hook_is_caught_by_verify():
    def another_papers_law(e, V_r, K_x, K_y, K_th):  # omega_c = omega_r + K_y e_y (no v_r, no heading term)
        return ca.vertcat(V_r[0] * ca.cos(e[2]) + K_x * e[0], V_r[1] + K_y * e[1])

    r = V.verify(PAPER, region=SMALL_REGION, law=another_papers_law, n_samples=20_000, n_starts=4,
                 trajectories=False)
    checks = {v.check for v in r.violations}
    assert "continuous_w1dot" in checks and not r.ok
    assert r.law == "another_papers_law"
    # the adversarial search finds a clearly positive W1dot
    assert r.adversarial["max_w1dot"] > 0.1


def test_flipped_kx_sign_is_caught_by_verify_also_at_the_rate():
    r = V.verify(PAPER, region=SMALL_REGION, law=kx_flipped, n_samples=20_000, n_starts=4, trajectories=False)
    checks = {v.check for v in r.violations}
    assert {"continuous_w1dot", "discrete_stability"} <= checks
    assert r.discrete["max_stable"]["max_stable_vr_mps"] == 0.0  # e_x pole at 1 + K_x T > 1
    assert r.law == "kx_flipped"


def test_cli_offers_only_real_laws(monkeypatch, capsys):
    """``vrs verify --law`` offers no deliberately wrong law, and every law it offers passes eq (19)."""
    import argparse

    from vrs_symbolic.cli import verify as verify_command

    parser = argparse.ArgumentParser()
    verify_command.add_arguments(parser)
    (law_option,) = [a for a in parser._actions if "--law" in a.option_strings]
    offered = set(law_option.choices)
    assert offered == set(V.LAWS) and law_option.default in offered
    assert not offered & set(WRONG_LAWS)
    assert not {fn for fn in WRONG_LAWS.values()} & set(V.LAWS.values())
    for name in offered:
        c = V.continuous_check(PAPER, V.OperatingRegion(), name, n_samples=20_000)
        assert c["max_w1dot"] <= V.W1DOT_TOL, name
    with pytest.raises(ValueError, match="law: expected one of"):
        V.resolve_law("kx_flipped")  # a wrong law has no name in the library
    for name in WRONG_LAWS:
        with pytest.raises(SystemExit) as stop:
            _cli(["verify", "--law", name, "--samples", "10"], monkeypatch)
        assert stop.value.code == 2 and "invalid choice" in capsys.readouterr().err


# ---------------------------------------------------------------- bad input

def test_non_positive_K_y_is_refused():
    with pytest.raises(ParamError, match="K_y.*-1"):
        ModuleGains(K_y=-1.0)
    with pytest.raises(ParamError, match="K_y"):
        ModuleGains(K_y=0.0)


@pytest.mark.parametrize("name", ["K_x", "K_th"])
def test_non_positive_K_x_K_th_are_refused(name):
    bad = PAPER.replace(**{name: -0.5})
    with pytest.raises(ParamError, match=rf"{name}.*-0\.5"):
        V.verify(bad, n_samples=10)
    with pytest.raises(ValueError, match=name):
        V.stable_at_speeds(bad, 10.0, [1.0])


def test_cli_refuses_bad_gain_files(tmp_path, monkeypatch, capsys):
    path = tmp_path / "neg.toml"
    save_gains(GainSet().with_module_gains(K_x=-0.6), path)
    assert _cli(["verify", "--gains", str(path), "--samples", "10"], monkeypatch) == 2
    assert "K_x" in capsys.readouterr().err
    path.write_text(path.read_text().replace("K_y = 3.2", "K_y = 0.0"))
    assert _cli(["verify", "--gains", str(path), "--samples", "10"], monkeypatch) == 2
    assert "K_y" in capsys.readouterr().err


@pytest.mark.parametrize("args, word", [(["--rate", "0"], "--rate"), (["--rate", "nan"], "--rate"),
                                        (["--rate", "-10"], "--rate"), (["--vr-max", "0"], "--vr-max"),
                                        (["--vr-max", "-1"], "--vr-max"), (["--vr-max", "inf"], "--vr-max")])
def test_cli_bad_rate_and_speed(args, word, monkeypatch, capsys):
    assert _cli(["verify", *args, "--samples", "10"], monkeypatch) == 2
    err = capsys.readouterr().err
    assert word in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("call, word", [
    (lambda: V.verify(PAPER, rate_hz=0.0, n_samples=10), "rate_hz"),
    (lambda: V.verify(PAPER, substeps=0, n_samples=10), "substeps"),
    (lambda: V.verify(PAPER, n_samples="many"), "n_samples"),  # not a number: the named error, not int()'s
    (lambda: V.verify(PAPER, n_samples=None), "n_samples"),
    (lambda: V.verify(PAPER, n_samples=2.5), "n_samples"),
    (lambda: V.OperatingRegion(vr_max=-1.0), "region.vr_max"),
    (lambda: V.spectral_radius(PAPER, float("nan"), [1.0]), "rate_hz"),
    (lambda: V.linearised_step_function(substeps=2.5), "substeps"),
])
def test_library_errors_name_the_python_argument(call, word):
    with pytest.raises(ValueError) as err:
        call()
    assert str(err.value).startswith(f"{word}: expected") and "--" not in str(err.value)


# ---------------------------------------------------------------- at the control rate

def _analytic_block(module, v_r, T):
    a = v_r * T
    M = np.array([[1 - a**2 * module.K_y / 2, a - a**2 * module.K_th / 2], [-a * module.K_y, 1 - a * module.K_th]])
    return 1 - module.K_x * T, M


@pytest.mark.parametrize("v_r", [0.5, 2.0, 4.9, 7.0])
def test_linearised_map_equals_analytic_straight_line_matrix(v_r):
    A = V.discrete_transition_matrices(PAPER, 10.0, [v_r], 0.0)[0]
    ex, M = _analytic_block(PAPER, v_r, 0.1)
    expected = np.zeros((3, 3))
    expected[0, 0], expected[1:, 1:] = ex, M
    assert np.allclose(A, expected, atol=1e-12)


@pytest.mark.parametrize("gains, rate", [
    (ModuleGains(), 10.0),  # paper: det < 1 limits, 5 m/s
    (ModuleGains(), 20.0),
    (ModuleGains(K_x=1.0, K_y=1.0, K_th=3.0), 10.0),  # trace condition 2/K_th limits
    (ModuleGains(K_x=0.3, K_y=8.0, K_th=0.5), 5.0),
])
def test_discrete_boundary_agrees_with_analytic_condition(gains, rate):
    analytic = V.analytic_straight_line_condition(gains, rate)
    T = 1 / rate
    assert analytic["vr_bound_mps"] == pytest.approx(min(2 * gains.K_th / gains.K_y, 2 / gains.K_th) / T)
    tool = V.max_stable_reference_speed(gains, rate, [0.0])
    assert not tool["is_lower_bound"]
    assert tool["max_stable_vr_mps"] == pytest.approx(analytic["vr_bound_mps"], rel=1e-6)
    grid = np.linspace(0.05, 2 * analytic["vr_bound_mps"], 60)
    assert np.allclose(V.spectral_radius(gains, rate, grid), V.analytic_spectral_radius_straight(gains, rate, grid),
                       atol=1e-10)


def test_e_x_channel_condition_kx_t_below_2():
    fast = ModuleGains(K_x=25.0)  # K_x T = 2.5 at 10 Hz
    assert not V.analytic_straight_line_condition(fast, 10.0)["e_x_stable"]
    assert V.max_stable_reference_speed(fast, 10.0, [0.0])["max_stable_vr_mps"] == 0.0


def test_sampled_step_agrees_with_independent_simulation_of_poses():
    """One period with V = V_c(e) held: integrate robot and reference (scipy) and apply eq (17)."""
    q0, qr0 = np.array([0.2, -0.1, 0.3]), np.array([1.0, 0.4, -0.2])
    V_r = np.array([2.0, 0.6])
    q, qr = ca.SX.sym("q", 3), ca.SX.sym("qr", 3)
    pe = ca.Function("pe", [q, qr], [pose_error(q, qr)])
    e0 = np.array(pe(q0, qr0)).ravel()
    V_c = np.array(ca.Function("vc", [q, qr], [kinematic_law(pose_error(q, qr), V_r, *PAPER.kinematic)])(q0, qr0)).ravel()
    uni = lambda x, v: [v[0] * np.cos(x[2]), v[0] * np.sin(x[2]), v[1]]
    sol = solve_ivp(lambda t, x: uni(x[:3], V_c) + uni(x[3:], V_r), [0, 0.1], np.concatenate([q0, qr0]),
                    rtol=1e-12, atol=1e-13)
    expected = np.array(pe(sol.y[:3, -1], sol.y[3:, -1])).ravel()
    step = V.sampled_step_function()
    got = np.array(step(e0, V_r, PAPER.kinematic, 0.1, [0, 0])).ravel()
    assert np.allclose(got, expected, atol=1e-9)


def test_stable_at_speeds_fig10_and_fig9_like():
    fig10 = V.stable_at_speeds(None, 10.0, [0.8, 1.0, 1.2, 2.2], [0.05, 0.0, -0.05, 0.02])
    assert fig10["all_stable"] and fig10["max_spectral_radius"] < 1
    fig9 = V.stable_at_speeds(None, 10.0, [0.0, 4.0, 5.0, 6.5], [0.0, 0.0, 0.0, 0.3])
    assert fig9["stable"] == [False, True, False, False]  # 0: marginal, 5: at the boundary
    assert not fig9["all_stable"] and fig9["first_unstable_vr_mps"] == 5.0
    assert fig9["analytic_straight_bound_mps"] == pytest.approx(5.0)


def test_w1_grows_per_step_on_the_e_y_axis_as_predicted():
    """Diagnostic: on e = (0, e_y, 0) W1 grows by about (v_r T)^4 K_y^2 / 4 per step (small e_y)."""
    step = V.sampled_step_function()
    for v_r in (1.0, 3.0):
        e_y = 1e-4
        e1 = np.array(step([0, e_y, 0], [v_r, 0], PAPER.kinematic, 0.1, [0, 0])).ravel()
        W0 = e_y**2 / 2
        W1 = (e1[0] ** 2 + e1[1] ** 2) / 2 + (1 - np.cos(e1[2])) / PAPER.K_y
        assert (W1 - W0) / W0 == pytest.approx((v_r * 0.1) ** 4 * PAPER.K_y**2 / 4, rel=1e-3)


def test_trajectories_small_errors_converge_large_ones_fail_at_high_speed():
    small = V.discrete_trajectory_check(PAPER, V.OperatingRegion(vr_max=4.0, e_xy_max=0.3), 10.0, n_starts=200,
                                        duration_s=40.0)
    assert small["fraction_failing"] == 0
    large = V.discrete_trajectory_check(PAPER, V.OperatingRegion(vr_min=3.9, vr_max=4.0, e_xy_max=2.0), 10.0,
                                        n_starts=200, duration_s=40.0)
    assert large["fraction_failing"] > 0.1


# ---------------------------------------------------------------- sliding mode

def test_smc_nominal_reaching_and_tolerated_mismatch():
    r = V.smc_check(GainSet(), V.OperatingRegion(), "model", n_samples=50_000)
    assert r["nominal_max_s_sdot"] < 0
    assert all(v is None or v < 0 for v in r["nominal_max_channel_outside_layer"])
    assert r["max_mismatch_per_channel"] == pytest.approx([2.1, 2.1], rel=1e-9)  # |d_i| < gamma
    assert r["sampled_mismatch_ok"] and min(r["over_bound_violation_fraction"]) > 0


def test_swapped_tracks_mapping_violates_reaching():
    r = V.smc_check(GainSet(), V.OperatingRegion(), "swapped_tracks", n_samples=20_000)
    assert r["nominal_max_channel_outside_layer"][1] > 0  # s_omega sdot_omega > 0: the turn channel diverges
    assert r["nominal_max_s_sdot"] > 0
    res = V.verify(PAPER, region=SMALL_REGION, mapping="swapped_tracks", n_samples=10_000, n_starts=2,
                   trajectories=False)
    assert {"smc_reaching", "smc_l2dot"} <= {v.check for v in res.violations}


# ---------------------------------------------------------------- whole run, JSON, figure, exit codes

REQUIRED_KEYS = {"continuous_max_w1dot", "closed_form_max_abs_dev", "semidefinite", "discrete_rate_hz",
                 "discrete_max_stable_vr_mps", "smc_max_mismatch", "violations"}


@pytest.mark.slow
def test_cli_ok_region_exit_0_with_json_and_figure(tmp_path, monkeypatch, capsys):
    out = tmp_path / "v.json"
    rc = _cli(["verify", "--vr-max", "4", "--e-max", "0.3", "--omega-max", "0.5", "--samples", "20000",
               "--starts", "4", "--json", str(out)], monkeypatch)
    text = capsys.readouterr().out
    assert rc == 0, text
    data = json.loads(out.read_text())
    assert REQUIRED_KEYS <= set(data)
    assert data["violations"] == [] and data["semidefinite"] is True
    assert data["discrete_rate_hz"] == 10.0
    assert data["discrete_analytic_straight_vr_bound_mps"] == pytest.approx(5.0)
    assert (tmp_path / "v.png").stat().st_size > 10_000
    assert "no violations" in text


@pytest.mark.slow
def test_cli_paper_speed_at_10hz_exit_1(tmp_path, monkeypatch, capsys):
    rc = _cli(["verify", "--vr-max", "6", "--e-max", "0.3", "--samples", "20000", "--starts", "4",
               "--json", str(tmp_path / "v.json"), "--no-figure"], monkeypatch)
    assert rc == 1
    data = json.loads((tmp_path / "v.json").read_text())
    assert any(v["check"] == "discrete_stability" for v in data["violations"])
    assert data["discrete_max_stable_vr_mps"] < 5.0
    assert not (tmp_path / "v.png").exists()


@pytest.mark.slow
def test_full_default_verify_run_is_fast():
    r = V.verify(None)
    assert r.continuous["n_samples"] == 10**6
    assert r.timings_s["continuous_samples"] < 3.0
    assert r.timings_s["total"] < 30.0


def test_report_section_answers_for_logged_speeds():
    from types import SimpleNamespace

    from vrs_symbolic.report.verification import report_section

    def fake(vr, wr):
        K = len(vr)
        V_r = np.stack([np.column_stack([vr, wr])] * 3, axis=1)  # (K, 3 modules, 2)
        return SimpleNamespace(modules=SimpleNamespace(logs={"V_r": V_r}, k_end=K),
                               scenario=SimpleNamespace(control_rate_hz=10.0), gains=GainSet(), diverged=False)

    results = {"fig9": (fake(np.linspace(0, 7, 50), np.full(50, 0.3)), {}),
               "fig10": (fake(np.linspace(0, 1.2, 50), np.full(50, 0.05)), {})}
    text = report_section(results, None, n_samples=5_000, n_starts=2, trajectories=False)
    assert "Fig. 9 at 10 Hz: **no**" in text and "Fig. 10 at 10 Hz: **yes**" in text
    assert "semi**-definite" in text


# ---------------------------------------------------------------- one job per module

# the child interpreter imports the same vrs_symbolic as this test (not another checkout's)
_ENV = checkout_env()

VERIFY_MODULES = ["evaluator", "inputs", "sampled_map", "continuous", "discrete", "sliding_mode", "checks",
                  "results", "summary", "figure"]


@pytest.mark.parametrize("name", VERIFY_MODULES)
def test_each_module_imports_alone_and_only_the_figure_loads_matplotlib(name):
    code = (f"import sys, vrs_symbolic.verify.{name}; "
            "print(sorted(m for m in sys.modules if m == 'matplotlib' or m.startswith('matplotlib.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=_ENV).stdout
    assert (out.strip() != "[]") == (name == "figure"), out


def test_package_keeps_every_name_and_loads_the_figure_on_demand():
    code = ("import sys, vrs_symbolic.verify as V; assert 'matplotlib' not in sys.modules; "
            "missing = [n for n in V.__all__ if n != 'write_region_figure' and not hasattr(V, n)]; "
            "assert not missing, missing; "
            "from vrs_symbolic.verify import write_region_figure; assert 'matplotlib' in sys.modules; "
            "assert write_region_figure.__module__ == 'vrs_symbolic.verify.figure'")
    subprocess.run([sys.executable, "-c", code], check=True, env=_ENV)
