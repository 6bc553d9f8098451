"""python-control bridge: exact-Jacobian linearisations against hand-derived matrices,
python-control's own discretisation, and the analytic speed-loop transfer function."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from vrs_symbolic import control_bridge as cb, verify as V
from vrs_symbolic.params import GainSet, ModuleGains, ParamError, PursuitGains

G = ModuleGains()


@pytest.mark.parametrize("v_r, omega_r", [(1.0, 0.0), (5.0, 0.0), (2.0, 0.4), (3.0, -0.8)])
def test_continuous_closed_loop_matrix(v_r, omega_r):
    sys = cb.error_statespace(G, v_r, omega_r)
    assert sys.isctime() and sys.ninputs == 2 and sys.noutputs == 3
    expected = np.array([[-G.K_x, omega_r, 0], [-omega_r, 0, v_r], [0, -v_r * G.K_y, -v_r * G.K_th]])
    assert np.allclose(sys.A, expected, atol=1e-14)
    assert np.allclose(sys.B, [[-1, 0], [0, 0], [0, -1]], atol=1e-14)


def test_continuous_damping_straight_matches_analytic():
    v_r = 2.0
    rows = cb.poles_and_damping(cb.error_statespace(G, v_r))
    pair = [r for r in rows if abs(r["pole"][1]) > 0]
    assert len(pair) == 2
    # s^2 + v K_th s + v^2 K_y: wn = v sqrt(K_y), zeta = K_th / (2 sqrt(K_y))
    assert pair[0]["wn_radps"] == pytest.approx(v_r * math.sqrt(G.K_y))
    assert pair[0]["zeta"] == pytest.approx(G.K_th / (2 * math.sqrt(G.K_y)))
    real = [r for r in rows if r["pole"][1] == 0]
    assert real[0]["pole"][0] == pytest.approx(-G.K_x)


@pytest.mark.parametrize("v_r, omega_r", [(1.0, 0.0), (4.0, 0.0), (2.0, 0.5), (4.5, -1.0)])
def test_discrete_model_equals_c2d_of_plant_closed_by_the_gain_matrix(v_r, omega_r):
    """Independent path: python-control's exact ZOH of the open-loop plant, V = V_eq + K e at the samples."""
    plant = cb.open_loop_error_plant(G, v_r, omega_r)
    K = cb.kinematic_gain_matrix(G, v_r, omega_r)
    pd = control.c2d(plant, 0.1, "zoh")
    closed = pd.A + pd.B @ K
    sys = cb.error_statespace(G, v_r, omega_r, rate_hz=10.0)
    assert sys.dt == pytest.approx(0.1)
    assert np.allclose(sys.A, closed, atol=1e-9)
    assert np.allclose(sys.B, pd.B, atol=1e-9)
    rho = np.max(np.abs(np.linalg.eigvals(sys.A)))
    assert rho == pytest.approx(V.spectral_radius(G, 10.0, [v_r], omega_r)[0], abs=1e-12)


def test_straight_and_turn_models_and_boundary():
    m = cb.straight_and_turn_models(None, 4.0, 0.5, 10.0)
    assert set(m) == {"straight", "turn"}
    for case in m.values():
        assert case["spectral_radius"] < 1
        assert all(r["modulus"] < 1 for r in case["poles_discrete"])
        assert all(r["pole"][0] < 0 for r in case["poles_continuous"])
    m = cb.straight_and_turn_models(None, 5.5, 0.5, 10.0)
    assert m["straight"]["spectral_radius"] > 1 and m["turn"]["spectral_radius"] > 1
    assert all(r["pole"][0] < 0 for r in m["turn"]["poles_continuous"])  # continuous time is still stable


def test_bad_gains_refused():
    with pytest.raises(ParamError, match="K_x"):
        cb.error_statespace(G.replace(K_x=-1.0), 1.0)
    with pytest.raises(ValueError, match="rate"):
        cb.error_statespace(G, 1.0, rate_hz=0.0)


def test_speed_loop_transfer_functions_and_margins():
    p = PursuitGains()
    T = 0.1
    Lc = cb.speed_loop_open_loop(p, rate_hz=None)
    num, den = (np.squeeze(a) for a in control.tfdata(Lc))
    assert np.allclose(num / den[0], [p.k_p, p.k_i]) and np.allclose(den / den[0], [1, 0, 0])
    Ld = cb.speed_loop_open_loop(p, rate_hz=10.0)
    num, den = (np.squeeze(a) for a in control.tfdata(Ld))
    # C(z) = k_p + k_i T/(z-1), P(z) = T/(z-1): L = T (k_p z - (k_p - k_i T)) / (z-1)^2
    assert np.allclose(num / den[0], [T * p.k_p, -T * (p.k_p - p.k_i * T)])
    assert np.allclose(den / den[0], [1, -2, 1])
    m = cb.speed_loop_margins(p, 10.0)
    assert m["closed_loop_stable"]
    assert m["gain_margin"] == pytest.approx(2 / (T * (p.k_p - p.k_i * T / 2)))  # |L(-1)| = 1/GM
    # continuous: |L(jw)| = 1 at w^4 = k_p^2 w^2 + k_i^2, phase -180 + atan(k_p w / k_i)
    w2 = (p.k_p**2 + math.sqrt(p.k_p**4 + 4 * p.k_i**2)) / 2
    mc = cb.speed_loop_margins(p, None)
    assert mc["gain_crossover_radps"] == pytest.approx(math.sqrt(w2), rel=1e-6)
    assert mc["phase_margin_deg"] == pytest.approx(math.degrees(math.atan2(p.k_p * math.sqrt(w2), p.k_i)), rel=1e-6)
    assert mc["gain_margin"] is None and mc["closed_loop_stable"]


def test_speed_loop_with_derivative_term():
    p = PursuitGains(k_d=0.05)
    m = cb.speed_loop_margins(p, 10.0)
    assert m["closed_loop_stable"] and m["phase_margin_deg"] > 60
    assert cb.speed_loop_margins(GainSet(), None)["closed_loop_stable"]


def test_speed_loop_of_a_run_plan_is_its_gains_rate_and_vrs_substeps():
    from vrs_symbolic.sim import plan_loop

    plan = plan_loop("fig9-20hz")  # 20 Hz: the plan's rate, not the default 10 Hz
    p, T = plan.gains.pursuit, plan.dt
    assert T == pytest.approx(0.05)
    L = cb.speed_loop_open_loop(plan=plan)
    num, den = (np.squeeze(a) for a in control.tfdata(L))
    # the closed form above at the plan's period (the VRS speed integrator is exact for any RK4 substeps)
    assert np.allclose(num / den[0], [T * p.k_p, -T * (p.k_p - p.k_i * T)]) and np.allclose(den / den[0], [1, -2, 1])
    m = cb.speed_loop_margins(plan=plan)
    assert m["rate_hz"] == 20.0 and m["gain_margin"] == pytest.approx(2 / (T * (p.k_p - p.k_i * T / 2)))
    with pytest.raises(TypeError, match="pursuit"):
        cb.speed_loop_open_loop(p, plan=plan)
    with pytest.raises(TypeError, match="plan"):
        cb.speed_loop_open_loop(plan="fig9")
