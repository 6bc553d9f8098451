"""The rate-aware kinematic layer (issue 12): gain file, symbolic pieces, the schedule and its certificate.

References are independent of the code under test: closed forms of the sampled lateral loop,
a hand-built linear map of the ASMC-lag inner loop, and the definitions of the limits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vrs_symbolic.params import (GainSet, ModelParams, ModuleGains, ParamError, PursuitGains, RateAwareGains,
                                 RateAwareOptions, load_gains, save_gains)
from vrs_symbolic.symbolic.controller import module_step_function
from vrs_symbolic.symbolic.controllers import IndividualPidController, LawOptions, PaperController
from vrs_symbolic.symbolic.layouts import ASMC_STATE
from vrs_symbolic.symbolic.pursuit import ppc_pid_step_function
from vrs_symbolic.verify.discrete import analytic_spectral_radius_straight
from vrs_symbolic.verify.schedule import (certify_schedule, closed_form_schedule_vT, derive_schedule,
                                          law_spectral_radius)

PAPER = ModuleGains()
RA = RateAwareGains()
T = 0.1


# ---- gain file ---------------------------------------------------------------------------------

def test_paper_gain_set_is_unchanged_by_the_new_table():
    gs = load_gains("paper")
    assert "rate_aware" not in gs.to_dict()
    # a [rate_aware] table that only spells out the defaults changes neither the file nor the digest
    spelled = {**gs.to_dict(), "rate_aware": {**RateAwareOptions().to_dict(), **RA.to_dict()}}
    assert GainSet.from_dict(spelled, source="spelled").digest() == gs.digest()
    switched = {**gs.to_dict(), "rate_aware": {"schedule": True}}
    assert GainSet.from_dict(switched, source="switched").digest() != gs.digest()
    assert not gs.rate_aware_options.any


def test_shipped_rate_aware_set_and_round_trip(tmp_path):
    gs = load_gains("paper-rate-aware")
    assert gs.module == ModuleGains()  # the paper's K_x, K_y, K_th (and ASMC gains)
    assert gs.rate_aware_options.schedule and gs.rate_aware_options.anti_windup
    save_gains(gs, tmp_path / "g.toml")
    back = load_gains(tmp_path / "g.toml")
    assert back.rate_aware == gs.rate_aware and back.rate_aware_options == gs.rate_aware_options


@pytest.mark.parametrize("table, name", [({"schedule": 1}, "schedule"), ({"rho_max": 1.0}, "rho_max"),
                                         ({"omega_c_max": -1.0}, "omega_c_max"), ({"nonsense": 1.0}, "nonsense")])
def test_bad_rate_aware_values_are_named(table, name):
    with pytest.raises(ParamError, match=name):
        GainSet.from_dict({"rate_aware": table}, source="x.toml")


def test_baseline_controller_refuses_module_options_but_takes_the_speed_cap():
    base = LawOptions(controller=IndividualPidController())
    with pytest.raises(ParamError, match="rate_aware"):
        base.with_rate_aware(RateAwareOptions(schedule=True))
    assert base.with_rate_aware(RateAwareOptions(speed_cap=True)) is base
    paper = LawOptions().with_rate_aware(RateAwareOptions(anti_windup=True, speed_cap=True))
    assert paper.controller == PaperController(rate_aware=RateAwareOptions(anti_windup=True))
    assert paper.controller.parameters.size == ModuleGains.size() + RateAwareGains.size()


# ---- symbolic pieces ---------------------------------------------------------------------------

def _step(options, q, V, q_r, V_r, cs, ra=RA):
    f = module_step_function(rate_aware=options)
    gains = np.concatenate([PAPER.to_vector(), ra.to_vector()])
    return [np.array(o).ravel() for o in f(q, V, q_r, V_r, cs, gains, ModelParams().to_vector(), T)]


def test_schedule_scales_the_gains_as_sigma_squared_and_sigma():
    v_r, e_y, e_th = 8.0, 0.3, 0.2
    tau, cs, V_c, e, s, tau_cmd = _step(RateAwareOptions(schedule=True), [0, 0, 0], [v_r, 0], [0, e_y, e_th],
                                        [v_r, 0.1], np.zeros(7))
    sigma = RA.schedule_vT / (v_r * T)
    expected = 0.1 + v_r * (PAPER.K_y * sigma**2 * e_y + PAPER.K_th * sigma * math.sin(e_th))  # eq (21), scaled
    assert V_c[1] == pytest.approx(expected, rel=1e-12)
    # below schedule_vT / T the gains are the paper's
    _, _, V_c, *_ = _step(RateAwareOptions(schedule=True), [0, 0, 0], [1.0, 0], [0, e_y, e_th], [1.0, 0], np.zeros(7))
    assert V_c[1] == pytest.approx(1.0 * (PAPER.K_y * e_y + PAPER.K_th * math.sin(e_th)), rel=1e-12)


def test_omega_magnitude_and_rate_limits():
    ra = RA.replace(omega_c_max=2.0, omega_c_rate_max=5.0)
    opts = RateAwareOptions(omega_limit=True, omega_rate_limit=True)
    cs = ASMC_STATE.zeros()
    big = [0, 0, 0], [5.0, 0], [0, 3.0, 0], [5.0, 0]  # eq (21) asks 48 rad/s
    _, _, V_c, *_ = _step(opts, *big, cs, ra)  # first call: no previous command, only the magnitude limit
    assert V_c[1] == pytest.approx(2.0)
    cs = ASMC_STATE.zeros()
    cs[ASMC_STATE.index("started")] = 1.0
    cs[ASMC_STATE.index("Vc_prev_omega")] = -1.0
    _, _, V_c, *_ = _step(opts, *big, cs, ra)
    assert V_c[1] == pytest.approx(-1.0 + 5.0 * T)  # the rate limit binds first


def test_anti_windup_freezes_z_only_when_saturated_and_growing():
    opts = RateAwareOptions(anti_windup=True)
    z_idx = ASMC_STATE.slice("z")
    v_meas = 1.05  # e_c = (0.05, 0): integrating grows z_v when z_v > 0
    # a previous command far below this one asks a huge acceleration: the torques saturate
    for z0, vc_prev, frozen in [(1.0, -50.0, True), (-1.0, -50.0, False), (1.0, 1.0, False)]:
        cs = ASMC_STATE.zeros()
        cs[z_idx] = z0
        cs[ASMC_STATE.index("started")] = 1.0
        cs[ASMC_STATE.slice("Vc_prev")] = [vc_prev, 0.0]
        tau, cs_next, V_c, _, _, tau_cmd = _step(opts, [0, 0, 0], [v_meas, 0], [0, 0, 0], [1.0, 0], cs)
        e_c = np.array([v_meas, 0.0]) - V_c
        saturated = np.any(np.abs(tau_cmd) > ModelParams().tau_max)
        assert saturated == (vc_prev < 0)
        expected = np.where(frozen & (np.abs(z0 + e_c * T) > abs(z0)), z0, z0 + e_c * T)
        np.testing.assert_allclose(cs_next[z_idx], expected, rtol=1e-12)
        if frozen:
            assert cs_next[z_idx][0] == z0


def test_speed_cap_bounds_the_module_reference_speed():
    from vrs_symbolic.symbolic.pursuit import N_PREVIEW

    f = ppc_pid_step_function(speed_cap=True)
    g = PursuitGains()
    straight = np.concatenate([[6.0, 5.0], np.zeros(N_PREVIEW), np.linspace(1, 20, N_PREVIEW)])
    for target in ([3.0, 0.5], [2.0, 2.0], [1.0, -3.0]):
        accel, delta, omega, v_set, *_ = f([0, 0, 0], 4.0, target, 1e9, [0, 0], g.to_vector(), T, straight)
        d = float(delta)
        assert float(v_set) <= 6.0 / (1 + 5.0 * abs(math.tan(d))) + 1e-12
        assert float(v_set) * (1 + 5.0 * abs(math.tan(d))) <= 6.0 + 1e-9  # v_F + l |omega_F| at v_F = v_set
        # the VRS's own yaw rate when it runs at v_set: the outermost slot (l = 5 m) stays under 6 m/s
        _, delta_at, omega_at, v_set_at, *_ = f([0, 0, 0], float(v_set), target, 1e9, [0, 0], g.to_vector(), T,
                                                straight)
        assert float(delta_at) == d and float(v_set_at) == float(v_set)  # the geometry does not depend on v_F
        assert float(v_set) + 5.0 * abs(float(omega_at)) <= 6.0 + 1e-9
    # a sharp bend (kappa = 0.5 1/m) 8 m ahead: brake so that v^2 = cap^2 + 2 a_stop d, less the P-loop lag
    kappa = np.zeros(N_PREVIEW)
    kappa[3] = 0.5
    d_ahead = np.linspace(2, 32, N_PREVIEW)
    cap = np.concatenate([[6.0, 5.0], kappa, d_ahead])
    v_set = float(f([0, 0, 0], 4.0, [10.0, 0.0], 1e9, [0, 0], g.to_vector(), T, cap)[3])
    c = 6.0 / (1 + 5.0 * 0.5)
    expected = max(c, math.sqrt(c**2 + 2 * g.a_stop * d_ahead[3]) - g.a_stop / g.k_p)
    assert v_set == pytest.approx(min(expected, g.v_max), rel=1e-12)


# ---- schedule and certificate ------------------------------------------------------------------

@pytest.mark.parametrize("v", [2.0, 5.0, 9.0, 13.3])
def test_scheduled_map_is_the_paper_map_at_the_effective_speed(v):
    """Straight motion, ideal tracking: the analytic characteristic polynomial at v_eff = sigma v."""
    rho = law_spectral_radius(PAPER, RA, RateAwareOptions(schedule=True), 10.0, [v], [0.0], inner_loop="ideal")
    v_eff = min(v, RA.schedule_vT / T)
    assert rho[0] == pytest.approx(analytic_spectral_radius_straight(PAPER, 10.0, [v_eff])[0], abs=1e-9)


def test_derived_schedule_matches_the_closed_form_for_straight_ideal_tracking():
    d = derive_schedule(PAPER, 10.0, rho_max=0.97, vr_max=13.3, omega_r_max=1e-6, inner_loop="ideal")
    # independent: det = 1 - a K_th + a^2 K_y / 2 = rho^2 on the complex branch
    a = (PAPER.K_th + math.sqrt(PAPER.K_th**2 - 2 * PAPER.K_y * (1 - 0.97**2))) / PAPER.K_y
    assert closed_form_schedule_vT(PAPER, 0.97) == pytest.approx(a)
    assert d["schedule_vT"] == pytest.approx(a, abs=2e-4) and d["schedule_vT"] <= a


def _asmc_lag_map(v, K, T):
    """Hand-built one-period map, straight motion, V ramping from V_prev to V_c (linear about e = 0).

    State (e_x, e_y, e_th, dv_p, w_p), dv_p = v_prev - v_r. e_x' = -(v - v_r), e_y' = v e_th,
    e_th' = -omega, with v - v_r and omega ramping over the period.
    """
    K_x, K_y, K_th = K
    # commands at the sample: dv_c = K_x e_x, w_c = v (K_y e_y + K_th e_th)
    dvc = np.array([K_x, 0, 0, 0, 0.0])
    wc = np.array([0, v * K_y, v * K_th, 0, 0.0])
    I = np.eye(5)
    dvp, wp = I[3], I[4]
    ex = I[0] - T / 2 * (dvp + dvc)
    eth = I[2] - T / 2 * (wp + wc)
    # e_y(T) = e_y + v (e_th T - w_p T^2/2 - (w_c - w_p) T^2/6)
    ey = I[1] + v * (I[2] * T - wp * T**2 / 2 - (wc - wp) * T**2 / 6)
    return np.vstack([ex, ey, eth, dvc, wc])


@pytest.mark.parametrize("v", [1.0, 3.0, 5.0])
def test_asmc_lag_map_against_a_hand_built_linear_map(v):
    rho = law_spectral_radius(PAPER, RA, None, 10.0, [v], [0.0], inner_loop="asmc_lag", substeps=20)
    ref = np.max(np.abs(np.linalg.eigvals(_asmc_lag_map(v, PAPER.kinematic, T))))
    assert rho[0] == pytest.approx(ref, abs=1e-9)


def test_asmc_lag_makes_the_paper_law_unstable_below_its_ideal_bound():
    """The finding behind the schedule's inner-loop model: with the ASMC's one-period ramp the
    paper's law at 10 Hz loses stability near 2.6 m/s, not at the ideal-tracking 5 m/s."""
    rho = law_spectral_radius(PAPER, RA, None, 10.0, [2.0, 3.0, 4.9], [0.0] * 3, inner_loop="asmc_lag")
    assert rho[0] < 1 < rho[1] < rho[2]
    assert law_spectral_radius(PAPER, RA, None, 10.0, [4.9], [0.0], inner_loop="ideal")[0] < 1


@pytest.mark.slow
def test_shipped_schedule_is_certified_at_10_hz_up_to_13_3():
    gs = load_gains("paper-rate-aware")
    cert = certify_schedule(gs.module, gs.rate_aware, gs.rate_aware_options, 10.0, vr_max=13.3, omega_r_max=1.4,
                            n_v=120, n_omega=7)
    for il in ("ideal", "asmc_lag"):
        assert cert[il]["stable"], il
        assert cert[il]["holds_rho_max_above_floor"], il
        assert cert[il]["max_rho_above_floor"] <= gs.rate_aware.rho_max + 1e-9


# ---- export ------------------------------------------------------------------------------------

def test_export_carries_the_gain_sets_rate_aware_law():
    from vrs_symbolic.codegen.functions import ExportOptions, exported_functions, parameter_layouts

    gs = load_gains("paper-rate-aware")
    opts = ExportOptions.for_gain_set(gs)
    assert ExportOptions.from_description(opts.describe()) == opts
    assert ExportOptions.for_gain_set(load_gains("paper")) == ExportOptions()
    funcs = {f.key: f.function for f in exported_functions(opts)}
    assert funcs["module_step"].size1_in(5) == ModuleGains.size() + RateAwareGains.size()
    assert parameter_layouts(opts)["MODULE_GAINS"][-RateAwareGains.size():] == RateAwareGains.layout()
    assert funcs["ppc_pid_step"].n_in() == 8  # + speed_cap
    # the exported module_step is the simulator's controller: same outputs on a saturating input
    sim = LawOptions().with_rate_aware(gs.rate_aware_options).controller_function()
    args = ([0, 0, 0.1], [4.0, 0.3], [0.5, 2.0, 0.4], [9.0, 0.8], [0.3, -2.0, 8.0, 1.0, 0.1, 0.2, 1.0],
            np.concatenate([gs.module.to_vector(), gs.rate_aware.to_vector()]), ModelParams().to_vector(), T)
    for a, b in zip(funcs["module_step"](*args), sim(*args)):
        np.testing.assert_array_equal(np.array(a), np.array(b))


# ---- cascade, map, CLI -------------------------------------------------------------------------

def test_cascade_cross_terms_and_young_bound():
    """The cross terms are -e_x e_v - sin(e_th) e_omega / K_y (closed form); the Young bound holds."""
    from vrs_symbolic.verify.cascade import cascade_function

    f = cascade_function(False)
    rng = np.random.default_rng(3)
    g = PAPER.to_vector()
    for _ in range(20):
        e, V_r = rng.uniform(-2, 2, 3), [rng.uniform(0.1, 10), rng.uniform(-1, 1)]
        s, z = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        Ldot, W1dot, L2dot, cross, iss = (float(v) for v in f(e, V_r, s, z, g, RA.to_vector(), T, 1.0))
        num = s - PAPER.k_s0 * z  # e_c from s = e_c + (k_s0 + k_s1 |e_c|) z, solved by hand
        e_c = num / (1 + PAPER.k_s1 * np.sign(num) * z)
        assert np.allclose(s, e_c + (PAPER.k_s0 + PAPER.k_s1 * np.abs(e_c)) * z)
        assert cross == pytest.approx(-e[0] * e_c[0] - math.sin(e[2]) * e_c[1] / PAPER.K_y, abs=1e-12)
        assert W1dot <= iss + 1e-12
        assert Ldot == pytest.approx(W1dot + L2dot)


def test_cascade_is_not_negative_on_the_sliding_surface():
    from vrs_symbolic.verify.cascade import cascade_sampled_check
    from vrs_symbolic.verify.inputs import OperatingRegion

    d = cascade_sampled_check(GainSet(), OperatingRegion(), 10.0, n_samples=20_000)
    assert d["on_surface"]["fraction_positive"] > 0  # what the paper's L1 + L2 argument leaves out
    assert d["max_iss_bound_violation"] <= 1e-9


def test_iss_gains_use_the_speed_schedule():
    """Closed forms of the module doc of verify/cascade.py, with sigma = min(1, schedule_vT / (v_r T))."""
    from vrs_symbolic.verify.cascade import iss_gains

    gs = load_gains("paper-rate-aware")
    m, vT, T = gs.module, gs.rate_aware.schedule_vT, 0.1
    speeds = (1.0, 6.65, 13.3)
    for rate_aware in (False, True):
        rows = iss_gains(gs, 10.0, speeds, rate_aware=rate_aware)
        for row, v in zip(rows, speeds):
            sigma = min(1.0, vT / (v * T)) if rate_aware else 1.0
            c = m.K_th * sigma * v / (m.K_y * sigma**2)
            assert row["sigma"] == pytest.approx(sigma, rel=1e-12)
            assert row["gain_e_omega"] == pytest.approx(1 / (2 * c * (m.K_y * sigma**2) ** 2), rel=1e-12)
            assert row["dissipation_sin2"] == pytest.approx(c / 2, rel=1e-12)
            assert row["gain_e_v"] == pytest.approx(1 / (2 * m.K_x), rel=1e-12)
    assert iss_gains(gs, 10.0, speeds, rate_aware=True)[-1]["sigma"] < 1  # the schedule acts at 13.3 m/s
    with pytest.raises(ValueError, match="vr_values"):
        iss_gains(gs, 10.0, (0.0,))


def test_stability_map_shows_the_analytic_boundary():
    from vrs_symbolic.verify.stability_map import stability_map

    data = stability_map(load_gains("paper-rate-aware"), rates_hz=[10.0, 20.0], vr_max=12.0, n_v=60, n_omega=1)
    rho = data["laws"]["paper"]["ideal"]
    v = data["vr_mps"]
    for i, f in enumerate((10.0, 20.0)):
        bound = 2 * PAPER.K_th * f / PAPER.K_y  # v_r T = 2 K_th / K_y
        assert np.all(rho[i][v < bound - 0.3] < 1) and np.all(rho[i][(v > bound + 0.3)] >= 1)
    assert np.all(data["laws"]["rate_aware"]["asmc_lag"] < 1)


def test_stability_map_bound_is_the_analytic_condition_where_2_over_K_th_binds():
    """A tuned gain set for which the trace condition v_r T < 2 / K_th binds (not 2 K_th / K_y), and at 2 Hz
    K_x T > 2: the map's boundary is the analytic condition's, and the spectral radius crosses 1 there."""
    from vrs_symbolic.verify.discrete import analytic_straight_line_condition
    from vrs_symbolic.verify.stability_map import stability_map

    gs = load_gains("tuned-fig9-rate-aware")
    m = gs.module
    rates = (2.0, 10.0, 20.0)
    assert 2 / m.K_th < 2 * m.K_th / m.K_y and m.K_x / rates[0] > 2  # the two cases the old line missed
    data = stability_map(gs, rates_hz=rates, vr_max=8.0, n_v=80, n_omega=1)
    expected = [analytic_straight_line_condition(m, f)["vr_bound_mps"] for f in rates]
    np.testing.assert_allclose(data["analytic_vr_bound_mps"], expected, rtol=0, atol=0)
    assert data["analytic_condition"] == analytic_straight_line_condition(m, 10.0)["condition"]
    # closed forms: 0 at 2 Hz (e_x channel), 2 f / K_th above
    assert expected[0] == 0.0
    np.testing.assert_allclose(expected[1:], [2 * f / m.K_th for f in rates[1:]], rtol=1e-12)
    rho, v = data["laws"]["paper"]["ideal"], data["vr_mps"]
    assert np.all(rho[0] >= 1)
    for i in (1, 2):
        bound = expected[i]
        assert np.all(rho[i][v < bound - 0.2] < 1) and np.all(rho[i][v > bound + 0.2] >= 1), rates[i]


def test_cli_derive_schedule_writes_a_certified_gain_file(tmp_path, capsys):
    from vrs_symbolic.cli import main

    out = tmp_path / "g.toml"
    rc = main(["verify", "--gains", "paper-rate-aware", "--rate", "10", "--vr-max", "13.3", "--omega-max", "1.4",
               "--rho-max", "0.99", "--derive-schedule", "--write-gains", str(out)])
    assert rc == 0
    assert load_gains(out).rate_aware.schedule_vT == load_gains("paper-rate-aware").rate_aware.schedule_vT
    # the written file's own certificate, on the dense grid, and the closed-form bound (straight, ideal tracking)
    from vrs_symbolic.verify.schedule import certify_schedule, closed_form_schedule_vT

    written = load_gains(out)
    assert written.rate_aware.rho_max == 0.99
    cert = certify_schedule(written.module, written.rate_aware, written.rate_aware_options, 10.0, vr_max=13.3,
                            omega_r_max=1.4, inner_loops=("asmc_lag",))["asmc_lag"]
    assert cert["holds_rho_max_above_floor"] and cert["stable"]
    assert cert["max_rho_above_floor"] <= 0.99
    assert 0 < written.rate_aware.schedule_vT <= closed_form_schedule_vT(written.module, 0.99)
    assert main(["verify", "--gains", "paper", "--rho-max", "1.5", "--derive-schedule"]) == 2
    assert "--rho-max" in capsys.readouterr().err


@pytest.mark.slow
def test_vrs_verify_certifies_paper_rate_aware():
    from vrs_symbolic.cli import main

    args = ["verify", "--gains", "paper-rate-aware", "--rate", "10", "--vr-max", "13.3", "--omega-max", "1.4",
            "--no-figure", "--samples", "100000", "--starts", "4"]
    assert main(args) == 0
    assert main(["verify", "--gains", "paper", *args[3:]]) == 1


def test_unrolled_objective_with_the_rate_aware_law_equals_exact_simulation():
    """The tuner's unrolled loop runs the gain set's rate-aware law: it is the simulator's (exact sgn)."""
    from vrs_symbolic.sim import simulate
    from vrs_symbolic.tune.objective import CaseEvaluator, ObjectiveSpec, build_case, exact_case_cost

    gains = load_gains("paper-rate-aware").with_module_gains(K_x=1.0, K_y=1.5, K_th=1.2)
    case = build_case("fig9", gains=gains)
    spec = ObjectiveSpec(horizon_s=6.0, settle_s=1.0, substeps=None, sign_width=None)
    ev = CaseEvaluator(case, spec, ("K_x", "K_y", "K_th"), backend="vm", derivatives=False)
    result = simulate(case.scenario, gains=gains, seed=case.seed)
    assert ev.cost(gains.module.to_vector()) == pytest.approx(exact_case_cost(result, case, spec)["J"], rel=1e-9)
    from vrs_symbolic.params import ModuleGains, RateAwareGains

    f = ev._cost.function  # ... with the rate-aware numbers in the controller's parameter vector
    assert f.size1_in(f.index_in("gains")) == ModuleGains.size() + RateAwareGains.size()


@pytest.mark.parametrize("v, K", [(2.0, (0.6, 3.2, 0.8)), (3.0, (0.6, 3.2, 0.8)), (1.5, (7.9, 12.5, 3.8)),
                                  (1.9, (9.0, 26.8, 9.9))])
def test_tuner_asmc_lag_margins_decide_stability_like_the_hand_built_map(v, K):
    import casadi as ca

    from vrs_symbolic.tune.stability import asmc_lag_margins

    margins = np.array(asmc_lag_margins(ca.DM([v, 0.0]), ca.DM(list(K)), T)).ravel()
    rho = np.max(np.abs(np.linalg.eigvals(_asmc_lag_map(v, K, T))))
    assert bool(np.all(margins > 0)) == bool(rho < 1)


@pytest.mark.slow
def test_verify_refuses_a_speed_cap_above_the_certified_range():
    from vrs_symbolic.verify import verify
    from vrs_symbolic.verify.inputs import OperatingRegion

    gs = load_gains("paper-rate-aware").with_rate_aware(None, v_module_max=20.0)
    res = verify(gs, rate_hz=10.0, region=OperatingRegion(vr_max=13.3, omega_r_max=1.4), n_samples=20_000, n_starts=1,
                 trajectories=False)
    assert [v.check for v in res.violations] == ["rate_aware_speed_cap"]
    # the same speeds taken from a scenario's run (verify --scenario): its own speed keeps it in the region
    from_run = verify(gs, rate_hz=10.0, region=OperatingRegion(vr_max=13.3, omega_r_max=1.4, speeds_from="fig9"),
                      n_samples=20_000, n_starts=1, trajectories=False)
    assert not from_run.violations
    assert any("v_module_max = 20 m/s" in w and "scenario 'fig9' reaches" in w for w in from_run.warnings)
    with pytest.raises(TypeError, match="region.speeds_from"):
        OperatingRegion(speeds_from=3)


def test_the_sampled_map_takes_the_law_a_run_plan_runs():
    from vrs_symbolic.sim import plan_loop
    from vrs_symbolic.verify.sampled_map import law_linearised_function, law_step_function

    plan = plan_loop("fig9", gains="paper-rate-aware")
    opts = plan.gains.rate_aware_options
    assert opts.schedule or opts.omega_limit  # a switch the map sees
    # the plan's law (the gain set's switches merged into the scenario's) is the gain set's switches
    assert law_step_function(plan) is law_step_function(opts)
    assert law_linearised_function(plan.law_options, "asmc_lag") is law_linearised_function(opts, "asmc_lag")
    assert law_step_function(plan_loop("fig9")) is law_step_function(None)  # the paper's gains: eq (21) as printed
    with pytest.raises(ValueError, match="individual_pid"):
        law_step_function(plan_loop("fig11"))
