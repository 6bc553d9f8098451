"""Tests of ``vrs tune``: the optimisation core on problems with a known optimum, the stability
constraints against the analytic condition, the unrolled objective against the exact
simulation, bad input, interruption, and (slow) an end-to-end tuning run."""

from __future__ import annotations

import io
import math
import os
import signal

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vrs_symbolic.cli import main as vrs_main
from vrs_symbolic.params import ModuleGains, load_gains
from vrs_symbolic.tune import core
from vrs_symbolic.tune.design import _halton
from vrs_symbolic.tune.objective import CaseEvaluator, ObjectiveSpec, build_case, exact_case_cost
from vrs_symbolic.tune.stability import JURY_LABELS, jury_margins, linearised_step, stability_constraints
from vrs_symbolic.tune.tuner import parse_bounds, parse_params, prepare_tuning

# --------------------------------------------------------------------------------------------
# a problem with a known optimum: x_{k+1} = (a - b k) x_k, J = sum q x^2 + r (k x)^2
# --------------------------------------------------------------------------------------------

A, B = 1.2, 1.0


def lqr_gain(a: float, b: float, q: float, r: float) -> float:
    """Optimal static feedback of the scalar discrete LQR (the DARE's positive root)."""
    c = r - q * b**2 - a**2 * r
    P = (-c + math.sqrt(c**2 + 4 * b**2 * q * r)) / (2 * b**2)
    return a * b * P / (r + b**2 * P)


def scalar_loop_problem(weights=((1.0, 1.0),), *, lower=0.0, upper=5.0, aggregate="mean", horizon=200):
    """The tuner's core on the scalar loop, unrolled with mapaccum like the real objective."""
    x, k, q, r = ca.MX.sym("x"), ca.MX.sym("k"), ca.MX.sym("q"), ca.MX.sym("r")
    step = ca.Function("step", [x, k, q, r], [(A - B * k) * x, ca.vertcat(ca.sqrt(q) * x, ca.sqrt(r) * k * x)])
    acc = step.mapaccum("loop", horizon)
    kk = ca.MX.sym("k")
    rows, costs = [], []
    for q_, r_ in weights:
        _, res = acc(1.0, kk, q_, r_)  # residuals of x_0 = 1, x_1, ... x_{K-1}
        res = ca.vec(res)
        rows.append(res.T)
        costs.append(ca.sumsqr(res))
    cost_fn = ca.Function("costs", [kk], [ca.vertcat(*costs)])
    res_fn = ca.Function("residuals", [kk], [ca.vertcat(*rows)])
    g_fn = ca.Function("stable", [kk], [1 - (A - B * kk) ** 2])  # |closed-loop pole| < 1
    return core.Problem.from_casadi(cost_fn, ["k"], [lower], [upper], residuals=res_fn, constraints=g_fn,
                                    constraint_labels=["|a - b k| < 1"], aggregate=aggregate)


@pytest.mark.parametrize("method, barrier", [("ipopt", "adaptive"), ("ipopt", "monotone"), ("cma", "adaptive")])
def test_known_optimum_scalar_lqr(method, barrier):
    problem = scalar_loop_problem()
    x0 = core.project_into_feasible(problem, [0.0], margin=1e-3)  # k = 0 is unstable (a = 1.2)
    assert problem.is_feasible(x0) and abs(A - B * x0[0]) < 1
    res = core.minimize(problem, x0, core.strategy(method, max_iter=200, sigma0=0.3, barrier=barrier))
    assert res.x[0] == pytest.approx(lqr_gain(A, B, 1.0, 1.0), abs=2e-4)
    assert res.value <= res.value0


@pytest.mark.slow
def test_known_optimum_lbfgs_and_worst_case():
    # L-BFGS instead of Gauss-Newton, same optimum
    problem = scalar_loop_problem()
    x0 = core.project_into_feasible(problem, [0.0], margin=1e-3)
    res = core.minimize(problem, x0, core.Ipopt(hessian="limited-memory"))
    assert res.x[0] == pytest.approx(lqr_gain(A, B, 1.0, 1.0), abs=2e-4)
    # worst case of two weightings: the optimum lies between the two LQR gains, where the
    # two costs are equal or at the minimiser of the larger one
    problem = scalar_loop_problem(((1.0, 1.0), (1.0, 4.0)), aggregate="max")
    res = core.minimize(problem, core.project_into_feasible(problem, [0.0], margin=1e-3), core.Ipopt())
    grid = np.linspace(0.25, 1.5, 5001)
    worst = [max(problem.costs([k])) for k in grid]
    assert res.x[0] == pytest.approx(grid[int(np.argmin(worst))], abs=1e-3)


def double_well_problem():
    """f(x) = (x^2 - 1)^2 + 0.3 x on [-2, 2], |x| < 1.8: a local minimum near 0.96, the global one near -1.04."""
    x = ca.MX.sym("x")
    f = ca.Function("costs", [x], [(x**2 - 1) ** 2 + 0.3 * x])
    g = ca.Function("g", [x], [1.8**2 - x**2])
    return core.Problem.from_casadi(f, ["x"], [-2.0], [2.0], constraints=g, constraint_labels=["|x| < 1.8"])


def test_start_design_is_deterministic_and_feasible():
    problem = double_well_problem()
    d1 = core.start_design(problem, [0.9], 16, 2.5)
    d2 = core.start_design(problem, [0.9], 16, 2.5)
    assert np.array_equal(d1, d2) and 0 < len(d1) <= 16
    assert all(problem.is_feasible(p) for p in d1)
    assert core.start_design(problem, [0.9], 0, 1.0).shape == (0, 1)
    u = _halton(4, 2)
    assert np.allclose(u[:, 0], [0.5, 0.25, 0.75, 0.125]) and np.allclose(u[:, 1], [1 / 3, 2 / 3, 1 / 9, 4 / 9])


def test_multistart_design_escapes_a_local_minimum():
    problem = double_well_problem()
    single = core.minimize(problem, [0.9], core.Ipopt())
    assert single.x[0] == pytest.approx(0.96, abs=0.02)  # the local minimum next to the start
    multi = core.minimize(problem, [0.9], core.Ipopt(n_starts=8, start_radius=2.5))
    assert multi.x[0] == pytest.approx(-1.04, abs=0.02) and multi.value < single.value
    assert multi.status.startswith("multi-start") and multi.n_evaluations > single.n_evaluations
    # the design's evaluations are in the history, from the same clock
    assert multi.history[0][1] == 1 and multi.history[-1][2] == pytest.approx(multi.value)


def test_multistart_design_on_costs_many_is_the_serial_result():
    import dataclasses

    problem = double_well_problem()
    batches = []

    def costs_many(points):  # as an executor would: all the design at once, in order
        batches.append(len(points))
        return [problem.costs(p) for p in points]

    serial = core.minimize(problem, [0.9], core.Ipopt(n_starts=8, start_radius=2.5))
    many = core.minimize(dataclasses.replace(problem, costs_many=costs_many), [0.9],
                         core.Ipopt(n_starts=8, start_radius=2.5))
    assert batches == [len(core.start_design(problem, [0.9], 8, 2.5))]
    assert np.array_equal(many.x, serial.x) and many.n_evaluations == serial.n_evaluations
    assert [h[2] for h in many.history] == [h[2] for h in serial.history]


@pytest.mark.slow
def test_tuner_multistart_on_two_worker_processes_equals_serial():
    from vrs_symbolic.tune.tuner import run_tuning

    setup = prepare_tuning(["exp1"], "K_x,K_y,K_th", spec=ObjectiveSpec(horizon_s=8.0))
    kw = dict(method="ipopt", max_iter=3, n_starts=4, start_radius=0.3, progress=False, evaluate_exact=False)
    serial = run_tuning(setup, **kw)
    parallel = run_tuning(setup, workers=2, **kw)
    assert np.array_equal(serial.optimization.x, parallel.optimization.x)
    assert [h[2] for h in serial.optimization.history] == [h[2] for h in parallel.optimization.history]


def test_bounds_excluding_every_stable_gain_scalar():
    problem = scalar_loop_problem(lower=0.0, upper=0.1)  # |1.2 - k| >= 1.1 on the box
    with pytest.raises(core.InfeasibleBoundsError, match="exclude every stable"):
        core.project_into_feasible(problem, [0.0])
    with pytest.raises(core.InfeasibleBoundsError):
        core.minimize(problem, [0.05])


def test_stop_request_keeps_best():
    problem = scalar_loop_problem()
    x0 = core.project_into_feasible(problem, [0.0], margin=1e-3)
    stop = core.StopRequest()

    class StopAfterTwo(core.Progress):
        def update(self, iteration, *a, **k):
            if iteration >= 2:
                stop.request("interrupted (test)")

    res = core.minimize(problem, x0, core.Ipopt(), progress=StopAfterTwo("ipopt", enabled=False), stop=stop)
    assert res.interrupted and res.iterations <= 3
    assert problem.is_feasible(res.x) and res.value <= res.value0


@pytest.mark.parametrize("before", [signal.default_int_handler, signal.SIG_IGN])
def test_first_ctrl_c_becomes_a_stop_request(before):
    # the handler in force before (default, or SIG_IGN under nohup / a background job) comes back
    outer = signal.signal(signal.SIGINT, before)
    try:
        stop = core.StopRequest()
        with core.interrupt_to_stop(stop, stream=io.StringIO()):
            os.kill(os.getpid(), signal.SIGINT)
            assert stop.requested  # the handler ran, no KeyboardInterrupt
        assert signal.getsignal(signal.SIGINT) is before
    finally:
        signal.signal(signal.SIGINT, outer)


# --------------------------------------------------------------------------------------------
# stability constraints
# --------------------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_jury_margins_decide_schur_stability(coeffs):
    a2, a1, a0 = coeffs
    companion = np.array([[-a2, -a1, -a0], [1, 0, 0], [0, 1, 0]])
    rho = max(abs(np.roots([1, a2, a1, a0])))
    margins = jury_margins(companion)
    if abs(rho - 1) > 1e-6:
        assert bool(np.all(margins > 0)) == (rho < 1)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.05, 8), st.floats(0.05, 8), st.floats(0.05, 8), st.floats(0.5, 20))
def test_constraints_match_the_analytic_straight_line_condition(K_x, K_y, K_th, v):
    T = 0.1
    A_fn, _ = linearised_step()
    A_d = np.array(A_fn([v, 0.0], [K_x, K_y, K_th], T))
    stable = (K_x * T < 2) and (v * T < min(2 * K_th / K_y, 2 / K_th))
    margins = jury_margins(A_d)
    if min(abs(v * T - 2 * K_th / K_y), abs(v * T - 2 / K_th), abs(K_x * T - 2)) > 1e-3:
        assert bool(np.all(margins > 0)) == stable


def _pose_based_linearised_step(substeps: int = 10) -> ca.Function:
    """An independent construction of the linearised one-period map, as a reference.

    Not the derived error model of the library's map: the module at the origin, the reference
    pose q_r = e (so that ``pose_error(q, q_r) = e``), the law eq (21) evaluated once and held
    (ZOH), both unicycles (eq (15)) integrated over T with RK4 substeps, the error eq (17) at
    the end, and its Jacobian at e = 0.
    """
    from vrs_symbolic.symbolic.backstepping import kinematic_law, pose_error
    from vrs_symbolic.symbolic.module import kinematics, rk4_step_function

    q, V = ca.SX.sym("q", 3), ca.SX.sym("V", 2)
    rk4 = rk4_step_function(ca.Function("unicycle", [q, V], [kinematics(q, V)]), "unicycle_rk4")
    e, V_r, k, T = ca.SX.sym("e", 3), ca.SX.sym("V_r", 2), ca.SX.sym("gains", 3), ca.SX.sym("T")
    q_mod, q_ref = ca.SX.zeros(3), e
    V_c = kinematic_law(pose_error(q_mod, q_ref, wrap=False), V_r, k[0], k[1], k[2])
    h = T / substeps
    for _ in range(int(substeps)):
        q_mod = rk4(q_mod, V_c, h)
        q_ref = rk4(q_ref, V_r, h)
    e_next = pose_error(q_mod, q_ref, wrap=False)
    A = ca.substitute(ca.jacobian(e_next, e), e, ca.DM.zeros(3))
    return ca.Function("pose_based_linearised_error_step", [V_r, k, T], [A], ["V_r", "gains", "T"], ["A_d"])


def test_tuner_linearisation_is_the_verifiers_and_matches_a_pose_based_construction():
    from vrs_symbolic.tune.stability import LINEARISATION_SOURCE
    from vrs_symbolic.verify import linearised_step_function

    A_fn, source = linearised_step()
    assert source == LINEARISATION_SOURCE == "vrs_symbolic.verify.linearised_step_function"
    f_v = linearised_step_function()
    f_ref = _pose_based_linearised_step()
    for V_r, k in (([5.0, 0.0], [0.6, 3.2, 0.8]), ([12.0, 0.7], [1.3, 1.4, 1.1]), ([1.0, -1.0], [9.0, 40.0, 9.0])):
        A_tuner = np.array(A_fn(V_r, k, 0.1))
        assert np.array_equal(A_tuner, np.array(f_v(V_r, k, 0.1)[0]))  # one map, not two
        assert np.allclose(A_tuner, np.array(f_ref(V_r, k, 0.1)), atol=1e-8)


def test_sliding_mode_conditions_only_when_tuned():
    g = ca.SX.sym("g", ModuleGains.size())
    from vrs_symbolic.tune.stability import StabilitySpec

    spec = [StabilitySpec("s", 0.1, 5.0)]
    _, labels, _ = stability_constraints(g, spec, ["K_x", "K_y", "K_th"])
    assert len(labels) == 6 * len(spec[0].points()) and all("Jury" in lab for lab in labels)
    _, labels, _ = stability_constraints(g, spec, ["gamma", "k_s0"])
    assert sorted(lab.split(": ")[1].split(" (")[0] for lab in labels) == [
        "boundary layer gamma T / eps_v < 2", "boundary layer gamma T / eps_w < 2", "sliding surface k_s0 T < 2"]
    assert len(JURY_LABELS) == 6


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------


def test_unknown_parameter_names_list_the_known_ones():
    # the messages name the argument (params) and the offending value
    with pytest.raises(ValueError, match="^params: unknown gain name.*K_zz.*K_x, K_y, K_th, k_s0, k_s1, gamma, eps_v, eps_w"):
        parse_params("K_x,K_zz")
    with pytest.raises(ValueError, match="^params: repeated gain name.* K_x"):
        parse_params("K_x,K_x")
    with pytest.raises(ValueError, match="^params: no gain named in ''"):
        parse_params("")
    assert parse_params("K_x, K_th") == ("K_x", "K_th")


def test_bounds_parsing():
    b = parse_bounds("K_th=0.1:3", ("K_x", "K_th"))
    assert b["K_th"] == (0.1, 3.0) and b["K_x"][0] > 0
    for bad, shown in (("K_th=3:0.1", "3.0:0.1"), ("K_th=0:1", "0.0:1.0"), ("K_y=1:2", "'K_y'"),
                       ("K_th:1", "'K_th:1'"), ("K_th=a:b", "'K_th=a:b'")):
        with pytest.raises(ValueError, match="^bounds: ") as exc:
            parse_bounds(bad, ("K_x", "K_th"))
        assert shown in str(exc.value)


def test_empty_scenario_list():
    with pytest.raises(ValueError, match=r"^scenarios: no scenario given \(got \[\]\)"):
        prepare_tuning([], "K_x")


def test_vrs_only_scenario_is_refused():
    with pytest.raises(ValueError, match="no formation"):
        prepare_tuning(["fig6"], "K_x,K_y,K_th")


@pytest.mark.slow
def test_bounds_excluding_every_stable_gain_fig9():
    # K_th <= 0.1 with K_y >= 5: v_r T < 2 K_th / K_y <= 0.04 cannot hold at fig9's 13 m/s, T = 0.1 s
    with pytest.raises(core.InfeasibleBoundsError, match="exclude every stable gain") as info:
        prepare_tuning(["fig9"], "K_x,K_y,K_th", bounds="K_th=0.01:0.1,K_y=5:50")
    assert "fig9" in str(info.value) and "2 K_th / K_y" in str(info.value)


@pytest.mark.slow
def test_cli_bad_input_exits_2(capsys):
    assert vrs_main(["tune", "--params", "K_x"]) == 2
    assert "no scenario given" in capsys.readouterr().err
    assert vrs_main(["tune", "--scenario", "fig9", "--params", "K_q"]) == 2
    assert "known ModuleGains fields" in capsys.readouterr().err
    assert vrs_main(["tune", "--scenario", "nope", "--params", "K_x"]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert vrs_main(["tune", "--scenario", "fig9", "--bounds", "K_th=0.01:0.1,K_y=5:50"]) == 2
    assert "exclude every stable gain" in capsys.readouterr().err
    assert vrs_main(["tune", "--scenario", "fig9", "--starts", "-1"]) == 2
    assert "--starts" in capsys.readouterr().err
    assert vrs_main(["tune", "--scenario", "fig9", "--sensitivity-window", "-1"]) == 2
    assert "--sensitivity-window" in capsys.readouterr().err  # the library names the argument, the CLI the flag
    with pytest.raises(SystemExit) as exc:
        vrs_main(["tune", "--scenario", "fig9", "--barrier", "steep"])
    assert exc.value.code == 2 and "--barrier" in capsys.readouterr().err


def test_minimize_rejects_bad_barrier_options():
    problem = scalar_loop_problem()
    x0 = core.project_into_feasible(problem, [0.0], margin=1e-3)
    with pytest.raises(ValueError, match="^barrier: expected .*, got 'steep'"):
        core.minimize(problem, x0, core.Ipopt(barrier="steep"))
    with pytest.raises(ValueError, match="mu_init"):
        core.minimize(problem, x0, core.Ipopt(mu_init=0.0))


# --------------------------------------------------------------------------------------------
# the unrolled objective
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario, links, linked", [("fig10", None, True), ("fig10", False, False),
                                                    ("fig9", None, False), ("exp1", None, True)])
def test_unrolled_objective_equals_exact_simulation(scenario, links, linked):
    """With the scenario's own plant rate and the exact sgn, the unrolled loop is the simulator:
    linked where the scenario runs its formation's links (cross9, parallel2), unlinked otherwise."""
    from vrs_symbolic.sim import simulate

    case = build_case(scenario, links=links)
    assert case.linked is linked
    spec = ObjectiveSpec(horizon_s=6.0, settle_s=1.0, substeps=None, sign_width=None)
    ev = CaseEvaluator(case, spec, ("K_x", "K_y", "K_th"), backend="vm", derivatives=False)
    gains = load_gains("paper").with_module_gains(K_x=1.0, K_y=1.5, K_th=1.2)
    result = simulate(case.scenario, gains=gains, seed=case.seed, links=links)
    assert (result.modules.links is not None) is linked  # the simulator ran the loop the case says
    g = gains.module.to_vector()
    assert ev.cost(g) == pytest.approx(exact_case_cost(result, case, spec)["J"], rel=1e-9)
    X, tau = ev.trajectory(g)
    K = ev.K
    np.testing.assert_allclose(X, result.modules.X[:K], rtol=0, atol=1e-9)
    np.testing.assert_allclose(tau, result.modules.logs["tau"][:K], rtol=0, atol=1e-9)


def test_the_unrolled_loop_of_a_linked_formation_feels_its_links():
    """fig10 linked and unlinked are different loops: the connector forces and the admittance
    move the modules (so the tuner tuning fig10 linked optimises something else than before)."""
    spec = ObjectiveSpec(horizon_s=15.0, settle_s=1.0, substeps=None, sign_width=None)
    g = load_gains("paper").module.to_vector()
    evs = {links: CaseEvaluator(build_case("fig10", links=links), spec, ("K_x",), backend="vm", derivatives=False)
           for links in (None, False)}
    (X_linked, _), (X_free, _) = (evs[k].trajectory(g) for k in (None, False))
    assert np.max(np.abs(X_linked[..., :2] - X_free[..., :2])) > 1e-3  # metres: more than rounding
    assert evs[None].cost(g) != pytest.approx(evs[False].cost(g), rel=1e-6)


def test_unrolled_controller_state_follows_the_controllers_layout():
    """The unrolled loop carries the controller state of the strategy's layout (a controller with
    one more state entry: its trajectory is still the simulator's), never a fixed size."""
    from dataclasses import dataclass
    from typing import ClassVar

    from vrs_symbolic.sim.modules import LoopParameters, simulate_modules
    from vrs_symbolic.symbolic.controllers import STEP_INPUTS, STEP_OUTPUTS, LawOptions, PaperController
    from vrs_symbolic.symbolic.layouts import ASMC_STATE, Layout
    from vrs_symbolic.symbolic.unrolled import unrolled_function

    @dataclass(frozen=True)
    class WithClock(PaperController):
        """The paper's controller with an extra state entry: the time since the start."""

        state: ClassVar[Layout] = Layout("ctrl_state", ASMC_STATE.entries + ("clock",))

        def step_function(self, resolution="exact", mapping="model", sign_width=None):
            inner = super().step_function(resolution, mapping, sign_width)
            ins = [ca.MX.sym(inner.name_in(i), inner.sparsity_in(i)) for i in range(inner.n_in())]
            cs = ca.MX.sym("ctrl_state", self.state.size)
            ins[STEP_INPUTS.index("ctrl_state")] = cs[:ASMC_STATE.size]
            out = list(inner(*ins))
            dt = ins[STEP_INPUTS.index("dt")]
            out[1] = ca.vertcat(out[1], cs[ASMC_STATE.size] + dt)
            ins[STEP_INPUTS.index("ctrl_state")] = cs
            return ca.Function("with_clock_step", ins, out, list(STEP_INPUTS), list(STEP_OUTPUTS))

    options = LawOptions(controller=WithClock())
    case = build_case("exp1", links=False)
    K, N = 20, case.n_modules
    cost, _ = unrolled_function(N, K, (0,), options, 10, "squared")
    assert cost.size1_in(cost.index_in("C0")) == ASMC_STATE.size + 1
    assert unrolled_function(N, K, (0,), LawOptions(), 10)[0].size1_in(cost.index_in("C0")) == ASMC_STATE.size
    gs = case.gains
    X0 = case.X0.T
    R0 = np.zeros((2, N))
    R0[0] = case.vrs_pose[0, 2]

    def cols(a):
        return a[:K].transpose(1, 2, 0).reshape(-1, K)

    out = cost(g=gs.module.K_x, gains=gs.module.to_vector(), X0=X0, C0=np.zeros((8, N)), R0=R0,
               q_F=case.vrs_pose[:K].T, V_F=case.vrs_velocity[:K].T, noise=cols(case.noise), plant=cols(case.plant),
               w=np.ones((1, K)) / K, w_rate=np.zeros((1, K)), slots=case.slots, model=gs.model.to_vector(),
               admittance=gs.admittance.to_vector(), dt=case.dt, loss_par=[1.0, 0.0, 0.0])
    sim = simulate_modules(case.vrs_pose[:K], case.vrs_velocity[:K], case.slots, case.X0,
                           LoopParameters.from_gain_set(gs), dt=case.dt, substeps=10, options=options,
                           noise=case.noise[:K], plant=None, resistance_scale=None, backend="vm")
    assert sim.C.shape[2] == 8 and sim.C[-1, 0, -1] == pytest.approx((K - 1) * case.dt)  # the clock ran
    np.testing.assert_allclose(np.array(out["X"]).T.reshape(K, N, -1), sim.X, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="tuned"):
        unrolled_function(N, K, (99,), options, 10)
    with pytest.raises(ValueError, match="loss"):
        unrolled_function(N, K, (0,), options, 10, "cubic")
    with pytest.raises(TypeError, match="options"):
        unrolled_function(N, K, (0,), "paper", 10)


def test_unrolled_objective_reads_the_sensor_errors_as_the_simulator_does():
    """Pose and velocity read with errors (no latency): the unrolled loop is still the simulator."""
    from vrs_symbolic.scenarios import SensorModel, load_scenario
    from vrs_symbolic.sim import simulate

    sc = load_scenario("exp1-sensors").replace(sensors=SensorModel(position_sigma_m=0.05, outlier_probability=0.05,
                                                                   outlier_sigma_m=0.3, heading_sigma_rad=0.02,
                                                                   speed_sigma_mps=0.02))
    case = build_case(sc)
    assert np.any(case.noise[..., :3])  # the position and heading errors are in the loop's input
    assert case.linked  # exp1's pair runs linked
    spec = ObjectiveSpec(horizon_s=6.0, settle_s=1.0, substeps=None, sign_width=None)
    ev = CaseEvaluator(case, spec, ("K_x", "K_y", "K_th"), backend="vm", derivatives=False)
    gains = load_gains("paper").with_module_gains(K_x=1.0, K_y=1.5, K_th=1.2)
    result = simulate(case.scenario, gains=gains, seed=case.seed)
    assert ev.cost(gains.module.to_vector()) == pytest.approx(exact_case_cost(result, case, spec)["J"], rel=1e-9)


def test_the_tuner_refuses_a_measurement_latency():
    with pytest.raises(ValueError, match="latency"):
        build_case("exp1-sensors")  # one period of latency


def test_sensitivities_match_finite_differences():
    case = build_case("exp1")
    spec = ObjectiveSpec(horizon_s=8.0, settle_s=1.0, w_effort=0.1, w_rate=0.01, sensitivity_window_s=None)
    ev = CaseEvaluator(case, spec, ("K_x", "K_y", "gamma"), backend="vm")
    g = case.gains.module.to_vector()
    J, grad, H = ev.sensitivities(g)
    assert J == pytest.approx(ev.cost(g), rel=1e-12)
    for j, i in enumerate(ev.tuned_index):
        h = 1e-6 * g[i]
        e = np.zeros_like(g)
        e[i] = h
        fd = (ev.cost(g + e) - ev.cost(g - e)) / (2 * h)
        assert grad[j] == pytest.approx(fd, rel=1e-4, abs=1e-9)
    assert np.allclose(H, H.T) and np.min(np.linalg.eigvalsh(H)) >= -1e-12 * np.max(np.abs(H))


def test_truncated_sensitivities():
    """Windows: J stays exact; a window past the horizon is the exact gradient; windows of one
    control step hold every state, so with no effort terms nothing depends on the gains."""
    case = build_case("exp1")
    params = ("K_x", "K_y", "K_th")
    g = case.gains.module.to_vector()

    def sens(**kw):
        spec = ObjectiveSpec(horizon_s=6.0, settle_s=1.0, **kw)
        return CaseEvaluator(case, spec, params, backend="vm").sensitivities(g), CaseEvaluator(
            case, spec, params, backend="vm", derivatives=False).cost(g)

    (J0, grad0, H0), cost0 = sens(sensitivity_window_s=None)
    (J1, grad1, H1), _ = sens(sensitivity_window_s=100.0)
    np.testing.assert_allclose(grad1, grad0, rtol=1e-12, atol=0)
    np.testing.assert_allclose(H1, H0, rtol=1e-12, atol=0)
    (J2, grad2, _), _ = sens(sensitivity_window_s=2.0)
    assert J2 == pytest.approx(cost0, rel=1e-12) and J0 == pytest.approx(cost0, rel=1e-12)
    assert np.linalg.norm(grad2 - grad0) > 1e-6 * np.linalg.norm(grad0)  # the window does cut something
    ev = CaseEvaluator(case, ObjectiveSpec(horizon_s=6.0, settle_s=1.0, sensitivity_window_s=None), params, backend="vm")
    ev.set_sensitivity_window(2.0)  # the same compiled loop with other windows
    np.testing.assert_allclose(ev.sensitivities(g)[1], grad2, rtol=1e-12, atol=0)
    ev.set_sensitivity_window(None)
    np.testing.assert_allclose(ev.sensitivities(g)[1], grad0, rtol=1e-12, atol=0)
    (J3, grad3, H3), cost3 = sens(sensitivity_window_s=case.dt, w_effort=0.0, w_rate=0.0)
    assert J3 == pytest.approx(cost3, rel=1e-12)
    assert np.all(grad3 == 0.0) and np.all(H3 == 0.0)
    with pytest.raises(ValueError, match="sensitivity_window_s"):
        ObjectiveSpec(sensitivity_window_s=-1.0)
    with pytest.raises(ValueError, match="sensitivity_window_s"):
        ObjectiveSpec(sensitivity_window_s=math.inf)
    keep = ObjectiveSpec(sensitivity_window_s=0.3).sensitivity_keep(0.1, 7)
    assert keep.tolist() == [[1, 1, 0, 1, 1, 0, 1]]


def test_start_is_projected_into_the_stable_set():
    setup = prepare_tuning(["fig9"], "K_x,K_y,K_th", spec=ObjectiveSpec(horizon_s=10.0), backend="vm")
    # the paper's gains sit on fig9's stability edge (2 K_th/K_y = 0.5 < v_r T = 1.33)
    assert not setup.problem.is_feasible(setup.theta_initial)
    assert setup.problem.is_feasible(setup.theta_start)
    g = setup.gains_dict(setup.theta_start)
    a = setup.stability[0].v_max * setup.stability[0].dt
    assert a < 2 * g["K_th"] / g["K_y"] and a < 2 / g["K_th"]


# --------------------------------------------------------------------------------------------
# end to end
# --------------------------------------------------------------------------------------------


def test_report_rows():
    from vrs_symbolic.tune.evaluate import evaluate_case, format_rows_markdown, tuning_report_rows

    paper = load_gains("paper")
    tuned = paper.with_module_gains(K_x=1.0, K_y=1.5, K_th=1.0)
    rows = tuning_report_rows(paper, tuned, ["exp1"], ["fig10-arrow3"])
    assert [r.role for r in rows] == ["train", "held-out"]
    assert [r.case for r in rows] == ["exp1", "fig10-arrow3"]
    for r in rows:  # the row says what the two exact runs say
        for gains, err, diverged in ((paper, r.paper, r.paper_diverged), (tuned, r.tuned, r.tuned_diverged)):
            m = evaluate_case(r.case, gains)
            assert err == pytest.approx(m["mean_pos_err_after_5s_m"], abs=0) and diverged == m["diverged"]
        assert r.no_worse == ((not r.tuned_diverged) and (r.paper_diverged or r.tuned <= r.paper + 1e-12))
    assert rows[0].to_dict()["case"] == "exp1"
    assert "| exp1 | train |" in format_rows_markdown(rows)


@pytest.mark.slow
@pytest.mark.parametrize("method, extra", [("ipopt", ["--barrier", "monotone", "--sensitivity-window", "3"]),
                                           ("ipopt", ["--sensitivity-window", "0"]), ("cma", [])])
def test_cli_tunes_and_writes_provenance(tmp_path, method, extra, capsys):
    out = tmp_path / "tuned.toml"
    rc = vrs_main(["tune", "--scenario", "exp1", "--params", "K_x,K_y,K_th", "--horizon", "20", "--method", method,
                   "--max-iter", "15", "--no-heldout", "--no-progress", "--allow-unverified", "--file", str(out), *extra])
    assert rc == 0, capsys.readouterr().err  # a failed vrs verify is tested in test_robust_tune.py
    gs = load_gains(out)
    prov = gs.provenance
    for key in ("method", "params", "cases", "seeds", "objective", "w_effort", "w_rate", "objective_before",
                "objective_after", "objective_before_exact", "objective_after_exact", "versions", "bounds",
                "verification"):
        assert key in prov
    assert prov["method"] == method and prov["cases"] == ["exp1"]
    if method == "ipopt":
        assert prov["ipopt_barrier"] == ("monotone" if "monotone" in extra else "adaptive")
        assert prov["sensitivity_window_s"] == (3.0 if "3" in extra else "none (exact gradient)")
    assert prov["objective_after"] <= prov["objective_before"]
    assert prov["objective_after_exact"] <= prov["objective_before_exact"] * 1.01
    assert gs.module.K_x != load_gains("paper").module.K_x


def test_error_breakdown_agrees_with_the_metrics():
    from vrs_symbolic.tune.evaluate import error_breakdown, error_breakdown_markdown, evaluate_case

    paper = load_gains("paper")
    b = error_breakdown("exp1", paper, window_s=10.0)
    m = evaluate_case("exp1", paper)
    # the peak lies in the window; the mean recomputed from the window split is the metrics' mean
    assert b["t_peak_s"] >= 5.0 and b["peak_m"] == m["max_pos_err_after_5s_m"]
    # the window's share of the error and the mean outside it recombine into the mean
    st, se = b["window_share_of_time"], b["window_share_of_error"]
    assert 0 < st < 1 and 0 < se < 1 and b["torque_saturation_fraction"] == m["torque_saturation_fraction"]
    assert (1 - se) * b["mean_pos_err_after_5s_m"] == pytest.approx((1 - st) * b["mean_outside_window_m"], rel=1e-9)
    assert error_breakdown("fig9", paper) == {"diverged": True}
    with pytest.raises(ValueError, match="window_s"):
        error_breakdown("exp1", paper, window_s=0.0)
    assert error_breakdown_markdown("no-such-scenario") == ""


def test_unrolled_objective_with_the_robust_layer_equals_exact_simulation():
    """A [robust] gain set (per-channel gains, the disturbance observer) tunes the loop it runs:
    the unrolled objective takes the controller's layout and parameters, robust entries included."""
    from vrs_symbolic.sim import simulate

    robust = load_gains("paper-robust")
    assert robust.robust_options.any
    case = build_case("exp2", gains=robust)
    spec = ObjectiveSpec(horizon_s=6.0, settle_s=1.0, substeps=None, sign_width=None)
    ev = CaseEvaluator(case, spec, ("K_x", "K_y", "K_th"), backend="vm", derivatives=False)
    gains = robust.with_module_gains(K_x=1.0, K_y=1.5, K_th=1.2)
    result = simulate(case.scenario, gains=gains, seed=case.seed)
    g = gains.module.to_vector()
    assert ev.cost(g) == pytest.approx(exact_case_cost(result, case, spec)["J"], rel=1e-9)
    X, tau = ev.trajectory(g)
    np.testing.assert_allclose(X, result.modules.X[:ev.K], rtol=0, atol=1e-9)
    np.testing.assert_allclose(tau, result.modules.logs["tau"][:ev.K], rtol=0, atol=1e-9)


def test_run_tuning_takes_a_strategy_object_as_its_name_and_keywords():
    """``run_tuning(setup, method=Cma(...))`` is the run of ``method="cma"`` with the same options; a
    strategy with options beside it, or an object that is no strategy, is refused by name."""
    from vrs_symbolic.tune.tuner import run_tuning

    setup = prepare_tuning(["exp1"], "K_x", spec=ObjectiveSpec(horizon_s=8.0))
    kw = dict(progress=False, evaluate_exact=False)
    by_name = run_tuning(setup, method="cma", max_iter=2, popsize=4, seed=3, **kw)
    by_object = run_tuning(setup, method=core.Cma(max_iter=2, popsize=4, seed=3), **kw)
    assert np.array_equal(by_name.optimization.x, by_object.optimization.x)
    assert by_name.optimization.n_evaluations == by_object.optimization.n_evaluations
    with pytest.raises(ValueError, match="method: a Cma strategy carries its own options; max_iter given beside it"):
        run_tuning(setup, method=core.Cma(max_iter=2), max_iter=5, **kw)
    with pytest.raises(TypeError, match="method: expected an Ipopt"):
        run_tuning(setup, method=3, **kw)
