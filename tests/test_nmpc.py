"""The per-module tracking NMPC (issue 27 item 3): its model, its OCP, its warm start, its strategy in the loop."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from vrs_symbolic.param_blocks import ModelParams, NmpcGains, NmpcOptions, ParamError
from vrs_symbolic.symbolic.module import module_ode_function, zoh_integrator_function
from vrs_symbolic.symbolic.nmpc import (decision_layout, interval_function, nmpc_solver, nmpc_state_layout,
                                        nmpc_step_function, parameter_layout, torque_bounds, warm_start_function)

MODEL = ModelParams()
DT = 0.1
OPTIONS = NmpcOptions(horizon=10, substeps=4, max_iter=10)


def fine_plant():
    """A second integrator of eqs (15)-(16): the module ODE, 200 RK4 steps per period (the NMPC uses 4)."""
    return zoh_integrator_function(module_ode_function(), 200, "fine_plant")


def straight_line_run(start, periods=60, model=MODEL, options=OPTIONS):
    """The NMPC closed on the model integrated by :func:`fine_plant`, tracking x = t, y = 0 at 1 m/s."""
    step, plant = nmpc_step_function(options), fine_plant()
    C = np.zeros(nmpc_state_layout(options).size)
    x = np.asarray(start, float)
    errors, torques = [], []
    for k in range(periods):
        q_r, V_r = np.array([k * DT, 0.0, 0.0]), np.array([1.0, 0.0])
        errors.append(math.hypot(x[0] - q_r[0], x[1] - q_r[1]))
        out = step(x[:3], x[3:], q_r, V_r, C, NmpcGains().to_vector(), model.to_vector(), DT)
        tau, C = np.array(out[0]).ravel(), np.array(out[1]).ravel()
        torques.append(tau)
        x = np.array(plant(x, tau, model.to_vector(), DT)).ravel()
    return np.array(errors), np.array(torques), x


def test_interval_matches_a_second_integrator():
    # the OCP's RK4 steps per period against 200 steps of module_ode (a different Function of eqs (15)-(16)):
    # the yaw rate crosses the tanh(omega / w_smooth) layer of fbar, where 4 steps are off by a few mrad/s
    x, u = np.array([1.0, -2.0, 0.4, 0.8, 0.3]), np.array([3.0, 5.0])
    b = np.array(fine_plant()(x, u, MODEL.to_vector(), DT)).ravel()
    err = {m: np.max(np.abs(np.array(interval_function(m)(x, u, MODEL.to_vector(), DT)).ravel() - b)) for m in (4, 16)}
    assert err[4] < 5e-3 and err[16] < 1e-5


def test_converges_to_a_straight_line_from_an_offset_start():
    errors, torques, x = straight_line_run([0.0, 0.5, 0.3, 0.0, 0.0])
    assert errors[0] == pytest.approx(0.5)
    assert errors[20] < 0.05 * errors[0] and errors[-1] < 1e-3  # converges
    assert np.all(np.diff(errors[10:]) < 1e-6) or errors[-1] < 1e-4
    # steady state: the torque that holds 1 m/s on the model, closed form (omega = 0, tau_l = tau_r):
    # (tau_l + tau_r) / r = mu_roll m g tanh(v / v_smooth) + c_v v
    m = MODEL
    tau_ss = m.r * (m.mu_roll * m.m * m.g * math.tanh(1.0 / m.v_smooth) + m.c_v * 1.0) / 2
    assert torques[-1] == pytest.approx([tau_ss, tau_ss], abs=1e-3)
    assert x[3] == pytest.approx(1.0, abs=1e-3) and x[4] == pytest.approx(0.0, abs=1e-3)


def test_torque_bounds_hold_and_act():
    model = MODEL.replace(tau_max=4.0)
    errors, torques, _ = straight_line_run([0.0, 1.0, 0.8, 0.0, 0.0], periods=40, model=model)
    assert np.max(np.abs(torques)) <= 4.0 + 1e-9
    assert np.max(np.abs(torques)) > 4.0 - 1e-6  # the bound is active at the start (it acts)
    assert errors[-1] < 0.2 * errors[0]


def _solve(solver, w0, lam0, P, tau_max):
    lbx, ubx = torque_bounds(OPTIONS, tau_max)
    sol = solver(x0=w0, p=P, lbx=lbx, ubx=ubx, lbg=0, ubg=0, lam_g0=lam0)
    return sol, solver.stats()


def test_warm_start_reduces_iterations():
    opts = NmpcOptions(horizon=10, substeps=4, max_iter=100)
    solver, ws, cl = nmpc_solver(opts), warm_start_function(opts), nmpc_state_layout(opts)
    mv, gains, V_r = MODEL.to_vector(), NmpcGains().to_vector(), np.array([1.0, 0.2])
    x0 = np.array([0.0, 0.4, 0.2, 0.5, 0.0])
    q_r = np.zeros(3)
    w0, lam0, tau_prev = ws(np.zeros(cl.size), x0, V_r, mv)
    P = np.concatenate([x0, q_r, V_r, np.ravel(tau_prev), gains, mv, [DT]])
    sol, st = _solve(solver, w0, lam0, P, MODEL.tau_max)
    assert st["success"]
    wl = decision_layout(opts)
    w = np.array(sol["x"]).ravel()
    # the next period: the state the solution predicts, the reference moved along
    x1 = w[wl.slice("X")][5:10]
    q_r1 = np.array([DT * V_r[0], 0.0, DT * V_r[1]])
    state = np.concatenate([[1.0], w[wl.slice("U")][:2], w, np.array(sol["lam_g"]).ravel()])
    assert state.size == cl.size
    P1 = P.copy()
    pl = parameter_layout()
    P1[pl.slice("x0")], P1[pl.slice("q_r")] = x1, q_r1
    w_warm, lam_warm, tau_w = ws(state, x1, V_r, mv)
    P1[pl.slice("tau_prev")] = np.ravel(tau_w)
    _, st_warm = _solve(solver, w_warm, lam_warm, P1, MODEL.tau_max)
    w_cold, lam_cold, _ = ws(np.zeros(cl.size), x1, V_r, mv)
    _, st_cold = _solve(solver, w_cold, lam_cold, P1, MODEL.tau_max)
    assert st_warm["success"] and st_cold["success"]
    assert st_warm["iter_count"] < st_cold["iter_count"]


def test_options_and_gain_table_are_checked():
    from vrs_symbolic.gain_set import GainSet

    with pytest.raises(ParamError, match="nmpc.horizon"):
        NmpcOptions(horizon=0)
    with pytest.raises(ParamError, match="nmpc.solver"):
        NmpcOptions(solver="qpoases")
    gs = GainSet.from_dict({"nmpc": {"horizon": 7, "w_pos": 3.0}})
    assert gs.nmpc_options.horizon == 7 and gs.nmpc.w_pos == 3.0 and gs.has_nmpc
    assert GainSet.from_dict(gs.to_dict()).nmpc_options == gs.nmpc_options
    with pytest.raises(ParamError, match=r"\[nmpc\].*w_bogus"):
        GainSet.from_dict({"nmpc": {"w_bogus": 1.0}}, source="x.toml")
    assert not GainSet().has_nmpc


def test_strategy_runs_fig10_linked_for_2_s():
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import simulate

    r = simulate("fig10", law="nmpc", duration_s=2.0, backend="vm")
    m = compute_metrics(r)
    assert r.modules.links is not None and not m["diverged"]
    assert m["config"]["readings"]["controller"] == "nmpc"
    assert m["link_force_max_n"] is not None and np.isfinite(m["link_force_max_n"])
    tau_max = r.gains.model.tau_max
    assert np.max(np.abs(r.modules.logs["tau"])) <= tau_max + 1e-9
    err = r.modules.position_error  # fig10's modules start on their slots, turned by up to 0.1 pi
    assert err.max() < 0.25  # an eighth of the cross's 2 m radius
    with pytest.raises(ValueError, match="law"):
        simulate("fig10", law="mpc", duration_s=1.0)


def test_step_is_a_casadi_function_of_the_controller_signature():
    from vrs_symbolic.symbolic.controllers import STEP_INPUTS, STEP_OUTPUTS, NmpcController

    f = NmpcController(OPTIONS).step_function()
    assert tuple(f.name_in()) == STEP_INPUTS and tuple(f.name_out()) == STEP_OUTPUTS
    assert f.size1_in(4) == nmpc_state_layout(OPTIONS).size
    assert isinstance(f, ca.Function)


def _computed(module_s, formation_p99_s, text_nmpc, instructions=None):
    from vrs_symbolic.param_blocks import NmpcOptions as Opts

    metrics = {"mean_pos_err_after_5s_m": 0.02, "max_pos_err_after_5s_m": 0.06, "link_force_max_n": 180.0,
               "diverged": False}
    paper = {"metrics": {**metrics, "mean_pos_err_after_5s_m": 0.04},
             "times": {"module_median_s": 5e-6, "module_p99_s": 1e-5, "formation_median_s": 5e-5,
                       "formation_p99_s": 1e-4, "n_modules": 9}}
    nmpc = {"metrics": metrics, "times": {"module_median_s": module_s, "module_p99_s": 2 * module_s,
                                          "formation_median_s": 9 * module_s, "formation_p99_s": formation_p99_s,
                                          "n_modules": 9}}
    return {"runs": {"fig10": {"paper law": paper, "NMPC": nmpc}}, "nmpc": Opts(),
            "footprint": {"paper law": {"text": 4096, "data": 0, "bss": 0}, "NMPC": {"text": text_nmpc, "data": 0, "bss": 0}},
            "instructions": instructions, "wall_s": 1.0}


def test_report_claim_row_follows_the_numbers():
    from vrs_symbolic.report.nmpc import nmpc_markdown

    text = nmpc_markdown(_computed(1e-3, 0.03, 200 * 1024))
    assert "| fig10 | NMPC | 0.02 |" in text and "200x the host time" in text and "50x the M4F .text" in text
    assert "**holds** relative" in text and "yet real-time feasible" in text and "tracks no worse than" in text
    counts = {"offset start": {"first": 3e7, "per_period": 2e7, "periods": 3},
              "on the reference": {"first": 3e7, "per_period": 5e6, "periods": 3}}
    over = nmpc_markdown(_computed(1e-3, 0.03, 200 * 1024, counts))
    assert "and not everywhere within budget" in over
    assert "offset start: about 179 ms" in over and "beyond the 10 Hz budget" in over  # 2e7 x 1.5 / 168 MHz
    assert "on the reference: about 44.6 ms" in over  # 5e6 x 1.5 / 168 MHz
    cheap = nmpc_markdown(_computed(2e-5, 0.001, 8 * 1024))
    assert "**does not hold**" in cheap


def test_replay_reproduces_the_run():
    from vrs_symbolic.report.nmpc import replay_step_times
    from vrs_symbolic.sim import simulate

    r = simulate("fig10", duration_s=1.0)
    times, worst = replay_step_times(r, repeat=1)
    assert times.shape == (r.modules.k_end, 9) and r.modules.k_end >= 10 and np.all(np.isfinite(times)) and worst == 0.0


def test_campaign_spec_takes_a_law():
    from vrs_symbolic.campaign.trials import CampaignSpec, campaign_setup

    spec = CampaignSpec(scenario="fig10", trials=2, law="nmpc")
    assert CampaignSpec.from_dict(spec.to_dict()) == spec and "law" in spec.trial_key
    assert "law" not in CampaignSpec(scenario="fig10", trials=2).to_dict()  # old campaign.json files read the same
    assert campaign_setup(spec).scenario.controller == "nmpc"
    with pytest.raises(ParamError, match="law"):
        CampaignSpec(scenario="fig10", trials=2, law="mpc")


@pytest.mark.slow
def test_generated_c_follows_the_casadi_step():
    # the exported C (the sqpmethod + qrqp solver inside), built by the host compiler, against the CasADi
    # step: three periods, each fed the state its own solution predicts (the harness's plant)
    from vrs_symbolic.codegen.nmpc_export import host_closed_loop
    from vrs_symbolic.sim.compiled import c_compiler

    if c_compiler() is None:
        pytest.skip("no C compiler")
    opts = NmpcOptions()
    step, cl = nmpc_step_function(opts), nmpc_state_layout(opts)
    x, C = np.array([0.0, 0.3, 0.2, 0.9, 0.0]), np.zeros(cl.size)
    for k in range(3):
        out = step(x[:3], x[3:], [k * DT, 0, 0], [1.0, 0.0], C, NmpcGains().to_vector(), MODEL.to_vector(), DT)
        tau, C = np.array(out[0]).ravel(), np.array(out[1]).ravel()
        x = C[cl.index("X1_x"):cl.index("X1_x") + 5]
    expected = np.concatenate([tau, x[:2]])
    assert np.max(np.abs(host_closed_loop(opts, 3, precision="double") - expected)) < 1e-5  # printed to 6 decimals
    assert np.max(np.abs(host_closed_loop(opts, 3, precision="float") - expected)) < 1e-3
