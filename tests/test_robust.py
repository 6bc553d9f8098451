"""The robust torque layer (issue 20): gain file, the switches off, the adaptation law.

References are independent of the code under test: the plant ODE integrated over a short step
and the Lyapunov function differenced along it; the declared projection bounds; the plant's own
resistance factor (a closed form of the constant-resistance run).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vrs_symbolic.params import GainSet, ModelParams, ModuleGains, ParamError, RobustGains, RobustOptions, load_gains
from vrs_symbolic.symbolic.controller import module_step_function
from vrs_symbolic.symbolic.controllers import IndividualPidController, LawOptions, PaperController
from vrs_symbolic.symbolic.layouts import ASMC_STATE, asmc_state_layout
from vrs_symbolic.symbolic.module import module_ode_function, zoh_integrator_function
from vrs_symbolic.symbolic.smc import resistance_adaptation

MODEL = ModelParams()
PAPER = ModuleGains()
T = 0.1
ESTIMATE = RobustOptions(per_channel=True, estimate_resistance=True)


def _random_inputs(rng, n_state):
    return [rng.uniform(-1, 1, 3), rng.uniform(-1.5, 1.5, 2), rng.uniform(-1, 1, 3), rng.uniform(-1.5, 1.5, 2),
            rng.uniform(-0.5, 0.5, n_state)]


def _plant_with_factors(theta_roll, theta_turn, mp=MODEL):
    """The nominal model whose rolling and turning resistance are theta_roll, theta_turn times the nominal."""
    return dataclasses.replace(mp, mu_roll=mp.mu_roll * theta_roll, c_v=mp.c_v * theta_roll,
                               mu_turn=mp.mu_turn * theta_turn, c_w=mp.c_w * theta_turn)


# ---- gain file and the switches off ----------------------------------------------------------

def test_paper_gain_set_has_no_robust_table_and_spelled_defaults_keep_the_digest():
    gs = load_gains("paper")
    assert "robust" not in gs.to_dict() and not gs.robust_options.any
    spelled = {**gs.to_dict(), "robust": {**RobustOptions().to_dict(), **RobustGains().to_dict()}}
    assert GainSet.from_dict(spelled, source="spelled").digest() == gs.digest()
    switched = {**gs.to_dict(), "robust": {"per_channel": True}}
    assert GainSet.from_dict(switched, source="switched").digest() != gs.digest()


@pytest.mark.parametrize("table, needle", [
    ({"per_channel": 1}, "robust.per_channel"),
    ({"gamma_w": -1.0}, "gamma_w"),
    ({"resistance_min": 1.2}, "resistance_min"),
    ({"rate_turn": float("nan")}, "rate_turn"),
    ({"unknown_key": 1.0}, "unknown_key"),
])
def test_bad_robust_table_is_refused_naming_the_key(table, needle):
    with pytest.raises(ParamError, match=needle):
        GainSet.from_dict({"robust": table}, source="bad.toml")


def test_switches_off_give_the_paper_graph_and_outputs():
    today = module_step_function()
    off = PaperController(robust=RobustOptions()).step_function()
    assert off.serialize() == today.serialize()
    assert LawOptions().with_robust(RobustOptions()) == LawOptions()
    assert PaperController(robust=RobustOptions()).state == ASMC_STATE
    rng = np.random.default_rng(7)
    for _ in range(20):
        args = _random_inputs(rng, ASMC_STATE.size) + [PAPER.to_vector(), MODEL.to_vector(), T]
        for a, b in zip(today(*args), off(*args)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_per_channel_with_the_module_numbers_is_the_paper_law():
    """per_channel with gamma_v = gamma_w = gamma and the module's eps is eq (26) again."""
    today = module_step_function()
    ctl = PaperController(robust=RobustOptions(per_channel=True))
    rb = RobustGains(gamma_v=PAPER.gamma, gamma_w=PAPER.gamma, eps_v=PAPER.eps_v, eps_w=PAPER.eps_w)
    f, p = ctl.step_function(), ctl.parameter_vector(PAPER, robust=rb)
    rng = np.random.default_rng(8)
    for _ in range(20):
        args = _random_inputs(rng, ASMC_STATE.size)
        for a, b in zip(today(*args, PAPER.to_vector(), MODEL.to_vector(), T), f(*args, p, MODEL.to_vector(), T)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-12)


def test_baseline_controller_refuses_the_robust_layer():
    opts = LawOptions(controller=IndividualPidController())
    with pytest.raises(ParamError, match="robust"):
        opts.with_robust(RobustOptions(per_channel=True))


def test_state_is_extended_only_for_the_stateful_switches():
    assert asmc_state_layout(RobustOptions(per_channel=True)) == ASMC_STATE
    est = asmc_state_layout(ESTIMATE)
    assert est.entries[:ASMC_STATE.size] == ASMC_STATE.entries and est.entries[ASMC_STATE.size:] == ("theta_roll",
                                                                                                   "theta_turn")
    dob = asmc_state_layout(RobustOptions(disturbance_observer=True))
    assert dob.size == ASMC_STATE.size + 4


def test_shipped_robust_gain_sets_load():
    for name in ("paper-robust", "paper-robust-rate-aware"):
        gs = load_gains(name)
        assert gs.robust_options.any and gs.module == load_gains("paper").module
        assert {"gamma", "eps"} <= set(gs.provenance)
    assert load_gains("paper-robust-rate-aware").rate_aware_options == load_gains("paper-rate-aware").rate_aware_options


# ---- the adaptation law ----------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(theta=st.lists(st.floats(0.5, 2.0), min_size=2, max_size=2),
       s=st.lists(st.floats(-50, 50), min_size=2, max_size=2),
       V=st.lists(st.floats(-10, 10), min_size=2, max_size=2),
       D=st.floats(0.5, 1.5), rate=st.floats(1e-3, 1e4), dt=st.floats(1e-3, 1.0),
       lo=st.floats(0.1, 1.0), hi=st.floats(1.0, 5.0))
def test_projection_keeps_the_estimates_in_bounds(theta, s, V, D, rate, dt, lo, hi):
    mp = MODEL
    out = np.asarray(ca.evalf(resistance_adaptation(ca.DM(theta), ca.DM(s), D, ca.DM(V), mp, rate, dt, lo, hi))).ravel()
    assert np.all(np.isfinite(out)) and np.all(out >= lo) and np.all(out <= hi)


def _robust_step(robust=ESTIMATE, rb=None):
    ctl = PaperController(robust=robust)
    rb = rb or RobustGains(gamma_v=2.1, gamma_w=3.0, eps_v=0.2, eps_w=0.3, rate_roll=20.0, rate_turn=1.0)
    return ctl, ctl.step_function(), ctl.parameter_vector(PAPER, robust=rb), rb


@pytest.mark.parametrize("case", range(6))
def test_lyapunov_derivative_matches_a_finite_difference_along_the_plant(case):
    """Ldot = -sum_i gamma_i D_i s_i sat(s_i) (smc.py) against (L(t+h) - L(t)) / h, the plant integrated.

    L = s^T s / 2 + theta~^T Gamma^-1 theta~ / 2 with s of eq (22) rebuilt from the integrated
    velocity and integral, theta~ = theta_hat - theta (theta the plant's true factors), theta_hat
    moved at the rate the law commands. V_c held (Vc_prev = V_c: Vdot_c = 0), torques below the limit.
    """
    rng = np.random.default_rng(100 + case)
    # bounds wide enough that this one step is not projected (the projection can only lower Ldot)
    ctl, f, p, rb = _robust_step(rb=RobustGains(gamma_v=2.1, gamma_w=3.0, eps_v=0.2, eps_w=0.3, rate_roll=20.0,
                                                rate_turn=1.0, resistance_min=0.01, resistance_max=50.0))
    layout = ctl.state
    theta_true = rng.uniform(0.7, 1.8, 2)
    plant = _plant_with_factors(*theta_true)
    V = np.array([rng.uniform(0.4, 1.2), rng.uniform(0.3, 0.8)]) * rng.choice([-1, 1], 2)
    V_c = V - rng.uniform(0.05, 0.6, 2) * rng.choice([-1, 1], 2)  # a reference velocity; eq (21) gives V_c
    z = rng.uniform(-0.5, 0.5, 2)
    theta_hat = rng.uniform(0.8, 1.6, 2)
    q, q_r, V_r = np.zeros(3), np.array([0.05, -0.03, 0.04]), V_c
    cs = layout.zeros()
    cs[layout.slice("z")] = z
    cs[layout.slice("theta")] = theta_hat
    cs[layout.index("started")] = 1.0
    # one pass to learn the V_c of eq (21) at this pose, then hold it (Vdot_c = 0)
    V_c = np.asarray(f(q, V, q_r, V_r, cs, p, MODEL.to_vector(), T)[2]).ravel()
    cs[layout.slice("Vc_prev")] = V_c
    tau, cs_next, _, _, s, tau_cmd = (np.asarray(o).ravel() for o in f(q, V, q_r, V_r, cs, p, MODEL.to_vector(), T))
    assert np.all(np.abs(tau_cmd) < MODEL.tau_max)
    theta_rate = (cs_next[layout.slice("theta")] - theta_hat) / T
    assert np.all((cs_next[layout.slice("theta")] > rb.resistance_min) & (cs_next[layout.slice("theta")] < rb.resistance_max))
    gamma, eps = np.array([rb.gamma_v, rb.gamma_w]), np.array([rb.eps_v, rb.eps_w])
    e_c = V - V_c
    D = 1 + PAPER.k_s1 * np.sign(e_c) * z
    sat = np.clip(s / eps, -1, 1)
    ldot_formula = -np.sum(gamma * D * s * sat)

    rate = np.array([rb.rate_roll, rb.rate_turn])
    step = zoh_integrator_function(module_ode_function(), 50, "plant")

    def lyapunov(h):
        x = np.asarray(step(np.concatenate([q, V]), tau, plant.to_vector(), h)).ravel()
        V_h = x[3:]
        # the integral of e_c over [0, h] by the trapezoid rule (e_c varies linearly to first order)
        z_h = z + h * ((V - V_c) + (V_h - V_c)) / 2
        e_h = V_h - V_c
        s_h = e_h + (PAPER.k_s0 + PAPER.k_s1 * np.abs(e_h)) * z_h
        err = theta_hat + h * theta_rate - theta_true
        return s_h @ s_h / 2 + err @ (err / rate) / 2

    h = 1e-5
    fd = (lyapunov(h) - lyapunov(0.0)) / h
    np.testing.assert_allclose(fd, ldot_formula, rtol=2e-3, atol=2e-4)
    assert ldot_formula <= 0


def test_estimates_converge_to_the_plants_resistance_factor():
    """A module on a circle at constant speed and yaw rate, the plant's resistance 1.35 x nominal
    (mass and inertia 20 % heavy as well): theta_hat -> 1.35 in both channels."""
    ctl, f, p, rb = _robust_step(rb=RobustGains(gamma_v=2.1, gamma_w=3.0, eps_v=0.2, eps_w=0.3,
                                                rate_roll=100.0, rate_turn=1.0))
    layout = ctl.state
    factor = 1.35
    plant = MODEL.scaled(mass=1.2, inertia=1.2, friction=factor)
    step = zoh_integrator_function(module_ode_function(), 20, "plant")
    v_r, w_r = 1.0, 0.4
    x = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    cs = layout.zeros()
    for k in range(600):  # 60 s at 10 Hz
        t = k * T
        th = w_r * t
        q_r = np.array([np.sin(th) / w_r, (1 - np.cos(th)) / w_r, th])  # exact circle, starts at the origin
        out = f(x[:3], x[3:], q_r, [v_r, w_r], cs, p, MODEL.to_vector(), T)
        tau, cs = np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()
        x = np.asarray(step(x, tau, plant.to_vector(), T)).ravel()
    theta = cs[layout.slice("theta")]
    np.testing.assert_allclose(theta, [factor, factor], atol=0.03)


# ---- verify and C export ---------------------------------------------------------------------

def test_verify_check_finds_ldot_nonpositive_and_flags_a_wrong_adaptation_sign(monkeypatch):
    from vrs_symbolic.symbolic import derivations, smc
    from vrs_symbolic.verify import sliding_mode
    from vrs_symbolic.verify.inputs import OperatingRegion

    gs = load_gains("paper-robust").with_robust(ESTIMATE)
    region = OperatingRegion(vr_max=5.0)
    good = sliding_mode.robust_adaptation_check(gs, region, n_samples=20_000)
    assert good["max_l_dot"] <= 0 and good["max_l_dot_outside_layer"] < 0
    # the adaptation law with the opposite sign leaves theta~ terms in Ldot: the check must see them
    # (the closed form no longer matches and Ldot turns positive somewhere)
    right = smc.resistance_adaptation_rate
    monkeypatch.setattr(derivations, "resistance_adaptation_rate", lambda *a: -right(*a))
    sliding_mode._robust_l_dot_function.cache_clear()
    try:
        bad = sliding_mode.robust_adaptation_check(gs, region, n_samples=20_000)
    finally:
        monkeypatch.undo()
        sliding_mode._robust_l_dot_function.cache_clear()
    assert bad["max_l_dot"] > 0 and bad["closed_form_max_abs_dev"] > 1e-3


def test_exported_module_step_is_the_simulators_function():
    from vrs_symbolic.codegen.bundle import module_gain_vector, BundleConfig
    from vrs_symbolic.codegen.functions import ExportOptions, exported_functions, graph_digest, parameter_layouts
    from vrs_symbolic.sim import law_options
    from vrs_symbolic.scenarios import load_scenario

    for name in ("paper-robust", "paper-robust-rate-aware"):
        gs = load_gains(name)
        options = ExportOptions.for_gain_set(gs)
        assert options.robust == gs.robust_options
        assert ExportOptions.from_description(options.describe()) == options
        exported = {f.key: f.function for f in exported_functions(options)}["module_step"]
        simulated = law_options(load_scenario("exp2"), gs).controller_function()
        assert graph_digest(exported) == graph_digest(simulated)
        layouts = parameter_layouts(options)
        assert layouts["CTRL_STATE"] == options.controller.state.entries
        assert len(module_gain_vector(BundleConfig(options=options, gains=gs))) == exported.size1_in(5)


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "float"])
def test_c_export_with_the_robust_table_passes_its_check(tmp_path, precision):
    import shutil

    from vrs_symbolic.codegen.bundle import BundleConfig, generate_bundle
    from vrs_symbolic.codegen.check import run_check
    from vrs_symbolic.codegen.functions import ExportOptions

    if shutil.which("cc") is None or shutil.which("make") is None:
        pytest.skip("no host C compiler (cc) and make on PATH")
    gs = load_gains("paper-robust")
    bundle = generate_bundle(tmp_path / "c", BundleConfig(precision=precision, options=ExportOptions.for_gain_set(gs),
                                                          gains=gs))
    report = run_check(bundle, samples=2000, cross=False)
    assert report.passed, "\n".join(report.lines())
    assert report.step("parity-host").status == "ok"
    m4 = report.step("m4")
    if precision == "float" and m4.status != "skipped":  # the Cortex-M4F budgets (skip without arm-none-eabi-gcc)
        assert m4.status == "ok", m4.summary


def test_observer_converges_to_the_plants_resistance_mismatch():
    """Same circle, resistance 1.35 x nominal, exact mass and inertia: in steady state the observed
    mismatch is the missing deceleration -(1.35 - 1) fbar(V) / (m, I) of eq (16) (closed form)."""
    ctl = PaperController(robust=RobustOptions(per_channel=True, disturbance_observer=True))
    rb = RobustGains(gamma_v=2.1, gamma_w=3.0, eps_v=0.2, eps_w=0.3, observer_bandwidth_hz=1.0)
    f, p, layout = ctl.step_function(), ctl.parameter_vector(PAPER, robust=rb), ctl.state
    factor = 1.35
    plant = MODEL.scaled(friction=factor)
    step = zoh_integrator_function(module_ode_function(), 20, "plant")
    v_r, w_r = 1.0, 0.4
    x, cs = np.zeros(5), layout.zeros()
    for k in range(400):
        th = w_r * k * T
        q_r = np.array([np.sin(th) / w_r, (1 - np.cos(th)) / w_r, th])
        out = f(x[:3], x[3:], q_r, [v_r, w_r], cs, p, MODEL.to_vector(), T)
        tau, cs = np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()
        x = np.asarray(step(x, tau, plant.to_vector(), T)).ravel()
    v, w = x[3:]
    m = MODEL
    rolling = m.mu_roll * m.m * m.g * np.tanh(v / m.v_smooth) + m.c_v * v
    turning = m.mu_turn * m.m * m.g * m.L_track / 4 * np.tanh(w / m.w_smooth) + m.c_w * w
    expected = -(factor - 1) * np.array([rolling / m.m, turning / m.I])
    np.testing.assert_allclose(cs[layout.slice("d")], expected, rtol=0.02, atol=2e-3)
    np.testing.assert_allclose([v, w], [v_r, w_r], atol=0.02)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_robust_table_with_every_switch_off_simulates_the_paper_law_bit_for_bit():
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import simulate

    paper = load_gains("paper")
    spelled = paper.with_robust(RobustOptions(), gamma_w=6.0, eps_w=0.5, rate_turn=3.0)  # numbers set, switches off
    a = simulate("exp2", gains=paper, duration_s=3.0)
    b = simulate("exp2", gains=spelled, duration_s=3.0)
    assert compute_metrics(a)["mean_pos_err_m"] == compute_metrics(b)["mean_pos_err_m"]
    np.testing.assert_array_equal(a.modules.X, b.modules.X)
    # and the layer, switched on, does change the run (the test above could not pass vacuously)
    c = simulate("exp2", gains=load_gains("paper-robust"), duration_s=3.0)
    assert not np.array_equal(a.modules.X, c.modules.X)
