"""The Fig. 11 baseline of ref. [4] (reconstructed): the PID law, its convergence, the fig11 scenario."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vrs_symbolic.params import ModelParams, ModuleGains, ParamError
from vrs_symbolic.scenarios import Claim, Scenario, load_scenario
from vrs_symbolic.sim import simulate
from vrs_symbolic.symbolic.controllers import CONTROLLERS
from vrs_symbolic.symbolic.baseline import (BASELINE_CTRL_STATE_SIZE, BaselinePidGains,
                                            baseline_module_step_function, individual_pid_function)
from vrs_symbolic.symbolic.smc import asmc_step_function

PID = [0.56, 0.098, 0.005]  # Sec. 4.2
DT = 0.1


def _law(q, q_r, V_r, state, d0=0.1):
    f = individual_pid_function()
    return [np.array(o).ravel() for o in f(q, q_r, V_r, state, PID + [d0, 2.0, 0.0, 1.0], DT)]


def test_gains_default_to_the_paper():
    assert BaselinePidGains().to_vector().tolist()[:3] == PID
    with pytest.raises(ParamError):
        BaselinePidGains(k_p=-1.0)


def test_pid_law_against_hand_computation():
    # PID(e)_k = k_p e_k + k_i I_k + k_d D_k, I_k = I_{k-1} + e_k T, D_k = (e_k - e_{k-1}) / T (0 on the first call)
    # A: first call, point at (3, 4) with th_r = its bearing atan2(4, 3) = 0.927295218 from q = 0: phi = beta = e_th
    #    e_x = 3; v_c = 1 + 0.56*3 + 0.098*(3*0.1) = 2.7094
    #    omega_c = 0.2 + 0.56*0.927295218 + 0.098*0.0927295218 = 0.728372815
    V_c, nxt, err = _law([0, 0, 0], [3, 4, 0.927295218001612], [1.0, 0.2], np.zeros(5))
    assert err == pytest.approx([3.0, 0.927295218], abs=1e-9)
    assert V_c == pytest.approx([2.7094, 0.728372815], abs=1e-9)
    assert nxt == pytest.approx([0.3, 0.0927295218, 3.0, 0.927295218, 1.0], abs=1e-9)
    # B: at the point (d = 0, w = 0): phi = e_th = 0.5 - 0.3 = 0.2, e_x = 0; started, I = (0.4, -0.2), prev (0.05, 0.15)
    #    v_c = 0.8 + 0 + 0.098*0.4 + 0.005*(0 - 0.05)/0.1 = 0.8367
    #    omega_c = -0.1 + 0.56*0.2 + 0.098*(-0.2 + 0.02) + 0.005*(0.2 - 0.15)/0.1 = -0.00314
    V_c, nxt, err = _law([1, 2, 0.3], [1, 2, 0.5], [0.8, -0.1], [0.4, -0.2, 0.05, 0.15, 1.0])
    assert err == pytest.approx([0.0, 0.2], abs=1e-12)
    assert V_c == pytest.approx([0.8367, -0.00314], abs=1e-12)
    assert nxt == pytest.approx([0.4, -0.18, 0.0, 0.2, 1.0], abs=1e-12)
    # C: d = d_0 = 0.1 (w = 1/2), bearing pi/2, heading error 0: phi = atan2(1/2, 1/2) = pi/4 = 0.785398163;
    #    previous phi -3.0: the difference pi/4 + 3 = 3.785398 wraps to 3.785398 - 2 pi = -2.497787144
    #    omega_c = 0.56*0.785398163 + 0.098*0.0785398163 + 0.005*(-2.497787144)/0.1 = 0.322630516
    V_c, nxt, err = _law([0, 0, 0], [0, 0.1, 0], [0.0, 0.0], [0, 0, 0, -3.0, 1.0])
    assert err == pytest.approx([0.0, 0.785398163], abs=1e-9)
    assert V_c == pytest.approx([0.0, 0.322630516], abs=1e-9)
    # far from the point the bearing rules: d = 10 >> d_0, point straight behind, heading error 0: |phi| ~ pi
    _, _, err = _law([0, 0, 0], [-10, 0, 0], [0, 0], np.zeros(5))
    assert abs(abs(err[1]) - math.pi) < 2e-4 and err[0] == pytest.approx(-10.0)


def test_baseline_module_step_is_pid_then_the_same_asmc():
    f = baseline_module_step_function()
    assert f.size1_in(4) == BASELINE_CTRL_STATE_SIZE == 12 and f.name_in(8) == "pid" and f.size1_in(8) == 7
    assert [f.name_out(i) for i in range(f.n_out())] == ["tau", "ctrl_state_next", "V_c", "e", "s", "tau_cmd"]
    rng = np.random.default_rng(3)
    g, m = ModuleGains().to_vector(), ModelParams().to_vector()
    for _ in range(5):
        q, q_r = rng.normal(size=3), rng.normal(size=3)
        V, V_r = rng.normal(size=2), rng.normal(size=2)
        cs = np.concatenate([rng.normal(size=6), [1.0], rng.normal(size=4), [1.0]])
        tau, cs_next, V_c, e, s, tau_cmd = (np.array(o).ravel() for o in f(q, V, q_r, V_r, cs, g, m, DT,
                                                                            BaselinePidGains().to_vector()))
        V_c_law, pid_next, _ = _law(q, q_r, V_r, cs[7:])
        ref = [np.array(o).ravel() for o in asmc_step_function()(V, V_c_law, cs[:7], g, m, DT)]
        np.testing.assert_allclose(V_c, V_c_law, atol=1e-12)
        np.testing.assert_allclose(cs_next, np.concatenate([ref[1], pid_next]), atol=1e-12)
        np.testing.assert_allclose(tau, ref[0], atol=1e-12)
        np.testing.assert_allclose(s, ref[2], atol=1e-12)


def test_baseline_converges_to_its_point_on_a_straight_line_with_ideal_velocity_tracking():
    """Sampled-data loop at 10 Hz, V = V_c held over each period (ideal velocity tracking)."""
    law = individual_pid_function()
    q, state, t, vr = np.array([-1.0, 0.5, 0.3]), np.zeros(5), 0.0, 1.0
    dist = []
    for k in range(600):
        V_c, state, _ = (np.array(o).ravel() for o in law(q, [vr * t, 0, 0], [vr, 0.0], state,
                                                          BaselinePidGains().to_vector(), DT))
        sol = solve_ivp(lambda _, z: [V_c[0] * math.cos(z[2]), V_c[0] * math.sin(z[2]), V_c[1]], (t, t + DT), q,
                        rtol=1e-10, atol=1e-12)
        q, t = sol.y[:, -1], (k + 1) * DT
        dist.append(math.hypot(q[0] - vr * t, q[1]))
    dist = np.array(dist)
    assert dist[-1] < 5e-3 and abs(q[2]) < 5e-3
    assert dist[400:].max() < dist[200:400].max() < dist[:200].max()  # decaying, not a limit cycle


def _short11(**changes):
    return load_scenario("fig11").replace(duration_s=6.0, **changes)


def test_fig11_is_fig10_with_the_baseline():
    s10, s11 = load_scenario("fig10"), load_scenario("fig11")
    assert s11.controller == "individual_pid" and s10.controller == "vrs_asmc"
    for attr in ("formation", "path", "initial_pose", "initial_speed", "module_initial_poses", "speed_noise_mps", "seed",
                 "duration_s", "control_rate_hz", "gains", "overrides"):
        v10, v11 = getattr(s10, attr), getattr(s11, attr)
        if attr == "path":
            v10, v11 = ({k: v for k, v in p.items() if k != "_base_dir"} for p in (v10, v11))
        assert v10 == v11, attr
    # fig11 (chaotic: a coarser plant moves it by metres) runs in the 1 kHz reference mode, fig10 within 1e-6 m of it
    assert s11.plant_rate_hz == 1000.0 and s10.plant_rate_hz < 1000.0 and s10.plant_tolerance_m <= 1e-6
    assert s11.baseline_pid == BaselinePidGains() and s11.bearing_blend_m == 0.1
    assert any(c.compare_to == "fig10" and c.op == "between" and c.band == (5.0, 20.0) for c in s11.claims)


@pytest.mark.slow
def test_fig11_runs_without_nan_and_mapped_equals_python_loop():
    from vrs_symbolic.metrics import compute_metrics

    sc = _short11()
    a, b = simulate(sc), simulate(sc, module_loop="python")
    assert not a.diverged and np.all(np.isfinite(a.modules.X))
    for name in a.modules.logs:
        assert np.all(np.isfinite(a.modules.logs[name])), name
    np.testing.assert_allclose(b.modules.X, a.modules.X, atol=1e-9)
    np.testing.assert_allclose(b.modules.logs["V_c"], a.modules.logs["V_c"], atol=1e-9)
    m = compute_metrics(a)
    assert m["config"]["readings"]["controller"] == "individual_pid"
    # and it is a different controller from fig10's on the same drive
    p = simulate(sc.with_law(controller="vrs_asmc"))
    assert np.max(np.abs(p.modules.logs["V_c"] - a.modules.logs["V_c"])) > 1e-3


def test_unknown_controller_is_refused_listing_the_known_ones():
    from vrs_symbolic.symbolic.controllers import LawOptions, controller_named

    with pytest.raises(ValueError) as exc:
        _short11().with_law(controller="lqr")
    assert all(c in str(exc.value) for c in CONTROLLERS)
    data = {"name": "x", "path": {"kind": "figure_eight"}, "controller": "pid"}
    with pytest.raises(ParamError, match="individual_pid"):
        Scenario.from_dict(data)
    with pytest.raises(ValueError, match="vrs_asmc"):
        controller_named("mpc")
    with pytest.raises(ValueError, match="controller"):
        LawOptions(controller="individual_pid")  # a strategy object, not a name
    with pytest.raises(ParamError, match="baseline"):
        Scenario.from_dict({"name": "x", "path": {"kind": "figure_eight"}, "controller": "individual_pid",
                            "baseline": {"k_q": 1.0}})


def test_claim_factor_scales_the_reference():
    c = Claim(text="t", metric="m", op=">=", compare_to="fig10", factor=10.0)
    assert c.holds(1.0, 0.1) is True and c.holds(0.99, 0.1) is False
    assert Claim(text="t", metric="m", op="<=", value=2.0).holds(2.0) is True  # default factor 1
