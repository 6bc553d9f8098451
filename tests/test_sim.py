"""The closed-loop simulator: mapping, invariance, divergence, metrics contract, formations."""

import json
import math

import numpy as np
import pytest

from vrs_symbolic.formation import Formation, load_formation
from vrs_symbolic.metrics import METRIC_KEYS, compute_metrics
from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import load_scenario
from vrs_symbolic.sim import simulate


def _short(name="fig10", **kw):
    return load_scenario(name).replace(duration_s=kw.pop("duration_s", 8.0), **kw)


def test_mapped_simulation_equals_single_module_simulations():
    sc = _short(speed_noise_mps=0.0)
    fm = load_formation("arrow3")
    full = simulate(sc, formation=fm)
    for i in range(fm.n_modules):
        one = Formation((fm.names[i],), (fm.l[i],), (fm.theta[i],), name="one")
        single = simulate(sc, formation=one)
        np.testing.assert_allclose(single.modules.X[:, 0], full.modules.X[:, i], rtol=0, atol=1e-12)


def test_mapped_and_python_loop_and_vm_agree():
    sc = _short(duration_s=4.0)
    a = simulate(sc)
    b = simulate(sc, module_loop="python")
    c = simulate(sc, backend="vm")
    np.testing.assert_allclose(b.modules.X, a.modules.X, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.modules.X, a.modules.X, rtol=0, atol=1e-10)


def test_logged_controller_state_follows_eq22():
    """The logged integral z of eq (22) obeys the rectangle rule z+ = z + (V - V_c) T and gives
    the logged s = e_c + (k_s0 + k_s1 |e_c|) z; the Python loop logs the same states."""
    sc = _short(duration_s=4.0, speed_noise_mps=0.0)
    a = simulate(sc)
    m, g, T = a.modules, a.gains.module, sc.dt
    z = m.C[:, :, 0:2]
    e_c = m.X[:, :, 3:5] - m.logs["V_c"]
    np.testing.assert_allclose(z[1:], z[:-1] + e_c[:-1] * T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.logs["s"], e_c + (g.k_s0 + g.k_s1 * np.abs(e_c)) * z, rtol=0, atol=1e-12)
    assert np.all(z[0] == 0) and np.all(m.C[0, :, 6] == 0) and np.all(m.C[1:, :, 6] == 1)
    b = simulate(sc, module_loop="python")
    np.testing.assert_allclose(b.modules.C, m.C, rtol=0, atol=1e-12)


def test_rotating_and_translating_the_scene_leaves_errors_unchanged():
    from vrs_symbolic.paths import Path

    base = _short(duration_s=10.0, speed_noise_mps=0.0)
    ang, off = 0.7, np.array([13.0, -4.0])
    c, s = math.cos(ang), math.sin(ang)
    rot = lambda p: np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]]) + off

    def scene(transform, dth):
        path = Path.from_spec({"kind": "circle", "center": list(transform([0.0, 20.0])), "radius": 20.0,
                               "start_angle": -math.pi / 2 + dth})
        q0 = base.initial_pose
        p0 = transform([q0[0], q0[1]])
        poses = tuple((*transform(p[:2]), p[2] + dth) for p in base.module_initial_poses)
        return base.replace(path={"kind": "circle"}, initial_pose=(*p0, q0[2] + dth), module_initial_poses=poses), path

    sc0, path0 = scene(lambda p: np.asarray(p, float), 0.0)
    sc1, path1 = scene(rot, ang)
    r0 = _run_with_path(sc0, path0)
    r1 = _run_with_path(sc1, path1)
    np.testing.assert_allclose(r1.modules.position_error, r0.modules.position_error, atol=1e-7)
    np.testing.assert_allclose(r1.modules.speed_error, r0.modules.speed_error, atol=1e-7)
    assert r0.modules.position_error.max() > 0.1  # non-trivial: modules start off their slots


def _run_with_path(sc, path):
    # keep the scenario's own start (simulate(path=...) would restart on the path)
    from vrs_symbolic.sim import LoopParameters, SimResult, initial_module_states
    from vrs_symbolic.sim.modules import simulate_modules
    from vrs_symbolic.sim.vrs import simulate_vrs
    from vrs_symbolic.params import load_gains

    gs = load_gains("paper").with_overrides(sc.overrides)
    fm = load_formation(sc.formation)
    vrs = simulate_vrs(path, gs.pursuit, initial_pose=sc.initial_pose, dt=sc.dt, duration=sc.duration_s)
    X0 = initial_module_states(sc, fm, sc.initial_pose)
    mods = simulate_modules(vrs.pose, np.column_stack([vrs["v"], vrs["omega"]]), fm.slots(), X0,
                            LoopParameters.from_gain_set(gs), dt=sc.dt, substeps=sc.plant_substeps)
    return SimResult(sc, gs, path, vrs, fm, mods)


def test_divergence_ends_the_run_with_finite_output():
    r = simulate("fig9")  # the paper's gains at 10 Hz and 5 m/s: see REPORT.md
    m = compute_metrics(r)
    assert m["diverged"] is True
    json.dumps(m, allow_nan=False)  # no NaN anywhere in the metrics
    assert np.all(np.isfinite(r.modules.X))


def test_metrics_contract_keys_and_module_nulls_for_vrs_only():
    m = compute_metrics(simulate(_short("fig6", duration_s=10.0)))
    assert list(m)[: len(METRIC_KEYS)] == list(METRIC_KEYS)
    assert m["mean_pos_err_m"] is None and m["per_module"] == [] and m["n_modules"] == 0
    mf = compute_metrics(simulate(_short(duration_s=3.0)))
    assert mf["n_modules"] == 9 and len(mf["per_module"]) == 9
    assert mf["config"]["readings"]["eq5_reading"] == "product" and mf["config"]["seed"] == 1


def test_noise_is_seeded():
    sc = _short(duration_s=3.0)
    a, b, c = simulate(sc), simulate(sc), simulate(sc, seed=99)
    np.testing.assert_array_equal(a.modules.X, b.modules.X)
    assert np.max(np.abs(a.modules.X - c.modules.X)) > 1e-6


def test_admittance_force_shifts_the_reference_along_phi():
    from vrs_symbolic.symbolic.frames import module_reference_function
    from vrs_symbolic.params import AdmittanceParams

    f = module_reference_function()
    adm = AdmittanceParams(M_a=10.0, B_a=5.0)
    args = ([0, 0, 0], [1.0, 0.0], [0.0, 0.0])
    _, V0, _ = f(*args, [0.0, 0.0], [0.0, 0.0], adm.to_vector(), 0.1, 1e-3)
    _, V1, r1 = f(*args, [20.0, math.pi / 2], [0.0, 0.0], adm.to_vector(), 0.1, 1e-3)
    v_a = 0.1 / 10.0 * 20.0  # one Euler step of M_a dv/dt + B_a v = F from rest
    assert float(r1[1]) == pytest.approx(v_a)
    assert float(V1[0]) == pytest.approx(math.hypot(1.0, v_a)) and float(V0[0]) == pytest.approx(1.0)


@pytest.mark.parametrize("kwargs,match", [
    (dict(names=("a", "b"), l=(1.0, 1.0), theta=(0.0, 0.0)), "same position"),
    (dict(names=("a", "a"), l=(1.0, 2.0), theta=(0.0, 0.0)), "duplicate"),
    (dict(names=(), l=(), theta=()), "at least one"),
    (dict(names=("a",), l=(float("nan"),), theta=(0.0,)), "non-finite"),
    (dict(names=("a",), l=(-1.0,), theta=(0.0,)), "l >= 0"),
])
def test_bad_formations_are_refused(kwargs, match):
    with pytest.raises(ParamError, match=match):
        Formation(**kwargs)


def test_unknown_names_list_the_known_ones():
    with pytest.raises(ParamError, match="fig10"):
        load_scenario("fig99")
    with pytest.raises(ParamError, match="cross9"):
        load_formation("hexagon")


def test_formations_match_the_paper():
    arrow = load_formation("arrow3")
    sc = load_scenario("fig9")
    # the listed initial poses of Fig. 9 sit exactly in the arrow3 slots about the VRS start
    np.testing.assert_allclose(np.array(sc.module_initial_poses)[:, :2], arrow.poses_in_slots(sc.initial_pose)[:, :2], atol=1e-12)
    cross = load_formation("cross9")
    assert cross.l == (0.0, 1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 1.0, 2.0)


def test_resistance_scale_equals_a_plant_with_that_much_more_resistance():
    from vrs_symbolic.sim.modules import LoopParameters, simulate_modules

    base = simulate(_short(duration_s=3.0, speed_noise_mps=0.0))
    sc, gs, fm, v = base.scenario, base.gains, base.formation, base.vrs
    common = dict(dt=sc.dt, substeps=sc.plant_substeps)
    args = (v.pose, np.column_stack([v["v"], v["omega"]]), fm.slots(), base.modules.X[0])
    nominal = LoopParameters.from_gain_set(gs)
    heavier_plant = LoopParameters(gs.module, gs.model, gs.plant_model.scaled(friction=1.7), gs.admittance)
    scaled = simulate_modules(*args, nominal, resistance_scale=np.full((len(v), fm.n_modules), 1.7), **common)
    heavier = simulate_modules(*args, heavier_plant, **common)
    np.testing.assert_allclose(scaled.X, heavier.X, atol=1e-12)
    assert np.max(np.abs(scaled.X - base.modules.X)) > 1e-4
    with pytest.raises(ValueError, match="resistance_scale"):
        simulate_modules(*args, nominal, resistance_scale=np.ones((2, 2)), **common)


def test_signals_are_read_by_name():
    from vrs_symbolic.symbolic.layouts import PLANT_STATE

    res = simulate("exp2", duration_s=3.0)
    X = res.modules.X
    assert res.sample("X") is X
    assert np.array_equal(res.sample("v"), X[..., PLANT_STATE.index("v")])
    assert np.array_equal(res.sample("p"), X[..., :2]) and res.sample("q").shape == X.shape[:2] + (3,)
    assert res.sample("tau") is res.modules.logs["tau"] and res.sample("q_r").shape[-1] == 3
    assert res.sample("link_force").shape[1:] == (res.formation.n_links, 2)
    assert np.array_equal(res.sample("vrs.t"), res.vrs["t"])
    with pytest.raises(KeyError, match="no signal 'torque'.*'tau'"):
        res.sample("torque")
    with pytest.raises(KeyError, match="no VRS signal 'speed'"):
        res.sample("vrs.speed")
    with pytest.raises(TypeError, match="name"):
        res.sample(3)
    vrs_only = simulate("fig6", duration_s=2.0)
    with pytest.raises(KeyError, match="no modules"):
        vrs_only.sample("tau")
