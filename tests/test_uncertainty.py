"""``vrs verify --uncertainty``: the worst acceleration mismatch per channel against closed forms
derived by hand, the condition at the rate against an iterated scalar map, the campaign's
parser, exit codes and the JSON keys."""

from __future__ import annotations

import dataclasses
import itertools
import json
from types import SimpleNamespace

import numpy as np
import pytest

from vrs_symbolic.campaign.variations import parse_variations
from vrs_symbolic.params import GainSet, ModelParams, PlantParams, save_gains
from vrs_symbolic.symbolic.module import module_ode_function
from vrs_symbolic.verify.inputs import OperatingRegion
from vrs_symbolic.verify.uncertainty import (channel_authority, compensated_resistance, discrete_condition,
                                             ground_resistance_range, mismatch_function, uncertainty_check)

PAPER_SET = "mass=0.3,inertia=0.3,resistance=0.4"
FAST = dict(n_samples=2000, n_starts=1, n_refine=2)


def _cli(argv, monkeypatch):
    from vrs_symbolic import cli

    monkeypatch.setattr(cli, "COMMANDS", {"verify": cli.COMMANDS["verify"]})
    return cli.main(argv)


def _resistance(mp: ModelParams, v, w):
    """fbar of eq (16), typed again here by hand (the reference, not the code)."""
    rolling = mp.mu_roll * mp.m * mp.g * np.tanh(v / mp.v_smooth) + mp.c_v * v
    turning = mp.mu_turn * mp.m * mp.g * mp.L_track / 4 * np.tanh(w / mp.w_smooth) + mp.c_w * w
    return rolling, turning


def test_symbolic_plant_is_the_campaign_plant():
    """factors (1, 1, 1, 1): the mismatch is module_ode(plant_model) - module_ode(model), the
    plant that ModelParams.scaled builds numerically."""
    gs = GainSet(plant=PlantParams(mass_scale=1.3, inertia_scale=0.8, friction_scale=1.7))
    ode = module_ode_function()
    rng = np.random.default_rng(1)
    for _ in range(5):
        V, tau = rng.uniform(-2, 2, 2), rng.uniform(-15, 15, 2)
        x = np.concatenate([np.zeros(3), V])
        expected = (np.array(ode(x, tau, gs.plant_model.to_vector())) - np.array(ode(x, tau, gs.model.to_vector())))[3:, 0]
        got = np.array(mismatch_function()(V, tau, np.ones(4), gs.model.to_vector(),
                                           [1.3, 0.8, 1.7], [0, 1, 1])).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_any_torque_mismatch_is_the_vertex_closed_form():
    """Any |tau| <= tau_max: d is affine in the torque, in the monotone resistance and (for fixed
    resistance factor) in 1/S, so its extreme is at a vertex; at |V| >> v_smooth tanh = 1."""
    gs = GainSet()  # paper: plant 1.2 x nominal
    region = OperatingRegion(vr_min=1.0, vr_max=5.0, omega_r_max=1.0)
    res = uncertainty_check(gs, PAPER_SET, region=region, **FAST)
    mp, p = gs.model, gs.plant
    S_m = [p.mass_scale * f for f in (0.7, 1.3)]
    S_i = [p.inertia_scale * f for f in (0.7, 1.3)]
    S_f = [p.friction_scale * f for f in (0.6, 1.4)]
    F_max = 2 * mp.tau_max / mp.r
    M_max = 2 * mp.b * mp.tau_max / mp.r
    d_v, d_w = [], []
    for F, S, R, v in itertools.product((-F_max, F_max), S_m, S_f, (1.0 - 1.0, 5.0 + 1.0)):
        f = _resistance(mp, v, 0.0)[0]
        d_v.append((F - R * f) / (mp.m * S) - (F - f) / mp.m)
    for M, S, R, w in itertools.product((-M_max, M_max), S_i, S_f, (-2.0, 2.0)):
        f = _resistance(mp, 1.0, w)[1]
        d_w.append((M - R * f) / (mp.I * S) - (M - f) / mp.I)
    assert res.channels["v"]["any_torque_mismatch"] == pytest.approx(max(map(abs, d_v)), rel=1e-9)
    assert res.channels["omega"]["any_torque_mismatch"] == pytest.approx(max(map(abs, d_w)), rel=1e-9)


def test_controller_torque_mismatch_against_the_closed_loop_closed_form():
    """With k_s0 = k_s1 = 0 the law makes the nominal acceleration a = Vdot_c - gamma sat(e_c / eps)
    (eqs (25)-(27), model mapping), so d = a (1/S - 1) + f(V) (1 - R) / (m S): linear in a and,
    with tanh saturated, in e_c on each piece of sat. The reference takes e_c on a fine grid that
    holds the kinks +-eps, V_c at its ends, Vdot_c = +-its bound and S, R at the vertices."""
    gs = GainSet().with_module_gains(k_s0=0.0, k_s1=0.0)
    region = OperatingRegion(vr_min=1.5, vr_max=4.0, omega_r_max=1.0, ec_v_max=1.0, ec_w_max=0.5,
                             vdot_c_max=2.0, omegadot_c_max=3.0)
    res = uncertainty_check(gs, PAPER_SET, region=region, n_samples=20000, n_starts=2, n_refine=4)
    mp, p, g = gs.model, gs.plant, gs.module
    e_grid = lambda e_max, eps: np.unique(np.concatenate([np.linspace(-e_max, e_max, 4001), [-eps, eps]]))
    ref = {}
    for ch, (e_max, eps, a_bound, V_ends, base, S_base) in {
            "v": (1.0, g.eps_v, 2.0, (1.5, 4.0), mp.m, p.mass_scale),
            "omega": (0.5, g.eps_w, 3.0, (-1.0, 1.0), mp.I, p.inertia_scale)}.items():
        e = e_grid(e_max, eps)
        best = 0.0
        for Vdot_c, V_c, S, R in itertools.product((-a_bound, a_bound), V_ends, [S_base * f for f in (0.7, 1.3)],
                                                  [p.friction_scale * f for f in (0.6, 1.4)]):
            a = Vdot_c - g.gamma * np.clip(e / eps, -1, 1)
            f = _resistance(mp, V_c + e, 0.0)[0] if ch == "v" else _resistance(mp, 1.0, V_c + e)[1]
            d = a * (1 / S - 1) + f * (1 - R) / (base * S)
            best = max(best, float(np.max(np.abs(d))))
        ref[ch] = best
    for ch in ("v", "omega"):
        got = res.channels[ch]["raw_mismatch"]
        assert ref[ch] * (1 - 1e-9) <= got <= ref[ch] * (1 + 1e-6), (ch, got, ref[ch])


def test_paper_yaw_mismatch_is_the_hand_derived_bound():
    """Paper gains and set, yaw channel. On the nominal model the law commands a = omegadot_c -
    K_s e / D - gamma sat(s) (eqs (22)-(27)), so d = a (1/S - 1) + f(omega) (1 - R) / (I S),
    S = 1.2 f_i, R = 1.2 f_r. Bound: |a| <= omegadot_c_max + (k_s0 + k_s1 e_max) e_max / (1 -
    k_s1 z_max) + gamma, |f| <= f(omega_r_max + ec_w_max), |1 - R| <= 0.68, and a|1/S - 1| + c/S
    is largest at S = 0.84. It is attained: omegadot_c = 3, e_omega = -1, z = +2 (D = 0.98, s =
    -0.78: sat = -1) and omega_c = -1, so omega = -2 and f < 0, with R = 1.68: both terms > 0."""
    gs = GainSet()
    res = uncertainty_check(gs, PAPER_SET, **FAST)
    g, mp, r = gs.module, gs.model, OperatingRegion(vr_max=gs.pursuit.v_max)
    a_max = r.omegadot_c_max + (g.k_s0 + g.k_s1 * r.ec_w_max) * r.ec_w_max / (1 - g.k_s1 * r.z_max) + g.gamma
    f_max = _resistance(mp, 1.0, r.omega_r_max + r.ec_w_max)[1]
    S, R = 1.2 * 0.7, 1.2 * 1.4
    expected = a_max * (1 / S - 1) + f_max * (R - 1) / (mp.I * S)
    assert res.channels["omega"]["raw_mismatch"] == pytest.approx(expected, rel=1e-9)
    assert expected == pytest.approx(6.2694, abs=1e-4)


def test_paper_gains_run_out_in_the_yaw_channel():
    res = uncertainty_check("paper", PAPER_SET, **FAST)
    omega = res.channels["omega"]
    assert "omega" in res.runs_out and not res.ok
    assert omega["raw_mismatch"] > 2 * omega["gamma"] == pytest.approx(4.2)  # several rad/s^2 against gamma 2.1
    assert omega["residual_mismatch"] == omega["raw_mismatch"]  # no estimate: nothing compensated
    assert omega["any_torque_mismatch"] > omega["raw_mismatch"]  # the law never commands full torque here


def test_compensated_resistance_leaves_only_what_lies_outside():
    """Plant = nominal, only the resistance varies (factor R in [0.6, 1.4]): d = (r_hat - R) f / m,
    independent of the torque; r_hat = clip(R, lo, hi)."""
    gs = GainSet(plant=PlantParams(mass_scale=1.0, inertia_scale=1.0, friction_scale=1.0))
    full = uncertainty_check(gs, "resistance=0.4", compensated_resistance_range=(0.6, 1.4), **FAST)
    half = uncertainty_check(gs, "resistance=0.4", compensated_resistance_range=(0.6, 1.2), **FAST)
    none = uncertainty_check(gs, "resistance=0.4", compensated_resistance_range=(1.0, 1.0), **FAST)
    mp = gs.model
    r = OperatingRegion(vr_max=gs.pursuit.v_max)
    f_v = _resistance(mp, r.vr_max + r.ec_v_max, 0.0)[0]
    for ch, f, base in (("v", f_v, mp.m), ("omega", _resistance(mp, 1.0, r.omega_r_max + r.ec_w_max)[1], mp.I)):
        assert full.channels[ch]["raw_mismatch"] == pytest.approx(0.4 * f / base, rel=1e-9)
        assert full.channels[ch]["residual_mismatch"] < 1e-12
        assert half.channels[ch]["residual_mismatch"] == pytest.approx(0.2 * f / base, rel=1e-9)
        assert none.channels[ch]["residual_mismatch"] == pytest.approx(none.channels[ch]["raw_mismatch"], rel=1e-12)
    assert full.compensation == (0.6, 1.4) and full.to_dict()["compensated_resistance"] == [0.6, 1.4]


def test_discrete_condition_against_the_iterated_sampled_map():
    """T D_max (gamma + d) <= 2 eps: iterate s+ = s + T D (d_k - gamma sat(s, eps)) from outside
    the layer with the worst |d_k| <= d (each step pushing |s+| outward); it must end in the
    layer exactly when allowed."""
    gamma, eps, T, D = 2.1, 0.2, 0.1, 1.02
    cond = discrete_condition(gamma, eps, T, 0.0, D, D)
    assert cond["rate_allows"] == pytest.approx(2 * eps / (T * D) - gamma)
    assert cond["gamma_T_over_eps"] == pytest.approx(1.05) and not cond["monotone_in_layer"]

    def stays_in_layer(d):
        worst = 0.0
        for s0 in np.linspace(eps * 1.0001, 3.0, 200):
            s = s0
            for k in range(400):
                nominal = s - T * D * gamma * np.clip(s / eps, -1, 1)
                s = nominal + T * D * d * (1.0 if nominal >= 0 else -1.0)  # the mismatch pushing outward
                if k > 200:
                    worst = max(worst, abs(s))
        return worst <= eps * (1 + 1e-9)

    allowed = cond["rate_allows"]
    assert stays_in_layer(0.98 * allowed) and not stays_in_layer(1.02 * allowed)
    assert discrete_condition(gamma, eps, T, 0.98 * allowed, D, D)["rate_ok"]
    assert not discrete_condition(gamma, eps, T, 1.02 * allowed, D, D)["rate_ok"]
    slow = discrete_condition(gamma, eps, 0.05, 1.0, D, D)  # 20 Hz: a = gamma T D / eps <= 1
    assert slow["monotone_in_layer"] and slow["tolerated"] == gamma


def test_campaign_parser_meaning_and_ground():
    gs = GainSet()
    res = uncertainty_check(gs, "mass=3:absolute,offset_m=0.3,resistance=40%", scenario="exp2", **FAST)
    m_plant = gs.with_overrides(None).plant_model.m
    assert res.factors["mass"] == pytest.approx(((m_plant - 3) / m_plant, (m_plant + 3) / m_plant))
    assert res.factors["inertia"] == (1.0, 1.0) and res.factors["resistance"] == pytest.approx((0.6, 1.4))
    assert res.factors["ground"] == (0.75, 1.25)  # exp2: zero-mean ground, 1 +- 0.25
    assert res.ignored == ("offset_m",) and res.scenario == "exp2"
    assert res.spec == parse_variations("mass=3:absolute,offset_m=0.3,resistance=40%").to_text()
    assert ground_resistance_range(None) == (1.0, 1.0)
    assert ground_resistance_range(SimpleNamespace(stick_slip_amplitude=1.5)) == (0.0, 2.5)  # clipped at 0
    biased = SimpleNamespace(stick_slip_amplitude=0.5, ground_model="biased", ground_mean=1.0)
    assert ground_resistance_range(biased) == (1.0, 1.5)  # exp2-biased: the old draw
    assert ground_resistance_range(SimpleNamespace(stick_slip_amplitude=0.2, ground_mean=1.2)) == pytest.approx((1.0, 1.4))


def test_channel_authority_reads_per_channel_values_once_they_exist():
    gs = GainSet().with_module_gains(gamma=3.0, eps_v=0.3, eps_w=0.4)
    assert channel_authority(gs) == {"v": (3.0, 0.3), "omega": (3.0, 0.4)}
    assert compensated_resistance(gs) is None
    robust = SimpleNamespace(gamma_v=1.0, eps_v=0.1, gamma_w=7.0, eps_w=0.9, resistance_min=0.5, resistance_max=2.0)
    future = SimpleNamespace(module=gs.module, robust=robust,
                             robust_options=SimpleNamespace(per_channel=True, estimate_resistance=True))
    assert channel_authority(future) == {"v": (1.0, 0.1), "omega": (7.0, 0.9)}
    assert compensated_resistance(future) == (0.5, 2.0)
    off = SimpleNamespace(module=gs.module, robust=robust,
                          robust_options=SimpleNamespace(per_channel=False, estimate_resistance=False))
    assert channel_authority(off) == channel_authority(gs) and compensated_resistance(off) is None


def test_cli_exit_1_names_the_yaw_channel_and_writes_the_json(tmp_path, monkeypatch, capsys):
    out = tmp_path / "u.json"
    code = _cli(["verify", "--uncertainty", PAPER_SET, "--samples", "2000", "--starts", "1", "--json", str(out)],
                monkeypatch)
    text = capsys.readouterr().out
    assert code == 1 and "runs out:" in text and "omega" in text.split("runs out:")[1]
    data = json.loads(out.read_text())
    assert {"covered", "runs_out", "channels", "factors", "uncertainty", "rate_hz", "compensated_resistance",
            "region", "D_range", "search"} <= set(data)
    assert data["covered"] is False and "omega" in data["runs_out"]
    for ch in ("v", "omega"):
        assert {"raw_mismatch", "residual_mismatch", "any_torque_mismatch", "gamma", "eps", "gamma_T_over_eps",
                "rate_allows", "tolerated_mismatch", "reaching_ok", "rate_ok", "covered", "raw_where",
                "units"} <= set(data["channels"][ch])


def test_cli_exit_0_when_the_gains_cover_a_small_set(tmp_path, monkeypatch, capsys):
    gains = tmp_path / "nominal-plant.toml"
    save_gains(dataclasses.replace(GainSet(), plant=PlantParams(mass_scale=1.0, inertia_scale=1.0,
                                                                 friction_scale=1.0)), gains)
    code = _cli(["verify", "--gains", str(gains), "--uncertainty", "mass=0.05,inertia=0.05,resistance=0.05",
                 "--samples", "2000", "--starts", "1"], monkeypatch)
    assert code == 0, capsys.readouterr().out
    assert "covers the set" in capsys.readouterr().out


def test_cli_reads_the_set_from_a_campaign_toml(tmp_path, monkeypatch, capsys):
    spec = tmp_path / "vary.toml"
    spec.write_text("[vary]\nmass = 0.3\ninertia = 0.3\nresistance = 0.4\n")
    out = tmp_path / "u.json"
    assert _cli(["verify", "--uncertainty", str(spec), "--samples", "500", "--starts", "0", "--json", str(out)],
                monkeypatch) == 1
    assert json.loads(out.read_text())["uncertainty"] == parse_variations(PAPER_SET).to_text()


@pytest.mark.parametrize("spec, word", [("mass=0.3,foo=0.1", "foo"), ("mass=1.5", "mass"),
                                        ("inertia=abc", "inertia"), ("resistance=2:absolute", "resistance")])
def test_cli_bad_spec_exit_2_naming_the_key(spec, word, monkeypatch, capsys):
    assert _cli(["verify", "--uncertainty", spec, "--samples", "10"], monkeypatch) == 2
    err = capsys.readouterr().err
    assert "--uncertainty" in err and word in err and len(err.strip().splitlines()) == 1


def test_cli_scenario_not_with_map(monkeypatch, capsys):
    # --scenario sets the region of the checks (and of --uncertainty); --map takes its own region
    assert _cli(["verify", "--scenario", "exp2", "--map", "--samples", "10"], monkeypatch) == 2
    assert "--scenario" in capsys.readouterr().err
