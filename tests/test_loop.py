"""The closed loop defined once (symbolic/loop.py), its layouts and the law options."""

from __future__ import annotations

import os
import pickle

import casadi as ca
import numpy as np
import pytest

from vrs_symbolic.params import GainSet, ModuleGains, ParamError
from vrs_symbolic.symbolic.baseline import BaselinePidGains, baseline_module_step_function
from vrs_symbolic.symbolic.controller import module_step_function
from vrs_symbolic.symbolic.controllers import (CONTROLLERS, IndividualPidController, LawOptions, PaperController,
                                               controller_named)
from vrs_symbolic.symbolic.frames import module_reference_function
from vrs_symbolic.symbolic.layouts import ASMC_STATE, BASELINE_STATE, PLANT_STATE, Layout
from vrs_symbolic.symbolic.loop import (MODULE_PERIOD_INPUTS, MODULE_PERIOD_OUTPUTS, V_HOLD, formation_step_function,
                                        module_period_function, plant_step_function, stage_cost_function)
from vrs_symbolic.symbolic.module import module_ode_function, rk4_step_function

RNG = np.random.default_rng(3)


def _random_period_inputs(n_ctrl: int, n_gains: int, gs: GainSet, N: int):
    X = np.vstack([RNG.normal(size=(3, N)), RNG.uniform(0, 2, size=(1, N)), RNG.normal(size=(1, N)) * 0.3])
    C = np.zeros((n_ctrl, N))
    R = np.vstack([RNG.normal(size=(1, N)), np.zeros((1, N))])
    q_F, V_F = RNG.normal(size=3), np.array([1.5, 0.2])
    force = np.vstack([RNG.uniform(0, 30, size=(1, N)), RNG.uniform(-3, 3, size=(1, N))])
    noise = RNG.uniform(-0.2, 0.2, size=(5, N))  # errors of the read (x, y, th, v, omega)
    slots = np.vstack([RNG.uniform(0, 2, size=(1, N)), RNG.uniform(-3, 3, size=(1, N))])
    gains = np.concatenate([gs.module.to_vector(), BaselinePidGains().to_vector()])[:n_gains]
    plant = np.tile(gs.plant_model.to_vector()[:, None], (1, N))
    return dict(X=X, C=C, R=R, q_F=q_F, V_F=V_F, force=force, noise=noise, slots=slots, gains=gains,
                model=gs.model.to_vector(), plant=plant, admittance=gs.admittance.to_vector(), dt=0.1)


def _rk4_reference(x, tau, p, dt, substeps):
    """The plant over one period from the bare RK4 step, looped in Python (independent of mapaccum)."""
    step = rk4_step_function(module_ode_function(), "ref_rk4")
    for _ in range(substeps):
        x = np.asarray(step(x, tau, p, dt / substeps)).ravel()
    return x


@pytest.mark.parametrize("controller", [PaperController(), IndividualPidController()])
def test_formation_step_equals_the_per_equation_functions_composed_by_hand(controller):
    """formation_step = module_reference, then the controller, then the plant, per module."""
    gs = GainSet()
    N, substeps = 3, 20
    options = LawOptions(controller=controller)
    f = formation_step_function(N, options, substeps)
    data = _random_period_inputs(controller.state.size, controller.parameters.size, gs, N)
    out = dict(zip(MODULE_PERIOD_OUTPUTS, f(*[data[n] for n in MODULE_PERIOD_INPUTS])))
    ref = module_reference_function("vrs")
    for i in range(N):
        q_r, V_r, R_next = ref(data["q_F"], data["V_F"], data["slots"][:, i], data["force"][:, i], data["R"][:, i],
                               data["admittance"], data["dt"], V_HOLD)
        q_meas = data["X"][0:3, i] + data["noise"][0:3, i]  # what the controller reads: the state plus its error
        V_meas = data["X"][3:5, i] + data["noise"][3:5, i]
        if isinstance(controller, PaperController):
            ctrl = module_step_function()(q_meas, V_meas, q_r, V_r, data["C"][:, i], data["gains"],
                                          data["model"], data["dt"])
        else:
            ctrl = baseline_module_step_function()(q_meas, V_meas, q_r, V_r, data["C"][:, i],
                                                   data["gains"][:8], data["model"], data["dt"], data["gains"][8:])
        tau = np.asarray(ctrl[0]).ravel()
        X_next = _rk4_reference(data["X"][:, i], tau, data["plant"][:, i], data["dt"], substeps)
        np.testing.assert_allclose(np.asarray(out["X_next"])[:, i], X_next, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(np.asarray(out["R_next"])[:, i], np.asarray(R_next).ravel(), rtol=0, atol=0)
        np.testing.assert_allclose(np.asarray(out["q_r"])[:, i], np.asarray(q_r).ravel(), rtol=0, atol=0)
        np.testing.assert_allclose(np.asarray(out["tau"])[:, i], tau, rtol=0, atol=0)
        np.testing.assert_allclose(np.asarray(out["C_next"])[:, i], np.asarray(ctrl[1]).ravel(), rtol=0, atol=0)


def test_module_period_graph_is_pinned():
    """The loop's wiring: its ports, the Functions it calls, and the plant as a loop (not unrolled)."""
    f = module_period_function(LawOptions(), 100)
    assert [f.name_in(i) for i in range(f.n_in())] == list(MODULE_PERIOD_INPUTS)
    assert [f.name_out(i) for i in range(f.n_out())] == list(MODULE_PERIOD_OUTPUTS)
    assert [f.size1_in(i) for i in range(f.n_in())] == [5, 7, 2, 3, 2, 2, 5, 2, 8, 13, 13, 2, 1]  # noise: errors of X
    assert [f.size1_out(i) for i in range(f.n_out())] == [5, 7, 2, 3, 2, 3, 2, 2, 2, 2]
    called = {g.name() for g in f.find_functions()}
    assert {"module_reference", "module_step", "plant_step", "plant_step_rk4"} <= called
    # the 100 RK4 substeps are a loop: the RK4 step appears once as a Function, and the graph is small
    plant = plant_step_function(100)
    assert plant.is_a("MXFunction") and plant.n_nodes() < 50
    baseline = module_period_function(LawOptions(controller=IndividualPidController()), 100)
    assert baseline.size1_in(1) == BASELINE_STATE.size == 12 and baseline.size1_in(8) == 15  # 8 module + 7 baseline
    assert "individual_pid_step" in {g.name() for g in baseline.find_functions()}


def test_generated_c_of_the_module_period_is_small(tmp_path):
    """The compiled loop is one small module Function (before the re-cut: 267 KB per formation size)."""
    f = module_period_function(LawOptions(), 100)
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        f.generate("period.c", {"with_header": False})
    finally:
        os.chdir(cwd)
    assert (tmp_path / "period.c").stat().st_size < 60_000


def test_one_compiled_module_period_serves_every_formation_size(tmp_path, monkeypatch):
    from vrs_symbolic.sim import simulate
    from vrs_symbolic.sim import modules

    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    modules.compiled_module_period.cache_clear()
    try:
        # 9 independent modules, then 3 (the same plant rate: the substeps are structure of the period)
        a = simulate("fig10", duration_s=1.0, links=False, plant_rate_hz=1000.0)
        b = simulate("fig9", duration_s=1.0)
    finally:
        modules.compiled_module_period.cache_clear()
    assert a.formation.n_modules == 9 and b.formation.n_modules == 3
    built = sorted(p.name for p in tmp_path.glob("*.so") if not p.name.startswith("vrs_follower"))  # the VRS's own
    assert len(built) == 1 and built[0].startswith("module_period_vrs_asmc"), built


def test_python_loop_with_a_foreign_controller_equals_the_mapped_loop():
    """A Python callable in the module period (the generated C's hook) gives the casadi trajectory."""
    from vrs_symbolic.sim import simulate

    step = module_step_function()
    calls = []

    def foreign(*args):
        calls.append(1)
        return [np.asarray(o, float).ravel() for o in step(*args)]

    a = simulate("fig10", duration_s=2.0)
    b = simulate("fig10", duration_s=2.0, module_loop="python", module_step=foreign)
    assert len(calls) == a.modules.k_end * a.formation.n_modules
    np.testing.assert_allclose(b.modules.X, a.modules.X, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.modules.logs["tau"], a.modules.logs["tau"], rtol=0, atol=1e-9)


def test_stage_cost_function_matches_its_closed_form():
    N, c, w_eff, w_rt, tau_max, dt = 2, 0.7, 1e-3, 1e-4, 20.0, 0.1
    X, q_r = RNG.normal(size=(5, N)), RNG.normal(size=(3, N))
    tau, tau_prev = RNG.normal(size=(2, N)) * 5, RNG.normal(size=(2, N)) * 5
    terms = np.asarray(stage_cost_function(N, "squared")(X, q_r, tau, tau_prev, 0.3, 0.2, [c, w_eff, w_rt], tau_max, dt)).ravel()
    e2 = (X[0] - q_r[0]) ** 2 + (X[1] - q_r[1]) ** 2
    expected = [0.3 * np.mean(c**2 * np.log1p(e2 / c**2)),
                0.3 * w_eff * np.mean(np.sum(tau**2, axis=0)) / (2 * tau_max**2),
                0.2 * w_rt * np.mean(np.sum((tau - tau_prev) ** 2, axis=0)) / (2 * (tau_max * dt) ** 2)]
    np.testing.assert_allclose(terms, expected, rtol=1e-13)


# ---- layouts ---------------------------------------------------------------------------------


def test_layout_names_groups_and_pack_round_trip():
    assert ASMC_STATE.size == 7 and ASMC_STATE.slice("z") == slice(0, 2) and ASMC_STATE.index("started") == 6
    assert PLANT_STATE.slice("q") == slice(0, 3) and PLANT_STATE.slice("V") == slice(3, 5)
    c = ca.SX.sym("c", 7)
    parts = ASMC_STATE.unpack(c)
    packed = ASMC_STATE.pack(z=parts.z, Vc_prev=parts.Vc_prev, ec_prev=parts.ec_prev, started=parts.started)
    assert ca.is_equal(ca.simplify(packed - c), ca.SX.zeros(7), 1)
    block = np.arange(14.0).reshape(7, 2)  # one column per module
    np.testing.assert_array_equal(ASMC_STATE.unpack(block).Vc_prev, block[2:4])
    assert BASELINE_STATE.entries[:7] == ASMC_STATE.entries and BASELINE_STATE.slice("pid") == slice(7, 12)


def test_layout_errors_name_what_is_wrong():
    with pytest.raises(ValueError, match="ctrl_state: expected 7 rows"):
        ASMC_STATE.unpack(np.zeros(6))
    with pytest.raises(KeyError, match="no entry or group 'zz'"):
        ASMC_STATE.slice("zz")
    with pytest.raises(ValueError, match="exactly once"):
        ASMC_STATE.pack(z=ca.SX.sym("z", 2))
    with pytest.raises(ValueError, match="unique"):
        Layout("v", ("a", "a"))
    assert Layout.of_block(ModuleGains).entries == ModuleGains.layout()


# ---- options and controller strategies ---------------------------------------------------------


def test_law_options_are_validated_hashable_and_picklable():
    a, b = LawOptions(), LawOptions(controller=PaperController())
    assert a == b and hash(a) == hash(b)
    assert pickle.loads(pickle.dumps(LawOptions(controller=IndividualPidController()))).controller == IndividualPidController()
    for kwargs, word in ((dict(resolution="exakt"), "resolution"), (dict(mapping="m"), "mapping"),
                         (dict(omega_r="x"), "omega_r"), (dict(lookahead="x"), "lookahead"),
                         (dict(reading="x"), "reading"), (dict(sign_width=0.0), "sign_width"),
                         (dict(sign_width=float("nan")), "sign_width"), (dict(controller="vrs_asmc"), "controller")):
        with pytest.raises(ParamError, match=word):
            LawOptions(**kwargs)
    with pytest.raises(ParamError, match="bearing_blend_m"):  # a parameter of the vector now, checked by its block
        BaselinePidGains(bearing_blend_m=-1.0)
    assert set(CONTROLLERS) == {"vrs_asmc", "individual_pid", "nmpc"}
    assert controller_named("individual_pid") == IndividualPidController()
    assert LawOptions(sign_width=0.02).tag() != LawOptions().tag()


def test_scenario_builds_its_options_once():
    from vrs_symbolic.scenarios import load_scenario

    sc = load_scenario("fig11")
    assert sc.law.controller == IndividualPidController() and sc.bearing_blend_m == sc.baseline_pid.bearing_blend_m
    assert load_scenario("fig10").law == LawOptions()
    with pytest.raises(ParamError, match="resolution"):
        sc.with_law(resolution="wrong")


def test_controller_parameter_vectors():
    g = ModuleGains()
    np.testing.assert_array_equal(PaperController().parameter_vector(g), g.to_vector())
    pid = BaselinePidGains(k_p=1.0)
    v = IndividualPidController().parameter_vector(g, pid)
    assert len(v) == IndividualPidController.parameters.size == 15 and v[8] == 1.0 and v[11] == 0.1  # d_0
    with pytest.raises(ParamError, match="baseline_pid"):
        PaperController().parameter_vector(g, pid)


def test_a_nan_reading_is_refused_and_a_nan_controller_state_ends_the_run():
    """Non-finite sensor errors are refused by name; a controller state gone NaN (here from a
    foreign controller at step 3) ends the run as diverged there, instead of running on."""
    from vrs_symbolic.sim import drive_inputs, loop_parameters, plan_loop, simulate
    from vrs_symbolic.sim.linked import LinkedModules, simulate_linked_trials
    from vrs_symbolic.sim.modules import simulate_modules

    sc, gs, path, fm = plan_loop("exp1").inputs
    sc = sc.replace(duration_s=1.0)
    d = drive_inputs(sc, gs, path, fm)
    kw = dict(dt=sc.dt, substeps=sc.plant_substeps, options=sc.law)
    bad = d.noise.copy()
    bad[3, 0, 0] = np.nan
    with pytest.raises(ValueError, match="noise: expected finite values, got 1 NaN or infinite entries"):
        simulate_modules(d.vrs.pose, d.vrs_velocity, fm.slots(), d.X0, loop_parameters(sc, gs), noise=bad, **kw)
    with pytest.raises(ValueError, match="force_noise: expected finite values"):
        simulate_linked_trials(d.vrs.pose, d.vrs_velocity, fm.slots(), d.X0[None], loop_parameters(sc, gs),
                               LinkedModules.of_formation(fm), force_noise=np.full((len(d.vrs), 1, 2, 2), np.inf), **kw)

    step, calls = module_step_function(), []

    def poisoned(*args):  # the casadi controller, whose state turns NaN from the 3rd period (module 0)
        calls.append(1)
        out = [np.asarray(o, float).ravel() for o in step(*args)]
        if len(calls) > 2 * fm.n_modules:
            out[1][:] = np.nan
        return out

    run = simulate(sc, module_loop="python", module_step=poisoned, links=False)
    assert run.modules.diverged and run.modules.k_end == 3
    from vrs_symbolic.metrics import compute_metrics

    assert compute_metrics(run)["divergence_cause"] == "controller_state_not_finite"


def test_prebuild_compiles_what_the_runs_then_load(tmp_path, monkeypatch):
    """prebuild_loop_functions builds exactly the libraries simulate() then loads: the linked step
    of a linked scenario (with the estimator step of its sensors), the module period of one run
    with its links off; the runs afterwards build nothing more."""
    from vrs_symbolic.sim import linked, modules, prebuild_loop_functions, simulate
    from vrs_symbolic.sim import estimation, follower
    from vrs_symbolic.scenarios import load_scenario

    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    caches = (modules.compiled_module_period, linked.compiled_linked_step, linked.compiled_linked_trials_step,
              estimation.compiled_estimator_step, estimation._mapped, follower.compiled_follower)
    for cache in caches:
        cache.cache_clear()
    try:
        unlinked = load_scenario("exp1").replace(links_enabled=False)
        prebuild_loop_functions(["exp1-sensors-kf", unlinked])
        built = sorted(p.name for p in tmp_path.glob("*.so"))
        simulate("exp1-sensors-kf", duration_s=1.0)
        simulate(unlinked, duration_s=1.0)
    finally:
        for cache in caches:
            cache.cache_clear()
    assert sorted(p.name for p in tmp_path.glob("*.so")) == built
    # the VRS follower of exp1's path: one build for both runs
    assert [n.split("_")[0] for n in built] == ["estimator", "linked", "module", "vrs"], built


@pytest.mark.slow
def test_prebuild_compiles_the_moving_slot_period_of_an_unlinked_passage(tmp_path, monkeypatch):
    """An unlinked run through a passage steps the moving-slot module period: the prebuild builds
    that one (not the fixed period), so the run afterwards builds nothing."""
    from vrs_symbolic.sim import modules, prebuild_loop_functions, simulate

    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    modules.compiled_module_period.cache_clear()
    try:
        prebuild_loop_functions(["passage-arrow3-unlinked"])
        built = sorted(p.name for p in tmp_path.glob("*.so"))
        simulate("passage-arrow3-unlinked", duration_s=1.0)
    finally:
        modules.compiled_module_period.cache_clear()
    modules_built = [n for n in built if not n.startswith("vrs_follower")]  # and the VRS follower of the path
    assert len(modules_built) == 1 and modules_built[0].startswith("module"), built
    assert sorted(p.name for p in tmp_path.glob("*.so")) == built
