"""VRS path follower: eqs (3)-(6), the PID, the VRS model, and the Fig. 8 trade-off."""

import math

import numpy as np
import pytest

from vrs_symbolic.params import ParamError, PursuitGains
from vrs_symbolic.symbolic import pursuit
from vrs_symbolic.symbolic.module import zoh_integrator_function

P = PursuitGains()


def ppc(q, v, target, s_rem=1e9, pid=(0.0, 0.0), gains=P, dt=0.1):
    out = pursuit.ppc_pid_step_function()(q, v, target, s_rem, pid, gains.to_vector(), dt)
    return dict(zip(["accel", "delta", "omega_F", "v_set", "pid_state_next", "kappa_pp"], [np.array(o).ravel() for o in out]))


@pytest.mark.parametrize("R", [3.0, 10.0, 55.0])
@pytest.mark.parametrize("phi", [0.05, 0.4, 1.2, 2.5])
def test_pure_pursuit_curvature_to_point_on_circle_is_inverse_radius(R, phi):
    # VRS on a CCW circle of radius R about the origin, at (R, 0), heading pi/2 (tangent)
    target = [R * math.cos(phi), R * math.sin(phi)]
    out = ppc([R, 0.0, math.pi / 2], 1.0, target)
    assert out["kappa_pp"][0] == pytest.approx(1.0 / R, rel=1e-12)
    # clockwise circle: the same magnitude, negative curvature
    out = ppc([R, 0.0, -math.pi / 2], 1.0, [R * math.cos(phi), -R * math.sin(phi)])
    assert out["kappa_pp"][0] == pytest.approx(-1.0 / R, rel=1e-12)


def test_steering_and_angular_rate_follow_eq4():
    out = ppc([0, 0, 0], 2.0, [3.0, 1.0])
    kappa = out["kappa_pp"][0]
    assert out["delta"][0] == pytest.approx(math.atan(kappa))
    assert out["omega_F"][0] == pytest.approx(2.0 * kappa)  # omega = v tan(delta) = v kappa


def _L_d(v, kappa, reading="product", gains=P):
    return float(pursuit.lookahead_function("dynamic", reading)(v, kappa, gains.to_vector()))


def test_lookahead_limits_product_reading():
    g = PursuitGains(L_min=0.3, L_max=50.0)
    for v in (0.0, 1.0, 5.0):
        # kappa -> 0: k_kappa (k_v v + L0), the removable singularity of tanh(k)/k
        assert _L_d(v, 0.0, gains=g) == pytest.approx(g.k_kappa * (g.k_v * v + g.L0), rel=1e-12)
        assert _L_d(v, 1e-7, gains=g) == pytest.approx(g.k_kappa * (g.k_v * v + g.L0), rel=1e-9)
        k = 0.7
        assert _L_d(v, k, gains=g) == pytest.approx(g.k_kappa * (g.k_v * v + g.L0) * math.tanh(k) / k, rel=1e-12)
        assert _L_d(v, -k, gains=g) == _L_d(v, k, gains=g)  # |kappa|
    # monotone: grows with speed, shrinks with curvature
    ks = np.linspace(0, 5, 60)
    Ls = [_L_d(3.0, k, gains=g) for k in ks]
    assert np.all(np.diff(Ls) <= 1e-12)
    vs = np.linspace(0, 10, 30)
    assert np.all(np.diff([_L_d(v, 0.2, gains=g) for v in vs]) > 0)
    # clamps
    assert _L_d(3.0, 1e3, gains=g) == pytest.approx(g.L_min)
    assert _L_d(1e4, 0.0, gains=g) == pytest.approx(g.L_max)


def test_lookahead_reduction_reading_and_static():
    g = PursuitGains(L_min=0.01, L_max=50.0)
    for v, k in [(0.0, 0.0), (2.0, 0.3), (5.0, 3.0)]:
        assert _L_d(v, k, "reduction", g) == pytest.approx((g.k_v * v + g.L0) * (1 - g.k_kappa * math.tanh(k)))
    static = pursuit.lookahead_function("static")
    assert float(static(4.0, 0.5, PursuitGains(L_static=5.0).to_vector())) == 5.0
    with pytest.raises(ValueError, match="reading"):
        pursuit.lookahead_function("dynamic", "other")


@pytest.mark.parametrize("kw", [dict(L_min=0.0), dict(L_min=-1.0), dict(L_max=-2.0), dict(L_static=0.0),
                                dict(L_min=5.0, L_max=4.0), dict(L0=float("nan"))])
def test_bad_lookahead_limits_are_refused(kw):
    with pytest.raises(ParamError) as exc:
        PursuitGains(**kw)
    assert any(name in str(exc.value) for name in kw)


def test_speed_setpoint_eq6_and_end_of_path_cap():
    g = PursuitGains(v_max=5.0, v_min=0.5, k_delta=1.0)
    straight = ppc([0, 0, 0], 5.0, [3.0, 0.0], gains=g)
    assert straight["v_set"][0] == pytest.approx(5.0)
    turn = ppc([0, 0, 0], 5.0, [1.0, 1.0], gains=g)
    delta = turn["delta"][0]
    assert turn["v_set"][0] == pytest.approx(max(0.5, 5.0 * math.exp(-abs(delta))))
    hard = ppc([0, 0, 0], 5.0, [-1.0, 0.01], gains=g)  # target behind: |delta| large -> v_min
    assert hard["v_set"][0] == pytest.approx(max(0.5, 5.0 * math.exp(-abs(hard["delta"][0]))))
    # end of path: the cap sqrt(2 a s) - a/k_p stops the VRS, it overrides v_min
    end = ppc([0, 0, 0], 1.0, [3.0, 0.0], s_rem=0.0, gains=g)
    assert end["v_set"][0] == 0.0


def test_pid_antiwindup_freezes_integral_in_saturation():
    g = PursuitGains(k_p=1.9, k_i=0.5, a_max=1.0)
    out = ppc([0, 0, 0], 0.0, [3.0, 0.0], pid=(0.7, 0.0), gains=g)  # e = 5 m/s: saturated
    assert out["accel"][0] == pytest.approx(1.0)
    assert out["pid_state_next"][0] == pytest.approx(0.7)  # integral frozen
    out = ppc([0, 0, 0], 4.9, [3.0, 0.0], pid=(0.7, 0.0), gains=g)  # e = 0.1: linear region
    assert out["pid_state_next"][0] == pytest.approx(0.7 + 0.1 * 0.1)
    assert out["accel"][0] == pytest.approx(1.9 * 0.1 + 0.5 * 0.7)


def test_vrs_ode_integrates_a_circle_exactly():
    # constant speed and steering: a circle of radius 1/tan(delta) (independent closed form)
    zoh = zoh_integrator_function(pursuit.vrs_ode_function(), 10, "vrs_zoh")
    v, delta, T = 3.0, 0.3, 0.1
    x = np.array([0.0, 0.0, 0.0, v])
    for _ in range(50):
        x = np.array(zoh(x, [0.0, delta], T)).ravel()
    R, t = 1 / math.tan(delta), 50 * T
    w = v / R
    assert x[:3] == pytest.approx([R * math.sin(w * t), R * (1 - math.cos(w * t)), w * t], abs=1e-7)


def test_fig8_tradeoff_holds_on_fig6_path():
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import simulate

    m = {n: compute_metrics(simulate(n)) for n in ("fig6", "fig8a", "fig8b")}
    # static L_d = 1: lower cross-track error, rougher steering than dynamic
    assert m["fig8a"]["vrs_mean_cross_track_m"] < m["fig6"]["vrs_mean_cross_track_m"]
    assert m["fig8a"]["steering_total_variation_rad"] > m["fig6"]["steering_total_variation_rad"]
    # static L_d = 5: smoother steering, larger cross-track error
    assert m["fig8b"]["steering_total_variation_rad"] < m["fig6"]["steering_total_variation_rad"]
    assert m["fig8b"]["vrs_mean_cross_track_m"] > m["fig6"]["vrs_mean_cross_track_m"]
    for k in m.values():
        assert not k["diverged"] and k["mean_pos_err_m"] is None  # VRS-only: module keys null


def test_vrs_stops_at_the_end_of_an_open_path():
    from vrs_symbolic.paths import Path
    from vrs_symbolic.sim.vrs import simulate_vrs

    path = Path.from_spec({"kind": "line", "start": [0.0, 0.0], "heading": 0.3, "length": 40.0})
    tr = simulate_vrs(path, PursuitGains(v_max=3.0), initial_pose=[0, 0, 0.3], duration=200.0)
    assert tr.reached_end and not tr.diverged
    end = path.point_at(path.length)
    assert math.hypot(tr["x"][-1] - end[0], tr["y"][-1] - end[1]) < 0.35
    assert abs(tr["v"][-1]) < 0.02
    assert tr["t"][-1] < 100  # it stopped, it did not keep circling until the time bound
    assert np.all(np.diff(tr["s"]) >= -1e-9)


def test_vrs_keeps_lapping_a_closed_path():
    from vrs_symbolic.paths import Path
    from vrs_symbolic.sim.vrs import simulate_vrs

    path = Path.from_spec({"kind": "circle", "radius": 10.0})
    tr = simulate_vrs(path, PursuitGains(v_max=2.0), initial_pose=[10.0, 0.0, math.pi / 2], duration=60.0)
    assert not tr.reached_end and tr["s"][-1] > path.length  # more than one lap, progress unwrapped
    assert np.max(np.abs(tr["cross_track"][50:])) < 0.2
