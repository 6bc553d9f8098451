"""Derivations: agreement with finite differences of simulated trajectories, closed forms, and
the committed ``derivations/`` folder."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from vrs_symbolic import derive
from vrs_symbolic.derive import checks as derive_checks
from vrs_symbolic.cli import main
from vrs_symbolic.params import REPO_ROOT, ModelParams, ModuleGains
from vrs_symbolic.symbolic.backstepping import error_model_closed_form, kinematic_law, pose_error

GAINS = ModuleGains()


def _pose_error_np():
    q, q_r = ca.SX.sym("q", 3), ca.SX.sym("q_r", 3)
    return ca.Function("pe", [q, q_r], [pose_error(q, q_r)])


# robot and reference velocity profiles (smooth, time varying)
def robot_V(t):
    return np.array([1.0 + 0.5 * np.sin(t), 0.3 * np.cos(2 * t)])


def reference_V(t):
    return np.array([1.5 + 0.3 * np.cos(0.7 * t), 0.2 * np.sin(1.3 * t) - 0.1])


def _unicycle(q, V):
    return np.array([V[0] * np.cos(q[2]), V[0] * np.sin(q[2]), V[1]])


def test_derived_error_model_equals_eq18_symbolically_at_q0():
    e, V, V_r = ca.SX.sym("e", 3), ca.SX.sym("V", 2), ca.SX.sym("V_r", 2)
    diff = derive.derived_error_model(e, V, V_r) - error_model_closed_form(e, V, V_r)
    f = ca.Function("d", [e, V, V_r], [diff])
    rng = np.random.default_rng(1)
    for _ in range(200):
        assert np.max(np.abs(np.array(f(rng.normal(size=3), rng.normal(size=2), rng.normal(size=2))))) < 1e-14


def test_error_model_agrees_with_finite_differences_of_simulated_poses():
    """Integrate robot and reference kinematics (scipy), difference eq (17), compare with derived eq (18)."""

    def rhs(t, x):
        return np.concatenate([_unicycle(x[:3], robot_V(t)), _unicycle(x[3:], reference_V(t))])

    sol = solve_ivp(rhs, [0, 10], [0.3, -0.5, 0.4, 1.0, 1.2, -0.3], method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    pe = _pose_error_np()
    model = derive.error_model_function()
    h = 1e-4
    for t in np.linspace(0.5, 9.5, 25):
        e_plus = np.array(pe(sol.sol(t + h)[:3], sol.sol(t + h)[3:])).ravel()
        e_minus = np.array(pe(sol.sol(t - h)[:3], sol.sol(t - h)[3:])).ravel()
        fd = (e_plus - e_minus) / (2 * h)
        fd[2] = math.remainder(e_plus[2] - e_minus[2], 2 * math.pi) / (2 * h)
        e = np.array(pe(sol.sol(t)[:3], sol.sol(t)[3:])).ravel()
        derived = np.array(model(e, robot_V(t), reference_V(t))).ravel()
        assert np.allclose(derived, fd, atol=1e-6), (t, derived, fd)


def test_w1_dot_agrees_with_finite_differences_of_closed_loop():
    """Closed loop in poses with V = V_c (eq (21)) computed from the poses; W1(t) differenced."""
    q, q_r, V_r = ca.SX.sym("q", 3), ca.SX.sym("q_r", 3), ca.SX.sym("V_r", 2)
    V_c = ca.Function("Vc", [q, q_r, V_r], [kinematic_law(pose_error(q, q_r), V_r, GAINS.K_x, GAINS.K_y, GAINS.K_th)])

    def rhs(t, x):
        V = np.array(V_c(x[:3], x[3:], reference_V(t))).ravel()
        return np.concatenate([_unicycle(x[:3], V), _unicycle(x[3:], reference_V(t))])

    sol = solve_ivp(rhs, [0, 8], [0.0, 0.0, 0.0, 1.0, -1.5, 0.8], method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    pe = _pose_error_np()
    w1_dot = derive.w1_dot_function()

    def W1(t):
        e = np.array(pe(sol.sol(t)[:3], sol.sol(t)[3:])).ravel()
        return (e[0] ** 2 + e[1] ** 2) / 2 + (1 - np.cos(e[2])) / GAINS.K_y, e

    h = 1e-4
    for t in np.linspace(0.2, 7.8, 20):
        fd = (W1(t + h)[0] - W1(t - h)[0]) / (2 * h)
        e = W1(t)[1]
        derived, eq20 = (float(v) for v in w1_dot(e, reference_V(t), GAINS.kinematic))
        assert abs(derived - fd) < 1e-6
        assert abs(derived - eq20) < 1e-12
        assert derived <= 1e-12


def test_s_dot_agrees_with_finite_differences():
    ins, s_dot, _ = derive.derived_sliding_surface_rate()
    f = ca.Function("sdot", ins, [s_dot])
    e_c = lambda t: np.array([0.3 * np.sin(t) + 0.1, -0.2 * np.cos(1.3 * t)])
    e_c_dot = lambda t: np.array([0.3 * np.cos(t), 0.26 * np.sin(1.3 * t)])
    z = lambda t: np.array([0.3 * (1 - np.cos(t)) + 0.1 * t + 2.0, -0.2 / 1.3 * np.sin(1.3 * t) - 1.0])
    g = GAINS.replace(k_s1=0.2)  # larger k_s1 so the sgn term matters
    s_fun = lambda t: e_c(t) + (g.k_s0 + g.k_s1 * np.abs(e_c(t))) * z(t)  # eq (22), independent numpy reference
    h = 1e-5
    for t in np.linspace(0.3, 6.0, 30):
        if np.any(np.abs(e_c(t)) < 1e-3):
            continue
        fd = (s_fun(t + h) - s_fun(t - h)) / (2 * h)
        derived = np.array(f(e_c(t), e_c_dot(t), z(t), g.to_vector())).ravel()
        assert np.allclose(derived, fd, atol=1e-7)


def _nominal_rollout(tau_fn, t_end=1.0):
    """Integrate the nominal module velocity (eq (16)) and z with the torque tau_fn(t, V, z)."""
    from vrs_symbolic.symbolic.module import velocity_dynamics
    from vrs_symbolic.symbolic._util import unpack

    V, tau = ca.SX.sym("V", 2), ca.SX.sym("tau", 2)
    mp = ModelParams()
    vdyn = ca.Function("vd", [V, tau], [velocity_dynamics(V, tau, unpack(ca.DM(mp.to_vector()), ModelParams))])
    V_c = lambda t: np.array([1.0 + 0.5 * np.sin(t), 0.4 * np.cos(0.8 * t)])

    def rhs(t, x):
        Vt, z = x[:2], x[2:]
        return np.concatenate([np.array(vdyn(Vt, tau_fn(t, Vt, z, V_c))).ravel(), Vt - V_c(t)])

    return solve_ivp(rhs, [0, t_end], [1.3, -0.2, 0.5, -0.3], method="DOP853", rtol=1e-11, atol=1e-12,
                     dense_output=True), V_c


def test_tau_eq_keeps_s_constant_on_the_nominal_model():
    ins, tau_eq, _ = derive.derived_equivalent_torque()
    f = ca.Function("tau_eq", ins, [tau_eq])
    g, mp = GAINS.to_vector(), ModelParams().to_vector()
    Vdot_c = lambda t: np.array([0.5 * np.cos(t), -0.32 * np.sin(0.8 * t)])
    sol, V_c = _nominal_rollout(lambda t, V, z, Vc: np.array(f(V, Vc(t), Vdot_c(t), z, g, mp)).ravel())
    s = lambda t: (sol.sol(t)[:2] - V_c(t)) + (GAINS.k_s0 + GAINS.k_s1 * np.abs(sol.sol(t)[:2] - V_c(t))) * sol.sol(t)[2:]
    s0 = s(0.0)
    for t in np.linspace(0.05, 1.0, 20):
        assert np.allclose(s(t), s0, atol=1e-7)


def test_l2_dot_agrees_with_finite_differences_and_is_negative():
    ins, l2_dot, closed, _ = derive.derived_l2_dot("model")
    f = ca.Function("l2", ins, [l2_dot, closed])
    from vrs_symbolic.symbolic.smc import equivalent_torque, switching_torque, sliding_surface
    from vrs_symbolic.symbolic._util import unpack

    V, Vc, Vdc, z = (ca.SX.sym(n, 2) for n in ("V", "Vc", "Vdc", "z"))
    gv, mv = ca.SX.sym("g", ModuleGains.size()), ca.SX.sym("m", ModelParams.size())
    gg, mp = unpack(gv, ModuleGains), unpack(mv, ModelParams)
    s = sliding_surface(V - Vc, z, gg.k_s0, gg.k_s1)
    tau = (equivalent_torque(V - Vc, z, Vdc, V, mp, gg.k_s0, gg.k_s1)
           + switching_torque(s, gg.gamma, ca.vertcat(gg.eps_v, gg.eps_w), mp))
    tau_f = ca.Function("tau", [V, Vc, Vdc, z, gv, mv], [tau])
    g, mpv = GAINS.to_vector(), ModelParams().to_vector()
    Vdot_c = lambda t: np.array([0.5 * np.cos(t), -0.32 * np.sin(0.8 * t)])
    sol, V_c = _nominal_rollout(lambda t, Vt, zt, Vcf: np.array(tau_f(Vt, Vcf(t), Vdot_c(t), zt, g, mpv)).ravel(), 2.0)

    def L2(t):
        x = sol.sol(t)
        e_c = x[:2] - V_c(t)
        s_ = e_c + (GAINS.k_s0 + GAINS.k_s1 * np.abs(e_c)) * x[2:]
        return 0.5 * s_ @ s_

    h = 1e-5
    for t in np.linspace(0.1, 1.9, 15):
        x = sol.sol(t)
        derived, cf = (float(v) for v in f(x[:2], V_c(t), Vdot_c(t), x[2:], g, mpv))
        fd = (L2(t + h) - L2(t - h)) / (2 * h)
        assert abs(derived - fd) < 1e-6 * max(1.0, abs(fd))
        assert abs(derived - cf) < 1e-10
        assert derived < 0


def test_printers_give_readable_forms():
    x, y = derive.named_symbols("e_x", "omega_r")[0], derive.named_symbols("e_x", "omega_r")[1]
    assert derive.to_infix(x * ca.sin(y) - (x + y))[0] == "e_x*sin(omega_r) - (e_x + omega_r)"
    assert derive.to_latex(x / y)[0] == r"\frac{e_{x}}{\omega_{r}}"
    assert derive.to_latex(ca.sin(y) ** 2)[0] == r"{\left(\sin \omega_{r}\right)}^{2}"


def test_items_deviations_are_at_rounding_level():
    for item in derive.derivation_items(n_samples=2000):
        assert item.max_rel_dev < 1e-11, (item.key, item.max_rel_dev)
        for label, value in item.extra_checks:
            assert value < 1e-11, (item.key, label, value)


def test_committed_derivations_are_up_to_date(tmp_path):
    """Regenerates derivations/ and fails if the committed files differ (run `vrs derive` to update)."""
    written = derive.write_derivations(tmp_path)
    committed = REPO_ROOT / "derivations"
    assert committed.is_dir(), "derivations/ missing: run `vrs derive`"
    fresh = {p.name: p.read_text() for p in written}
    existing = {p.name: p.read_text() for p in committed.glob("*.md")}
    assert sorted(fresh) == sorted(existing)
    for name, text in fresh.items():
        assert existing[name] == text, f"derivations/{name} is out of date: run `vrs derive`"


def test_cli_derive(tmp_path, capsys, monkeypatch):
    from vrs_symbolic import cli

    # only this sub-command: the CLI imports every sub-command module, others may be in flux
    monkeypatch.setattr(cli, "COMMANDS", {"derive": cli.COMMANDS["derive"]})
    assert main(["derive", "--out", str(tmp_path / "d"), "--samples", "500"]) == 0
    assert (tmp_path / "d" / "README.md").exists()
    assert "01_error_model" in capsys.readouterr().out
    assert main(["derive", "--out", str(tmp_path / "e"), "--samples", "0"]) == 2
    # without --out: derivations/ of the working folder (the checkout's only when run from its root)
    monkeypatch.chdir(tmp_path / "d")
    assert main(["derive", "--samples", "200"]) == 0
    assert (tmp_path / "d" / "derivations" / "06_link_energy.md").exists()


def test_link_energy_samples_make_the_damper_work():
    """Item 06 compares dE/dt with the damper power: the two modules must move relative to each other, else
    both sides vanish and the check tests nothing."""
    rng = np.random.default_rng(3)
    X = derive_checks._link_energy_states(rng, 500)
    assert X.shape == (12, 500)
    assert np.min(np.abs(X[:6] - X[6:]).max(axis=0)) > 0  # module b is not module a, in every sample
    item = next(i for i in derive.derivation_items(n_samples=2000) if i.key == "06_link_energy")
    # c up to 2e3 N s/m and relative speeds of metres per second: damper power of 1e3 W and more
    assert item.closed_form_max_abs > 1e3, item.closed_form_max_abs
    assert item.max_abs_dev < 1e-9 * item.closed_form_max_abs
