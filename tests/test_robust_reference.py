"""The resistance estimate at the velocity command (``[robust] reference_regressor``, issue 20).

References are independent of the code under test: the plant ODE integrated over a short step
and the Lyapunov function differenced along it; the plant's own resistance factor; the
one-period map of the turning channel about omega = 0 worked out by hand from eq (16).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vrs_symbolic.params import REPO_ROOT, ModelParams, ModuleGains, ParamError, RobustGains, RobustOptions, load_gains
from vrs_symbolic.symbolic.controllers import PaperController
from vrs_symbolic.symbolic.module import module_ode_function, zoh_integrator_function

MODEL = ModelParams()
PAPER = ModuleGains()
T = 0.1
REFERENCE = RobustOptions(per_channel=True, estimate_resistance=True, reference_regressor=True)
RB = RobustGains(gamma_v=2.1, gamma_w=3.0, eps_v=0.2, eps_w=0.3, rate_roll=20.0, rate_turn=1.0,
                 resistance_min=0.01, resistance_max=50.0)


def _step(robust=REFERENCE, rb=RB):
    ctl = PaperController(robust=robust)
    return ctl, ctl.step_function(), ctl.parameter_vector(PAPER, robust=rb)


def _plant_with_factors(theta_roll, theta_turn, mp=MODEL):
    return dataclasses.replace(mp, mu_roll=mp.mu_roll * theta_roll, c_v=mp.c_v * theta_roll,
                               mu_turn=mp.mu_turn * theta_turn, c_w=mp.c_w * theta_turn)


def test_reference_regressor_needs_the_estimate_and_is_off_by_default(tmp_path):
    assert RobustOptions().reference_regressor is False
    assert load_gains("paper").robust_options.reference_regressor is False
    with pytest.raises(ParamError, match="reference_regressor"):
        RobustOptions(per_channel=True, reference_regressor=True)
    text = (REPO_ROOT / "gains" / "paper-robust.toml").read_text()
    body = "\n".join(line for line in text.splitlines() if not line.startswith("reference_regressor"))
    (tmp_path / "g.toml").write_text(body.replace("disturbance_observer = true",
                                                  "disturbance_observer = true\nreference_regressor = true"))
    assert load_gains(str(tmp_path / "g.toml")).robust_options.reference_regressor is True


def _friction_accel(V, mp):
    """Mbar^-1 fbar(V) of eq (16), typed out here (the reference of the tests below)."""
    roll = mp.mu_roll * mp.m * mp.g * np.tanh(V[0] / mp.v_smooth) + mp.c_v * V[0]
    turn = mp.mu_turn * mp.m * mp.g * mp.L_track / 4 * np.tanh(V[1] / mp.w_smooth) + mp.c_w * V[1]
    return np.array([roll / mp.m, turn / mp.I])


@pytest.mark.parametrize("case", range(6))
def test_lyapunov_derivative_per_channel_matches_a_finite_difference_along_the_plant(case):
    """Ldot_i = -D_i s_i (gamma_i sat(s_i) + theta_i (Y_i(V) - Y_i(V_c))) against the differenced
    L_i = s_i^2 / 2 + theta~_i^2 / (2 Gamma_i) along the integrated plant (V_c held)."""
    rng = np.random.default_rng(200 + case)
    ctl, f, p = _step()
    layout = ctl.state
    theta_true = rng.uniform(0.7, 1.8, 2)
    plant = _plant_with_factors(*theta_true)
    V = np.array([rng.uniform(0.4, 1.2), rng.uniform(-0.1, 0.6)]) * rng.choice([-1, 1], 2)
    q, q_r = np.zeros(3), np.array([0.05, -0.03, 0.04])
    V_r = V - rng.uniform(0.02, 0.4, 2) * rng.choice([-1, 1], 2)
    z = rng.uniform(-0.5, 0.5, 2)
    theta_hat = rng.uniform(0.8, 1.6, 2)
    cs = layout.zeros()
    cs[layout.slice("z")] = z
    cs[layout.slice("theta")] = theta_hat
    cs[layout.index("started")] = 1.0
    V_c = np.asarray(f(q, V, q_r, V_r, cs, p, MODEL.to_vector(), T)[2]).ravel()
    cs[layout.slice("Vc_prev")] = V_c
    tau, cs_next, _, _, s, tau_cmd = (np.asarray(o).ravel() for o in f(q, V, q_r, V_r, cs, p, MODEL.to_vector(), T))
    assert np.all(np.abs(tau_cmd) < MODEL.tau_max)
    theta_rate = (cs_next[layout.slice("theta")] - theta_hat) / T
    gamma, eps = np.array([RB.gamma_v, RB.gamma_w]), np.array([RB.eps_v, RB.eps_w])
    e_c = V - V_c
    D = 1 + PAPER.k_s1 * np.sign(e_c) * z
    formula = -D * s * (gamma * np.clip(s / eps, -1, 1) + theta_true * (_friction_accel(V, MODEL)
                                                                       - _friction_accel(V_c, MODEL)))
    rate = np.array([RB.rate_roll, RB.rate_turn])
    step = zoh_integrator_function(module_ode_function(), 50, "plant")

    def lyapunov(h):
        V_h = np.asarray(step(np.concatenate([q, V]), tau, plant.to_vector(), h)).ravel()[3:]
        z_h = z + h * ((V - V_c) + (V_h - V_c)) / 2
        e_h = V_h - V_c
        s_h = e_h + (PAPER.k_s0 + PAPER.k_s1 * np.abs(e_h)) * z_h
        err = theta_hat + h * theta_rate - theta_true
        return s_h * s_h / 2 + err * err / rate / 2

    h = 1e-6
    fd = (lyapunov(h) - lyapunov(0.0)) / h
    np.testing.assert_allclose(fd, formula, rtol=3e-3, atol=3e-4)


def test_estimate_at_the_command_converges_to_the_plants_resistance_factor():
    """A module on a circle at constant speed and yaw rate, the plant's resistance 1.35 x nominal
    (mass and inertia 20 % heavy): theta_hat -> 1.35 in both channels with the reference regressor."""
    ctl, f, p = _step(rb=RobustGains(gamma_v=2.1, gamma_w=3.0, eps_v=0.2, eps_w=0.3, rate_roll=100.0, rate_turn=1.0))
    layout = ctl.state
    plant = MODEL.scaled(mass=1.2, inertia=1.2, friction=1.35)
    step = zoh_integrator_function(module_ode_function(), 20, "plant")
    v_r, w_r = 1.0, 0.4
    x = np.zeros(5)
    cs = layout.zeros()
    for k in range(600):
        th = w_r * k * T
        q_r = np.array([np.sin(th) / w_r, (1 - np.cos(th)) / w_r, th])
        out = f(x[:3], x[3:], q_r, [v_r, w_r], cs, p, MODEL.to_vector(), T)
        tau, cs = np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()
        x = np.asarray(step(x, tau, plant.to_vector(), T)).ravel()
    np.testing.assert_allclose(cs[layout.slice("theta")], [1.35, 1.35], atol=0.03)


def test_measured_compensation_at_the_true_factor_cancels_the_friction_damping_about_zero():
    """The mechanism of issue 20's held-out cost, from eq (16) by hand: in the steep zone
    |omega| << w_smooth the plant's turning friction is a stiff linear term (time constant
    I_p w_smooth / M_p ~ 10 ms << T), so over a period omega settles where the held torque equals
    the friction: M_p omega_{k+1} / w_s = tau_w. A compensation theta M omega_k / w_s at the
    measured omega_k makes omega_{k+1} = (theta M / M_p) omega_k + ...: a contraction 1 / 1.2 for
    the paper's theta = 1, none (factor 1) at the true factor (at the command it does not depend on
    omega_k at all). Checked on the integrated plant with a held torque."""
    plant = MODEL.scaled(mass=1.2, inertia=1.2, friction=1.2)
    step = zoh_integrator_function(module_ode_function(), 200, "plant")
    M = MODEL.mu_turn * MODEL.m * MODEL.g * MODEL.L_track / 4
    M_p = plant.mu_turn * plant.m * plant.g * plant.L_track / 4
    b = MODEL.b / MODEL.r  # torque difference -> yaw moment: M_z = (tau_r - tau_l) b / r
    w0 = 0.004  # rad/s, deep in the steep zone (w_smooth = 0.05)
    for theta, expected in ((1.0, M / M_p), (M_p / M, 1.0)):
        moment = theta * M * np.tanh(w0 / MODEL.w_smooth)
        tau = np.array([-moment / (2 * b), moment / (2 * b)])
        x = np.asarray(step(np.array([0, 0, 0, 0, w0]), tau, plant.to_vector(), T)).ravel()
        assert x[4] / w0 == pytest.approx(expected, rel=0.03)


def test_verify_check_is_per_channel_and_flags_a_wrong_adaptation_sign(monkeypatch):
    from vrs_symbolic.symbolic import derivations, smc
    from vrs_symbolic.verify import sliding_mode
    from vrs_symbolic.verify.inputs import OperatingRegion

    gs = load_gains("paper-robust").with_robust(REFERENCE)
    region = OperatingRegion(vr_max=5.0)
    good = sliding_mode.robust_adaptation_check(gs, region, n_samples=20_000)
    assert good["reference"] and good["max_l_dot_outside_layer"] < 0 and good["closed_form_max_abs_dev"] < 1e-9
    right = smc.resistance_adaptation_rate
    monkeypatch.setattr(derivations, "resistance_adaptation_rate", lambda *a: -right(*a))
    sliding_mode._robust_l_dot_function.cache_clear()
    try:
        bad = sliding_mode.robust_adaptation_check(gs, region, n_samples=20_000)
    finally:
        monkeypatch.undo()
        sliding_mode._robust_l_dot_function.cache_clear()
    assert bad["max_l_dot_outside_layer"] > 0 and bad["closed_form_max_abs_dev"] > 1e-3
