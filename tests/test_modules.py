"""Module control (Sec. 3): error model, kinematic law, ASMC choices, the mapped simulator."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vrs_symbolic.params import ModelParams, ModuleGains
from vrs_symbolic.symbolic import backstepping as bs
from vrs_symbolic.symbolic import smc
from vrs_symbolic.symbolic.module import module_ode_function, velocity_dynamics, zoh_integrator_function
from vrs_symbolic.symbolic._util import unpack

G = ModuleGains()
M = ModelParams()


def _e_fun():
    q, qr = ca.SX.sym("q", 3), ca.SX.sym("qr", 3)
    return ca.Function("e", [q, qr], [bs.pose_error(q, qr, wrap=False)])


def _edot_closed():
    e, V, Vr = ca.SX.sym("e", 3), ca.SX.sym("V", 2), ca.SX.sym("Vr", 2)
    return ca.Function("edot", [e, V, Vr], [bs.error_model_closed_form(e, V, Vr)])


def test_error_transform_and_error_model_against_finite_differences():
    """Eq (17) along simulated robot and reference trajectories; eq (18) vs central differences."""
    V = lambda t: np.array([1.0 + 0.3 * math.sin(t), 0.4 * math.cos(0.7 * t)])
    Vr = lambda t: np.array([1.5 + 0.2 * math.cos(t), -0.3 + 0.1 * t])

    def rhs(t, z):
        q, qr = z[:3], z[3:]
        v, w = V(t)
        vr, wr = Vr(t)
        return [v * math.cos(q[2]), v * math.sin(q[2]), w, vr * math.cos(qr[2]), vr * math.sin(qr[2]), wr]

    ts = np.linspace(0.5, 4.5, 9)
    sol = solve_ivp(rhs, (0, 5), [0, 0, 0.2, 1.0, -0.5, 0.9], dense_output=True, rtol=1e-12, atol=1e-12)
    e_f, edot_f = _e_fun(), _edot_closed()
    h = 1e-4
    for t in ts:
        z = sol.sol(t)
        e = np.array(e_f(z[:3], z[3:])).ravel()
        # the transform itself: rotate the world error into the robot frame by hand
        c, s = math.cos(z[2]), math.sin(z[2])
        d = z[3:] - z[:3]
        assert e == pytest.approx([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]], abs=1e-12)
        fd = (np.array(e_f(sol.sol(t + h)[:3], sol.sol(t + h)[3:])).ravel()
              - np.array(e_f(sol.sol(t - h)[:3], sol.sol(t - h)[3:])).ravel()) / (2 * h)
        assert np.array(edot_f(e, V(t), Vr(t))).ravel() == pytest.approx(fd, abs=1e-6)


def test_kinematic_law_converges_on_a_straight_line_with_ideal_velocity_tracking():
    law = bs.kinematic_law_function()
    k = G.kinematic
    vr = 1.0

    def rhs(t, z):
        q, qr = z[:3], np.array([vr * t, 0.0, 0.0])
        v, w = np.array(law(q, qr, [vr, 0.0], k)).ravel()  # V = V_c exactly
        return [v * math.cos(q[2]), v * math.sin(q[2]), w]

    sol = solve_ivp(rhs, (0, 40), [-1.0, 1.5, 0.6], rtol=1e-9, atol=1e-12, t_eval=[0, 10, 20, 40])
    errs = []
    for t, q in zip(sol.t, sol.y.T):
        errs.append(np.linalg.norm(np.array(_e_fun()(q, [vr * t, 0, 0])).ravel()))
    assert errs[-1] < 1e-4 and errs[0] > 1.0 and errs[2] < errs[1] < errs[0]


def _nominal_sdot(V, V_c, Vdot_c, z, gains, mapping, resolution="exact"):
    """s and sdot of eq (23) on the NOMINAL continuous model under the asmc_step torque."""
    dt = 0.1
    f = smc.asmc_step_function(resolution=resolution, mapping=mapping)
    Vc_prev = V_c - Vdot_c * dt
    cs = np.concatenate([z, Vc_prev, V - V_c, [1.0]])
    tau, _, s, tau_cmd = (np.array(o).ravel() for o in f(V, V_c, cs, gains.to_vector(), M.to_vector(), dt))
    Vs, taus = ca.SX.sym("V", 2), ca.SX.sym("tau", 2)
    mp = unpack(ca.DM(M.to_vector()), ModelParams)
    Vdot = np.array(ca.Function("f", [Vs, taus], [velocity_dynamics(Vs, taus, mp)])(V, tau_cmd)).ravel()
    e_c = V - V_c
    sdot = np.array(ca.DM(smc.sliding_surface_rate(ca.DM(e_c), ca.DM(Vdot - Vdot_c), ca.DM(z), gains.k_s0, gains.k_s1))).ravel()
    return s, sdot


def test_exact_resolution_of_eq25_puts_the_state_on_sdot_zero():
    """With gamma = 0, tau_eq of the 'exact' resolution makes sdot = 0 exactly on the nominal model."""
    rng = np.random.default_rng(3)
    g0 = G.replace(gamma=0.0, k_s1=0.05)
    worst_exact = worst_prev = 0.0
    for _ in range(50):
        V, V_c = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        Vdot_c, z = rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 2)
        _, sdot = _nominal_sdot(V, V_c, Vdot_c, z, g0, "model", "exact")
        worst_exact = max(worst_exact, np.max(np.abs(sdot)))
        _, sdot_p = _nominal_sdot(V, V_c, Vdot_c, z, g0, "model", "previous")
        worst_prev = max(worst_prev, np.max(np.abs(sdot_p)))
    assert worst_exact < 1e-9
    assert worst_prev > 1e-3  # the literal eq (25) with a stale edot_c does not


@pytest.mark.parametrize("mapping,ok", [("model", True), ("swapped_tracks", False)])
def test_switching_mapping_makes_s_sdot_negative_outside_boundary_layer(mapping, ok):
    rng = np.random.default_rng(7)
    worst = -np.inf
    for _ in range(400):
        V, V_c = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        Vdot_c, z = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        s, sdot = _nominal_sdot(V, V_c, Vdot_c, z, G, mapping)
        if np.all(np.abs(s) > np.array([G.eps_v, G.eps_w])):
            worst = max(worst, float(s @ sdot))
    if ok:
        assert worst < 0
    else:
        assert worst > 0  # the wrong track order feeds the yaw channel positively


def test_asmc_drives_single_module_velocity_error_into_boundary_layer_on_nominal_plant():
    f = smc.asmc_step_function()
    plant = zoh_integrator_function(module_ode_function(), 100, "plant_step")
    dt = 0.1
    x = np.zeros(5)
    cs = np.zeros(smc.CTRL_STATE_SIZE)
    V_c = np.array([1.0, 0.3])
    s_hist, e_hist = [], []
    for _ in range(150):
        tau, cs, s, _ = (np.array(o).ravel() for o in f(x[3:], V_c, cs, G.to_vector(), M.to_vector(), dt))
        x = np.array(plant(x, tau, M.to_vector(), dt)).ravel()
        s_hist.append(s)
        e_hist.append(x[3:] - V_c)
    s_hist, e_hist = np.array(s_hist), np.array(e_hist)
    assert np.all(np.abs(s_hist[-100:]) <= np.array([G.eps_v, G.eps_w]) + 1e-12)
    assert np.all(np.abs(e_hist[-1]) < 0.02)
    assert np.abs(s_hist[0]).max() > G.eps_v  # it started outside


def test_asmc_rejects_bad_options():
    with pytest.raises(ValueError, match="resolution"):
        smc.asmc_step_function(resolution="guess")
    with pytest.raises(ValueError, match="mapping"):
        smc.asmc_step_function(mapping="other")


def test_desired_module_velocity_is_the_time_derivative_of_eq2():
    """Eqs (7)-(8) against central differences of eq (2) along a VRS unicycle motion."""
    from vrs_symbolic.symbolic.frames import module_reference_function
    from vrs_symbolic.params import AdmittanceParams

    f = module_reference_function()
    v, w = 2.0, 0.4
    qF = lambda t: np.array([v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)), w * t])  # exact circle
    slot = [1.7, 2.2]
    adm = AdmittanceParams().to_vector()
    pos = lambda t: np.array(f(qF(t), [v, w], slot, [0, 0], [0, 0], adm, 0.1, 1e-3)[0]).ravel()[:2]
    for t in (0.3, 1.1, 2.9):
        q_r, V_r, _ = (np.array(o).ravel() for o in f(qF(t), [v, w], slot, [0, 0], [0, 0], adm, 0.1, 1e-3))
        h = 1e-5
        fd = (pos(t + h) - pos(t - h)) / (2 * h)
        assert V_r[0] == pytest.approx(np.linalg.norm(fd), rel=1e-8)  # eq (11)
        assert math.atan2(fd[1], fd[0]) == pytest.approx(math.atan2(math.sin(q_r[2]), math.cos(q_r[2])), abs=1e-8)  # eq (13)
        assert V_r[1] == w  # eq (12): omega_r = omega_F


def test_reference_heading_is_held_at_rest_and_heading_rate_option():
    from vrs_symbolic.symbolic.frames import module_reference_function
    from vrs_symbolic.params import AdmittanceParams

    adm = AdmittanceParams().to_vector()
    f = module_reference_function("vrs")
    q_r, V_r, r = (np.array(o).ravel() for o in f([0, 0, 0.3], [0.0, 0.0], [1.0, 0.5], [0, 0], [1.234, 0], adm, 0.1, 1e-3))
    assert V_r[0] == 0.0 and q_r[2] == 1.234 and r[0] == 1.234  # held, not atan2(0, 0)
    g = module_reference_function("heading_rate")
    q_r, V_r, _ = (np.array(o).ravel() for o in g([0, 0, 0.0], [1.0, 0.0], [0.0, 0.0], [0, 0], [0.05, 0], adm, 0.1, 1e-3))
    assert q_r[2] == pytest.approx(0.0) and V_r[1] == pytest.approx((0.0 - 0.05) / 0.1)  # d th_r / dt
    with pytest.raises(ValueError, match="omega_r_mode"):
        module_reference_function("other")
