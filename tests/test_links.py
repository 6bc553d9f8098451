"""Physically linked modules: links as data, the coupled plant, sensing and the admittance eqs (9)-(10).

References are independent of the code under test: Newton's third law and closed-form lever
arms, the energy of the linked plant written out here in numpy (and its rate from finite
differences), the closed form of the Euler recursion of eq (9), and the module weight.
"""

import json
import math

import numpy as np
import pytest

from vrs_symbolic.formation import Formation, load_formation
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import AdmittanceParams, ModelParams, ParamError, load_gains
from vrs_symbolic.scenarios import SensorModel, load_scenario
from vrs_symbolic.sim import drive_inputs, plan_loop, simulate
from vrs_symbolic.symbolic.frames import admitted_reference_function, module_reference_function
from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS, LINKED_PLANT_STATE
from vrs_symbolic.symbolic.links import link_forces_function
from vrs_symbolic.symbolic.loop import linked_plant_step_function
from vrs_symbolic.symbolic.loop import V_HOLD

RNG = np.random.default_rng(11)


# --- links as data ---------------------------------------------------------------------------

def test_built_in_formations_carry_the_links_their_figures_show():
    cross = load_formation("cross9")
    assert {frozenset((k.a, k.b)) for k in cross.links} == {
        frozenset(p) for p in [("centre", "front1"), ("front1", "front2"), ("centre", "left1"), ("left1", "left2"),
                               ("centre", "rear1"), ("rear1", "rear2"), ("centre", "right1"), ("right1", "right2")]}
    assert [(k.a, k.b) for k in load_formation("parallel2").links] == [("left", "right")]
    assert {frozenset((k.a, k.b)) for k in load_formation("arrow3-compact").links} == {
        frozenset(("tip", "left")), frozenset(("tip", "right"))}
    assert load_formation("arrow3").links == ()  # Fig. 9's simulation: 8.7 m apart, not linked
    # defaults: joints at the module centres, the connector as long as the slots are apart
    tip_left = load_formation("arrow3-compact").links[0]
    assert tip_left.attach_a == (0.0, 0.0) and tip_left.attach_b == (0.0, 0.0)
    assert tip_left.rest_length_m == pytest.approx(math.sqrt(3.0))  # l = 1 m, 120 degrees apart
    assert tip_left.rot_stiffness_nm_per_rad == 0.0 and tip_left.force_limit_n is None


def _two_slots(**link):
    return {"name": "pair", "slot": [{"name": "a", "l": 0.5, "theta": "pi/2"}, {"name": "b", "l": 0.5, "theta": "-pi/2"}],
            "link": [{"a": "a", "b": "b", "stiffness_n_per_m": 1e4, "damping_ns_per_m": 100.0, **link}]}


@pytest.mark.parametrize("data, match", [
    (_two_slots(colour="red"), r"unknown key\(s\) \['colour'\]"),
    (_two_slots(b="c"), r"link 1 b: no module 'c'"),
    (_two_slots(b="a"), r"a and b must be different"),
    (_two_slots(stiffness_n_per_m=-1.0), r"stiffness_n_per_m: expected a number > 0"),
    (_two_slots(force_limit_n=0.0), r"force_limit_n: expected a number > 0"),
    (_two_slots(attach_a=[1.0]), r"attach_a: expected a list of 2 numbers"),
    (_two_slots(rest_length_m="x"), r"rest_length_m: cannot read 'x'"),
    ({**_two_slots(), "link": _two_slots()["link"] * 2}, r"duplicate link between 'a' and 'b'"),
    ({**_two_slots(), "link": _two_slots()["link"] + [{**_two_slots()["link"][0], "a": "b", "b": "a"}]},
     r"duplicate link between 'b' and 'a'"),
])
def test_bad_links_are_refused_naming_the_key(data, match):
    with pytest.raises(ValueError, match=match):  # ParamError or the number parser's ValueError
        Formation.from_dict(data, source="pair.toml")


def test_link_round_trips_through_toml_and_takes_explicit_geometry():
    import tomllib

    fm = Formation.from_dict(_two_slots(attach_a=[0.1, -0.2], attach_b=[0.0, 0.3], rot_stiffness_nm_per_rad=5.0,
                                        force_limit_n=300.0), source="pair.toml")
    link = fm.links[0]
    assert link.rest_length_m == pytest.approx(math.hypot(-0.1, -1.0 + 0.3 + 0.2))
    again = Formation.from_dict(tomllib.loads(fm.to_toml()), source="again.toml")
    assert again.links == fm.links
    column = fm.link_parameters()[:, 0]
    assert [column[LINK_PARAMETERS.index(n)] for n in ("k", "f_max", "k_rot")] == [1e4, 300.0, 5.0]


# --- the coupled plant -----------------------------------------------------------------------

def _random_states(N):
    X = np.zeros((LINKED_PLANT_STATE.size, N))
    X[0:2] = RNG.normal(size=(2, N)) * 2
    X[2] = RNG.uniform(-np.pi, np.pi, N)
    X[3:6] = RNG.normal(size=(3, N))
    return X


def _links(pairs, *, k=2e4, c=800.0, k_rot=0.0, L0=None, attach=None):
    cols = []
    for j, _ in enumerate(pairs):
        ra, rb = attach[j] if attach else (RNG.normal(size=2) * 0.4, RNG.normal(size=2) * 0.4)
        cols.append([*ra, *rb, 1.0 if L0 is None else L0, k, c, k_rot, np.inf])
    return np.array(cols, float).T


def test_newtons_third_law_link_forces_cancel_over_the_formation():
    pairs = ((0, 1), (1, 2), (0, 3), (2, 3))
    f = link_forces_function(4, pairs)
    X, links = _random_states(4), _links(pairs)
    force, sep, wrench, net = (np.asarray(o) for o in f(X, links))
    np.testing.assert_allclose(net.sum(axis=1), 0.0, atol=1e-9)  # sum over modules of all link forces
    # central: each link's force on a lies along d = P_b - P_a, so no net moment about any point either
    cross = force[0] * sep[1] - force[1] * sep[0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-9 * np.abs(force).max())
    moment = 0.0
    for j, (a, b) in enumerate(pairs):
        lp = LINK_PARAMETERS.unpack(links[:, j])
        P = {}
        for i, r in ((a, lp.attach_a), (b, lp.attach_b)):
            c, s = math.cos(X[2, i]), math.sin(X[2, i])
            P[i] = X[0:2, i] + np.array([c * r[0] - s * r[1], s * r[0] + c * r[1]])
        moment += sum(P[i][0] * f[1] - P[i][1] * f[0] for i, f in ((a, force[:, j]), (b, -force[:, j])))
    assert abs(moment) <= 1e-9 * np.abs(force).max()


def test_link_force_and_lever_arm_against_a_closed_form():
    """a at the origin heading +x with the joint 0.5 m ahead; b's joint at its centre (2, 0.1)."""
    k, c, L0 = 1000.0, 0.0, 1.0
    X = np.zeros((LINKED_PLANT_STATE.size, 2))
    X[0:2, 1] = (2.0, 0.1)
    links = np.array([[0.5, 0.0, 0.0, 0.0, L0, k, c, 0.0, np.inf]]).T
    force, sep, wrench, net = (np.asarray(o) for o in link_forces_function(2, ((0, 1),))(X, links))
    d = np.array([1.5, 0.1])
    F = k * (np.hypot(*d) - L0) * d / np.hypot(*d)
    np.testing.assert_allclose(force[:, 0], F, rtol=1e-12)
    np.testing.assert_allclose(wrench[:, 0], [F[0], F[1], 0.5 * F[1]], rtol=1e-12)  # F_long, F_lat, M_z = r x F
    np.testing.assert_allclose(wrench[:, 1], [-F[0], -F[1], 0.0], rtol=1e-12, atol=1e-12)
    # a force limit clips the magnitude, not the direction
    limited = links.copy()
    limited[LINK_PARAMETERS.index("f_max")] = 100.0
    clipped = np.asarray(link_forces_function(2, ((0, 1),))(X, limited)[0])[:, 0]
    np.testing.assert_allclose(clipped, 100.0 * F / np.linalg.norm(F), rtol=1e-12)


def _lengths(X, links, pairs):
    return np.linalg.norm(np.asarray(link_forces_function(X.shape[1], pairs)(X, links)[1]), axis=0)


def _plant_and_links(plant, links, n_modules):
    """The linked plant's parameter vector: the plant's parameters once per module, then the links' columns."""
    return np.concatenate([np.tile(plant.to_vector(), n_modules), links.ravel(order="F")])


def _kinetic_energy(X, plant):
    """Kinetic energy of the modules (with lateral slip), written out here."""
    return 0.5 * plant.m * np.sum(X[3] ** 2 + X[5] ** 2) + 0.5 * plant.I * np.sum(X[4] ** 2)


def _energy(X, plant, links, pairs):
    """Kinetic energy of the modules (with lateral slip) + spring energy of the links, written out here."""
    E = _kinetic_energy(X, plant)
    for j, (a, b) in enumerate(pairs):
        ax, ay, bx, by, L0, k, c, k_rot, _ = links[:, j]
        P = []
        for i, (rx, ry) in ((a, (ax, ay)), (b, (bx, by))):
            cs, sn = math.cos(X[2, i]), math.sin(X[2, i])
            P.append(X[0:2, i] + np.array([cs * rx - sn * ry, sn * rx + cs * ry]))
        dth = math.atan2(math.sin(X[2, b] - X[2, a]), math.cos(X[2, b] - X[2, a]))
        E += 0.5 * k * (np.linalg.norm(P[1] - P[0]) - L0) ** 2 + 0.5 * k_rot * dth**2
    return E


@pytest.mark.parametrize("damping, k_rot", [(0.0, 0.0), (0.0, 40.0), (300.0, 0.0)])
def test_energy_does_not_grow_without_actuation_and_ground_resistance(damping, k_rot):
    pairs = ((0, 1), (1, 2), (0, 2))
    plant = ModelParams(mu_roll=0.0, mu_turn=0.0, c_v=0.0, c_w=0.0)
    N = 3
    X = np.zeros((LINKED_PLANT_STATE.size, N))
    X[0:2] = np.array([[0.0, 1.2, 0.5], [0.0, 0.1, 1.1]])
    X[2] = (0.1, -0.4, 2.0)
    X[3:6] = RNG.normal(size=(3, N)) * 0.3
    links = _links(pairs, k=5e3, c=damping, k_rot=k_rot, L0=1.0,
                   attach=[((0.2, 0.0), (0.0, 0.1)), ((0.0, -0.2), (0.1, 0.0)), ((0.0, 0.0), (0.0, 0.0))])
    # rest lengths 10 % shorter than the start: loaded springs, and no connector passes through zero length
    start = np.asarray(link_forces_function(N, pairs)(X, links)[1])
    links[LINK_PARAMETERS.index("L0")] = 0.9 * np.linalg.norm(start, axis=0)
    dt, steps = 0.05, 60  # 3 s at a 0.5 ms RK4 step
    step = linked_plant_step_function(N, pairs, 100)
    p = _plant_and_links(plant, links, N)
    E, KE = [_energy(X, plant, links, pairs)], [_kinetic_energy(X, plant)]
    x = X.ravel(order="F")
    for _ in range(steps):
        x = np.asarray(step(x, np.zeros(2 * N), p, dt)).ravel()
        E.append(_energy(x.reshape((-1, N), order="F"), plant, links, pairs))
        KE.append(_kinetic_energy(x.reshape((-1, N), order="F"), plant))
    E, KE = np.array(E), np.array(KE)
    assert E[0] > 1.0 and np.ptp(E) > 0  # something moves and the links are loaded
    assert np.ptp(KE) > 0.1 * E[0]  # the springs do work: energy moves between motion and links
    assert np.min(_lengths(x.reshape((-1, N), order="F"), links, pairs)) > 0.3
    if damping == 0.0:
        np.testing.assert_allclose(E, E[0], rtol=1e-6)  # conservative: only the integrator's error
    else:
        assert np.all(np.diff(E) <= 1e-9 * E[0])  # passive: never grows
        assert E[-1] < 0.9 * E[0]  # and the dampers do take energy out


def test_energy_rate_equals_minus_the_damper_power():
    """dE/dt (finite differences of the numpy energy along the ODE) = -sum c (d|d|/dt)^2."""
    from vrs_symbolic.symbolic.links import linked_plant_ode_function

    pairs = ((0, 1), (1, 2))
    plant = ModelParams(mu_roll=0.0, mu_turn=0.0, c_v=0.0, c_w=0.0)
    links = _links(pairs, k=3e3, c=200.0, L0=0.8)
    X = _random_states(3)
    ode = linked_plant_ode_function(3, pairs)
    p = _plant_and_links(plant, links, 3)
    x = X.ravel(order="F")
    xdot = np.asarray(ode(x, np.zeros(6), p)).ravel()
    h = 1e-6

    def at(y):
        return y.reshape((-1, 3), order="F")

    rate = (_energy(at(x + h * xdot), plant, links, pairs) - _energy(at(x - h * xdot), plant, links, pairs)) / (2 * h)
    sep = lambda y: np.linalg.norm(np.asarray(link_forces_function(3, pairs)(at(y), links)[1]), axis=0)  # noqa: E731
    length_rate = (sep(x + h * xdot) - sep(x - h * xdot)) / (2 * h)
    expected = -np.sum(links[LINK_PARAMETERS.index("c")] * length_rate**2)
    assert rate == pytest.approx(expected, rel=1e-5, abs=1e-6)


# --- sensing and admittance ------------------------------------------------------------------

def test_vector_admittance_follows_the_closed_form_of_its_euler_recursion():
    """Constant F along phi, VRS at rest: v_k = F/B_a (1 - (1 - dt B_a/M_a)^k) along phi (eq (9) Euler)."""
    ref = admitted_reference_function("vrs", "vector")
    M, B, dt, F, phi = 200.0, 150.0, 0.1, 80.0, 0.7
    adm = AdmittanceParams(M_a=M, B_a=B).to_vector()
    R = np.zeros(4)
    for k in range(1, 31):
        q_r, V_r, R = (np.asarray(o).ravel() for o in ref([0, 0, 0], [0, 0], [1.0, 0.3], [F, phi], R, [0, 0], adm, dt, V_HOLD))
        expected = F / B * (1 - (1 - dt * B / M) ** k)
        assert V_r[0] == pytest.approx(expected, rel=1e-12)
        np.testing.assert_allclose(R[2:4], expected * np.array([math.cos(phi), math.sin(phi)]), rtol=1e-12)
        assert q_r[2] == pytest.approx(phi, abs=1e-12)  # the reference heads along the force


def test_scalar_reading_is_module_reference_and_switch_off_is_the_unlinked_reference():
    a, b = admitted_reference_function("vrs", "compensation"), module_reference_function("vrs")
    for _ in range(5):
        q_F, V_F, slot = RNG.normal(size=3), np.abs(RNG.normal(size=2)), [1.0, 0.4]
        force, th, v_a = [abs(RNG.normal()) * 50, RNG.normal()], RNG.normal(), RNG.normal() * 0.1
        out_a = [np.asarray(o).ravel() for o in a(q_F, V_F, slot, force, [th, v_a, 0, 0], RNG.normal(size=2),
                                                   AdmittanceParams().to_vector(), 0.1, V_HOLD)]
        out_b = [np.asarray(o).ravel() for o in b(q_F, V_F, slot, force, [th, v_a], AdmittanceParams().to_vector(), 0.1,
                                                   V_HOLD)]
        np.testing.assert_array_equal(out_a[0], out_b[0])
        np.testing.assert_array_equal(out_a[1], out_b[1])
        np.testing.assert_array_equal(out_a[2][:2], out_b[2])
    # with the switch off the linked loop's references are the independent modules' (they depend on the VRS only)
    sc = load_scenario("exp1").replace(duration_s=12.0)  # the first turn comes after 5 s
    off, free = simulate(sc, admittance=False), simulate(sc, links=False)
    assert off.modules.links is not None and free.modules.links is None
    for name in ("q_r", "V_r"):
        np.testing.assert_array_equal(off.modules.logs[name], free.modules.logs[name])
    on = simulate(sc, admittance=True)
    assert np.max(np.abs(on.modules.logs["V_r"] - free.modules.logs["V_r"])) > 1e-3


def test_sensed_force_is_the_sum_of_the_link_forces_plus_seeded_noise():
    sc = load_scenario("fig10").replace(duration_s=3.0, link_force_noise_n=5.0)
    a, b = simulate(sc), simulate(sc)
    np.testing.assert_array_equal(a.modules.links.measured, b.modules.links.measured)  # seeded
    clean = simulate(sc.replace(link_force_noise_n=0.0), admittance=False)
    L, fm = clean.modules.links, clean.formation
    net = np.zeros((len(clean.t), fm.n_modules, 2))
    for j, (ia, ib) in enumerate(fm.link_pairs()):
        net[:, ia] += L.force[:, j]
        net[:, ib] -= L.force[:, j]
    np.testing.assert_allclose(L.measured[:, :, 0], np.hypot(net[..., 0], net[..., 1]), rtol=1e-9, atol=1e-9)
    diff = a.modules.links.measured[1:, :, 0] - simulate(sc.replace(link_force_noise_n=0.0)).modules.links.measured[1:, :, 0]
    assert 0 < np.max(np.abs(diff))
    # admittance off, the noise does not move the modules: the reading is |net + the drawn noise|
    noisy = simulate(sc, admittance=False)
    _, gs, path_obj, fm_noisy = plan_loop(sc).inputs
    fn = drive_inputs(sc, gs, path_obj, fm_noisy).force_noise
    assert fn.shape == net.shape
    np.testing.assert_allclose(noisy.modules.links.force, L.force, rtol=0, atol=0)
    noisy_net = net + fn
    np.testing.assert_allclose(noisy.modules.links.measured[:, :, 0], np.hypot(noisy_net[..., 0], noisy_net[..., 1]),
                               rtol=1e-9, atol=1e-9)
    # uniform on [-5, 5] N per component: standard deviation 5/sqrt(3)
    assert np.max(np.abs(fn)) <= 5.0 and fn.std() == pytest.approx(5.0 / math.sqrt(3.0), abs=0.1)
    other_seed = simulate(sc, admittance=False, seed=sc.seed + 1).modules.links.measured[:, :, 0]
    assert np.max(np.abs(other_seed - noisy.modules.links.measured[:, :, 0])) > 1.0


# --- the linked loop, metrics, outputs -------------------------------------------------------

def test_straight_line_in_slots_carries_under_one_percent_of_a_module_weight():
    """Target of issue 11: straight line, nominal plant, no noise, modules in their slots."""
    line = {"kind": "line", "start": [0, 0], "heading": 0.0, "length": 200.0}
    for formation in ("cross9", "arrow3-compact", "parallel2"):
        sc = load_scenario("exp2").replace(formation=formation, stick_slip_amplitude=0.0, duration_s=20.0, path=line,
                                           sensors=SensorModel(),  # no noise: exact readings
                                           overrides={"pursuit": {"v_max": 1.0, "v_min": 0.2},
                                                      "plant": {"mass_scale": 1.0, "inertia_scale": 1.0,
                                                                "friction_scale": 1.0}})
        r = simulate(sc, admittance=True)
        m = compute_metrics(r)
        weight = r.gains.plant_model.m * r.gains.plant_model.g
        assert m["link_force_rms_after_5s_n"] < 0.01 * weight, formation
        assert not m["diverged"]


@pytest.mark.slow
def test_link_metrics_are_null_without_links_and_per_link_with_them(tmp_path):
    from vrs_symbolic.runner import write_outputs

    keys = ("link_force_rms_n", "link_force_max_n", "link_stretch_max_m", "per_link")
    sc = load_scenario("exp1").replace(duration_s=12.0)  # past the first corner (t > 5 s)
    for result in (simulate(sc, links=False), simulate(load_scenario("fig6").replace(duration_s=2.0))):
        m = compute_metrics(result)
        assert all(m[k] is None for k in keys)
    linked = simulate(sc)
    m = write_outputs(linked, tmp_path, plots=True)
    assert [(p["a"], p["b"]) for p in m["per_link"]] == [("left", "right")]
    force = linked.modules.links.force_magnitude[:, 0]
    assert m["link_force_rms_n"] == pytest.approx(float(np.sqrt(np.mean(force**2))), rel=1e-12)
    assert m["per_link"][0]["force_max_n"] == m["link_force_max_n"] > 0
    logged = np.linalg.norm(linked.modules.links.force[:, 0], axis=-1)  # |F| of the logged force vectors
    assert m["link_force_max_n"] == pytest.approx(float(np.max(logged)), rel=1e-12)
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk["config"]["links"] == {"enabled": True, "admittance": True, "eq9_reading": "vector"}
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    for col in ("left_F_ext", "right_phi", "link_left-right_fx", "link_left-right_fy", "link_left-right_force",
                "link_left-right_stretch"):
        assert col in header
    assert (tmp_path / "exp1_links.png").exists()


def test_cli_switches_links_and_admittance(tmp_path):
    from vrs_symbolic.cli import main

    assert main(["simulate", "exp1", "--duration", "4", "--links", "off", "--no-plots", "--out", str(tmp_path / "off")]) == 0
    off = json.loads((tmp_path / "off" / "metrics.json").read_text())
    free = compute_metrics(simulate(load_scenario("exp1").replace(duration_s=4.0), links=False))
    assert off["link_force_rms_n"] is None and off["mean_pos_err_m"] == free["mean_pos_err_m"]
    assert main(["simulate", "exp1", "--duration", "10", "--admittance", "off", "--no-plots",
                 "--out", str(tmp_path / "noadm")]) == 0
    noadm = json.loads((tmp_path / "noadm" / "metrics.json").read_text())
    assert noadm["config"]["links"]["admittance"] is False and noadm["link_force_rms_n"] > 0


def test_gain_file_switch_and_scenario_links_table():
    gs = load_gains("paper")
    assert gs.admittance_on is True and "enabled" not in gs.to_dict()["admittance"]
    off = gs.with_overrides({"admittance": {"enabled": False}})
    assert off.admittance_on is False and off.to_dict()["admittance"]["enabled"] is False
    with pytest.raises(ParamError, match="enabled: expected true or false"):
        gs.with_overrides({"admittance": {"enabled": 1}})
    from vrs_symbolic.scenarios import Scenario

    base = {"name": "x", "path": {"kind": "line", "start": [0, 0], "heading": 0.0, "length": 10.0}, "formation": "parallel2"}
    sc = Scenario.from_dict({**base, "links": {"enabled": False, "admittance": False, "eq9_reading": "compensation",
                                               "force_noise_n": 2.0}})
    assert (sc.links_enabled, sc.admittance, sc.law.admittance, sc.link_force_noise_n) == (False, False, "compensation", 2.0)
    with pytest.raises(ParamError, match=r"unknown \[links\] key\(s\) \['stiff'\]"):
        Scenario.from_dict({**base, "links": {"stiff": 1}})


# --- verification ----------------------------------------------------------------------------

@pytest.mark.parametrize("M_a, B_a, stable", [(200.0, 150.0, True), (20.0, 40.0, True), (1.0, 25.0, False)])
def test_eq9_discrete_stability_matches_the_iterated_recursion(M_a, B_a, stable):
    from vrs_symbolic.verify.links import admittance_discrete_stability

    res = admittance_discrete_stability(AdmittanceParams(M_a=M_a, B_a=B_a), 0.1)
    assert res.ratio == pytest.approx(0.1 * B_a / M_a) and res.stable is stable
    # the recursion itself, iterated through the symbolic function from v_a = 1 with no force
    ref = admitted_reference_function("vrs", "compensation")
    R = np.array([0.0, 1.0, 0.0, 0.0])
    adm = AdmittanceParams(M_a=M_a, B_a=B_a).to_vector()
    for _ in range(200):
        R = np.asarray(ref([0, 0, 0], [1, 0], [0, 0], [0, 0], R, [0, 0], adm, 0.1, V_HOLD)[2]).ravel()
    assert bool(abs(R[1]) < 1e-3) == stable
    assert R[1] == pytest.approx((1 - 0.1 * B_a / M_a) ** 200, rel=1e-10, abs=0)  # the Euler recursion's closed form
    assert res.exact_pole == pytest.approx(math.exp(-res.ratio))


def test_admittance_euler_pole_is_the_slope_of_one_eq9_step():
    import casadi as ca

    from vrs_symbolic.symbolic.frames import admittance_euler_pole, admittance_velocity

    # floats: the slope of one step of eq (9), by a central difference of the symbolic step
    M_a, B_a, dt, F, h = 200.0, 150.0, 0.1, 30.0, 1e-3
    step = lambda v: float(admittance_velocity(v, F, M_a, B_a, dt))  # noqa: E731
    assert admittance_euler_pole(M_a, B_a, dt) == pytest.approx((step(0.4 + h) - step(0.4 - h)) / (2 * h), rel=1e-9)
    assert admittance_euler_pole(M_a, B_a, dt) == pytest.approx(0.925)
    # CasADi symbols: the same expression, stable iff 0 < dt B_a / M_a < 2
    M, B = ca.SX.sym("M"), ca.SX.sym("B")
    f = ca.Function("pole", [M, B], [admittance_euler_pole(M, B, 0.1)])
    assert float(f(1.0, 25.0)) == pytest.approx(-1.5)  # |pole| > 1: the unstable case above


def test_linked_plant_is_passive_at_random_states():
    from vrs_symbolic.verify.links import linked_plant_passivity

    for name in ("cross9", "arrow3-compact"):
        fm = load_formation(name)
        res = linked_plant_passivity(fm.n_modules, fm.link_pairs(), fm.link_parameters(), n_samples=500)
        assert res.max_residual <= 1e-9 * res.scale and res.passive, name


def test_exported_admittance_step_is_the_linked_loops_eq9():
    """The C bundle's admittance_step (body-frame connector readings) gives the linked loop's v_a."""
    from vrs_symbolic.symbolic.frames import admittance_step_function

    step, ref = admittance_step_function(4), admitted_reference_function("vrs", "vector")
    adm = AdmittanceParams().to_vector()
    for _ in range(20):
        v_a, th = RNG.normal(size=2) * 0.3, RNG.uniform(-np.pi, np.pi)
        F, phi_b = RNG.uniform(0, 200, 4) * (RNG.uniform(size=4) < 0.7), RNG.uniform(-np.pi, np.pi, 4)
        F[0] = RNG.uniform(10, 200)  # a net force of zero has no direction
        world = np.array([np.sum(F * np.cos(phi_b + th)), np.sum(F * np.sin(phi_b + th))])
        v_next, force = (np.asarray(o).ravel() for o in step(v_a, F, phi_b, th, adm, 0.1))
        np.testing.assert_allclose(force, [np.hypot(*world), np.arctan2(world[1], world[0])], rtol=1e-12, atol=1e-12)
        R = np.asarray(ref([0, 0, 0], [1, 0], [1, 0], force, [0, 0, *v_a], [0, 0], adm, 0.1, V_HOLD)[2]).ravel()
        np.testing.assert_allclose(v_next, R[2:4], rtol=1e-12, atol=1e-14)



def test_admittance_tuning_cost_and_search():
    from vrs_symbolic.tune.admittance import AdmittanceCost, admittance_costs, tune_admittance

    sc = load_scenario("exp1").replace(duration_s=15.0)
    gs = load_gains("paper")
    cost = AdmittanceCost(link_force_weight_m=2.0)
    r = simulate(sc, gains=gs.with_overrides({"admittance": {"M_a": 300.0, "B_a": 100.0}}), admittance=True)
    m = compute_metrics(r)
    weight = r.gains.plant_model.m * r.gains.plant_model.g
    assert cost.of_run(r) == pytest.approx(m["mean_pos_err_after_5s_m"] + 2.0 * m["link_force_rms_after_5s_n"] / weight,
                                           rel=1e-12)
    assert cost.of_run(simulate(sc, links=False)) == math.inf  # unlinked runs are not candidates
    with pytest.raises(ParamError, match="has no links"):
        tune_admittance(["fig9"])
    with pytest.raises(ParamError, match="link_force_weight_m"):
        AdmittanceCost(link_force_weight_m=-1.0)
    tuned, res = tune_admittance(["exp1"], cost=cost, max_iter=2, popsize=4)
    assert res.value <= res.value0 and tuned.provenance["params"] == ["M_a", "B_a"]
    assert 0.1 * tuned.admittance.B_a / tuned.admittance.M_a < 2  # eq (9)'s Euler step stays stable
    again = admittance_costs(["exp1"], gs, tuned.admittance.M_a, tuned.admittance.B_a, cost)
    assert again[0] == pytest.approx(res.value, rel=1e-12)


def test_structural_zeros_give_the_general_plants_numbers():
    """Link parameters that are zero folded into the plant: the same xdot, fewer operations; the
    entries folded in are not read; a bad entry is refused by name."""
    from vrs_symbolic.symbolic.links import linked_plant_ode_function

    pairs = ((0, 1), (1, 2), (0, 2))
    links = _links(pairs)
    links[0:4, :] = 0.0  # joints at the module centres
    links[LINK_PARAMETERS.index("k_rot"), :] = 0.0  # free joints
    zeros = tuple((j, n) for j in range(3) for n in ("ax", "ay", "bx", "by", "k_rot"))
    general, folded = linked_plant_ode_function(3, pairs), linked_plant_ode_function(3, pairs, zeros)
    assert folded.n_instructions() < 0.85 * general.n_instructions()
    p = _plant_and_links(ModelParams(), links, 3)
    rng = np.random.default_rng(4)
    for _ in range(20):
        x, tau = _random_states(3).ravel(order="F"), rng.normal(0.0, 20.0, 6)
        expected = np.asarray(general(x, tau, p)).ravel()
        np.testing.assert_array_equal(np.asarray(folded(x, tau, p)).ravel(), expected)
        p_other = p.copy()
        p_other[3 * ModelParams.size() + LINK_PARAMETERS.index("k_rot")] = 50.0  # a folded-in entry: not read
        np.testing.assert_array_equal(np.asarray(folded(x, tau, p_other)).ravel(), expected)
    with pytest.raises(ValueError, match=r"zero_parameters: expected \(link index in \[0, 3\)"):
        linked_plant_ode_function(3, pairs, ((3, "ax"),))
    with pytest.raises(ValueError, match="zero_parameters: .* got \\(0, 'stiffness'\\)"):
        linked_plant_ode_function(3, pairs, ((0, "stiffness"),))
