"""The ref. [4] baseline's constants as runtime parameters, and their tuning (issue 27)."""

import math

import casadi as ca
import numpy as np
import pytest

from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import load_scenario
from vrs_symbolic.symbolic.baseline import BASELINE_CONSTANT_BOUNDS, BaselinePidGains, individual_pid_function

DT = 0.1


def _wrap(a):
    return ca.atan2(ca.sin(a), ca.cos(a))


def _baked_law(d0: float) -> ca.Function:
    """The kinematic layer as it shipped before issue 27, d_0 a number in the graph (copied from
    symbolic/baseline.py at fff6071): the reference the parameterised Function must reproduce."""
    q, q_r, V_r, ps, pid, dt = (ca.SX.sym(n, k) for n, k in (("q", 3), ("q_r", 3), ("V_r", 2), ("ps", 5), ("pid", 3),
                                                              ("dt", 1)))
    dx, dy = q_r[0] - q[0], q_r[1] - q[1]
    d2 = dx**2 + dy**2
    beta = _wrap(ca.atan2(dy, dx) - q[2])
    e_th = _wrap(q_r[2] - q[2])
    w = d2 / (d2 + d0**2)
    phi = ca.atan2(w * ca.sin(beta) + (1 - w) * ca.sin(e_th), w * ca.cos(beta) + (1 - w) * ca.cos(e_th))
    e_x = ca.cos(q[2]) * dx + ca.sin(q[2]) * dy
    err = ca.vertcat(e_x, phi)
    I = ps[0:2] + err * dt
    diff = ca.vertcat(e_x - ps[2], _wrap(phi - ps[3]))
    D = ps[4] * diff / dt
    u = pid[0] * err + pid[1] * I + pid[2] * D
    return ca.Function("baked", [q, q_r, V_r, ps, pid, dt], [V_r + u, ca.vertcat(I, err, 1), err])


def _samples(rng, n=40):
    for k in range(n):
        q = rng.normal(size=3) * [3, 3, 2]
        # some points at, and some close to, the desired point (where the blend acts)
        q_r = q + (rng.normal(size=3) * [1, 1, 2]) * (0.0 if k % 7 == 0 else 10.0 ** rng.uniform(-3, 1))
        yield q, q_r, rng.normal(size=2), np.concatenate([rng.normal(size=4), [float(k % 3 != 0)]])


def test_parameterised_law_equals_the_baked_one_at_the_defaults_and_elsewhere():
    law, rng = individual_pid_function(), np.random.default_rng(27)
    for d0 in (0.1, 0.37):
        baked = _baked_law(d0)
        p = BaselinePidGains(bearing_blend_m=d0).to_vector()
        for q, q_r, V_r, ps in _samples(rng):
            got = [np.array(o).ravel() for o in law(q, q_r, V_r, ps, p, DT)]
            ref = [np.array(o).ravel() for o in baked(q, q_r, V_r, ps, p[:3], DT)]
            for a, b in zip(got, ref):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_blend_weight_matches_its_closed_form():
    # desired point at distance d straight to the left (bearing pi/2), heading error 0:
    # phi = atan2(w, 1 - w) with w = d^n / (d^n + d_0^n)
    law = individual_pid_function()
    for d, d0, n in ((0.05, 0.1, 2.0), (0.1, 0.1, 2.0), (0.3, 0.1, 2.0), (0.3, 0.5, 1.0), (0.7, 0.5, 3.5),
                     (2.0, 0.25, 4.0)):
        w = d**n / (d**n + d0**n)
        p = BaselinePidGains(bearing_blend_m=d0, blend_exponent=n).to_vector()
        _, _, err = law([0, 0, 0], [0, d, 0], [0, 0], np.zeros(5), p, DT)
        assert float(err[1]) == pytest.approx(math.atan2(w, 1 - w), abs=1e-12)
    # w = 1/2 at d = d_0 whatever n: phi = pi/4
    for n in (1.0, 2.0, 4.0):
        _, _, err = law([0, 0, 0], [0, 0.4, 0], [0, 0], np.zeros(5),
                        BaselinePidGains(bearing_blend_m=0.4, blend_exponent=n).to_vector(), DT)
        assert float(err[1]) == pytest.approx(math.pi / 4, abs=1e-12)


def test_derivative_filter_and_heading_scale_by_hand():
    # k_p = k_i = 0, k_d = 1: V_c - V_r = (D_x, s_phi D_phi). T = 0.1, T_f = 0.1: a = T / (T + T_f) = 1/2.
    # e_x steps 0 -> 1 -> 1 (the point ahead on the heading, phi = 0):
    #   k = 0: D = 0, f = 0;  k = 1: D = a (1 - 0) / T = 5, f = 1 - (1 - a)(1 - 0) = 0.5;  k = 2: D = a (1 - 0.5) / T = 2.5
    law = individual_pid_function()
    p = BaselinePidGains(k_p=0.0, k_i=0.0, k_d=1.0, derivative_filter_s=0.1).to_vector()
    state, out = np.zeros(5), []
    for x_r in (0.0, 1.0, 1.0):
        V_c, state, _ = (np.array(o).ravel() for o in law([0, 0, 0], [x_r, 0, 0], [0, 0], state, p, DT))
        out.append((V_c[0], state[2]))
    assert out == [pytest.approx((0.0, 0.0), abs=1e-12), pytest.approx((5.0, 0.5), abs=1e-12),
                   pytest.approx((2.5, 0.75), abs=1e-12)]
    # s_phi = 3 scales the whole turn-rate PID: heading error 0.2 at the point (phi = e_th), k_p = 1 only
    p = BaselinePidGains(k_p=1.0, k_i=0.0, k_d=0.0, heading_gain_scale=3.0).to_vector()
    V_c, _, _ = law([1, 2, 0.3], [1, 2, 0.5], [0.8, -0.1], np.zeros(5), p, DT)
    assert np.array(V_c).ravel() == pytest.approx([0.8, -0.1 + 3 * 0.2], abs=1e-12)


def test_constants_are_checked_and_their_bounds_documented():
    for name, value in (("bearing_blend_m", 0.0), ("blend_exponent", -1.0), ("derivative_filter_s", -0.1),
                        ("heading_gain_scale", 0.0)):
        with pytest.raises(ParamError, match=name):
            BaselinePidGains(**{name: value})
    defaults = BaselinePidGains()
    for name, (lo, hi) in BASELINE_CONSTANT_BOUNDS.items():
        assert lo <= getattr(defaults, name) <= hi and lo < hi
    assert set(BASELINE_CONSTANT_BOUNDS) == set(BaselinePidGains.layout()) - {"k_p", "k_i", "k_d"}


def test_fig11_fair_is_fig11_with_tuned_constants_and_provenance():
    s11, fair = load_scenario("fig11"), load_scenario("fig11-fair")
    assert fair.replace(name="fig11", baseline_pid=s11.baseline_pid, title=s11.title, description=s11.description,
                        provenance={}, source=s11.source, path=s11.path) == s11
    assert fair.baseline_pid.to_vector()[:3].tolist() == s11.baseline_pid.to_vector()[:3].tolist()  # the paper's gains
    for name in fair.provenance["params"]:
        lo, hi = BASELINE_CONSTANT_BOUNDS[name]
        assert lo <= getattr(fair.baseline_pid, name) <= hi
    assert fair.provenance["objective_tuned_rounded"] < fair.provenance["objective_start"]
    assert 1 not in fair.provenance["training_seeds"]  # not fig11's own seed
    # the verdict's reconstruction keeps the paper's gains on both channels: s_phi is not tuned there
    assert "heading_gain_scale" not in fair.provenance["params"] and fair.baseline_pid.heading_gain_scale == 1.0


@pytest.mark.slow
def test_the_tuner_lowers_the_baselines_own_objective_on_a_short_case():
    from vrs_symbolic.tune.baseline import baseline_costs, tune_baseline

    short = load_scenario("fig11").replace(duration_s=12.0)
    pid, opt, prov = tune_baseline(short, ("bearing_blend_m", "derivative_filter_s"), seeds=(2,), max_iter=2,
                                   popsize=4, seed=0)
    start = baseline_costs(short, short.baseline_pid, (2,))[0]
    tuned = baseline_costs(short, pid, (2,))[0]  # an independent run at the written (rounded) value
    assert opt.value0 == pytest.approx(start, rel=1e-12)
    assert tuned < 0.95 * start and prov["objective_tuned_rounded"] == pytest.approx(tuned, rel=1e-12)
    assert pid.bearing_blend_m != short.baseline_pid.bearing_blend_m and pid.k_p == 0.56
    with pytest.raises(ParamError, match="individual_pid"):
        tune_baseline("fig10", ("bearing_blend_m", "blend_exponent"))
    with pytest.raises(ParamError, match="documented range"):
        tune_baseline(short, ("bearing_blend_m", "blend_exponent"), bounds={"bearing_blend_m": (0.001, 1.0)})
    with pytest.raises(ParamError, match="two constants"):
        tune_baseline(short, ("bearing_blend_m",))


def _row(err, force=100.0):
    return {"mean_pos_err_after_5s_m": err, "max_pos_err_after_5s_m": 3 * err, "link_force_max_n": force,
            "diverged": 0}


def test_fair_section_pairs_seeds_and_rests_its_verdict_on_the_tuned_reconstruction():
    """The section's cells against scipy's t interval and the Wilson closed form, on made-up runs."""
    from types import SimpleNamespace

    from scipy import stats

    from vrs_symbolic.report.fair_baseline import SWEEP_D0, fair_baseline_markdown

    def result(name, err):
        return SimpleNamespace(scenario=load_scenario(name)), _row(err)

    n = 10
    fig10 = [0.04 + 0.002 * k for k in range(n)]
    fair = [0.5 + 0.1 * k for k in range(n)]  # baseline / fig10 from 12.5 (run 0) to 24.1 (run 9): in [5, 20] or not
    shipped = [2.0] * n
    results = {"fig10": result("fig10", 0.041), "fig11": result("fig11", 2.24), "fig11-fair": result("fig11-fair", 0.6)}
    repeats = {"fig10": [_row(v) for v in fig10], "fig11": [_row(v) for v in shipped],
               "fig11-fair": [_row(v) for v in fair]}
    sweep = {d0: {"single": _row(0.3), "seeds": [_row(0.3)] * n} for d0 in SWEEP_D0 if d0 != 0.1}
    text = fair_baseline_markdown(results, repeats, sweep)
    line = next(x for x in text.splitlines() if x.startswith("| **`fig11-fair`"))
    cells = [c.strip() for c in line.split("|")[1:-1]]
    ratios = np.array(fig10) / np.array(fair)
    lo, hi = stats.t.interval(0.95, n - 1, loc=ratios.mean(), scale=stats.sem(ratios))
    assert cells[11] == f"{ratios.mean():.3g} [{lo:.3g}, {hi:.3g}]"
    k = int(sum(5 <= b / a <= 20 for a, b in zip(fig10, fair)))
    z = stats.norm.ppf(0.975)
    centre, half = (k + z * z / 2) / (n + z * z), z * np.sqrt(k * (n - k) / n + z * z / 4) / (n + z * z)
    assert cells[12] == f"{k} of {n} [{centre - half:.2f}, {centre + half:.2f}]"
    assert cells[6] == f"{0.041 / 0.6:.3f}" and cells[7] == "yes"  # 0.6 / 0.041 = 14.6, in [5, 20]
    assert "verdict rests on the tuned reconstruction, `fig11-fair`" in text
    verdict = ("**holds**" if centre - half > 0.5 else "does **not** hold" if centre + half < 0.5 else "**undecided**")
    assert verdict in text.split("verdict rests on")[1]
    # the shipped d_0 row reads fig11's own runs: 2.0 against 0.04.. -> baseline / fig10 of 50 down to 34: never holds
    shipped_line = next(x for x in text.splitlines() if x.startswith("| fig11 as shipped"))
    assert shipped_line.rstrip(" |").endswith(f"0 of {n} [0.00, {z * z / (n + z * z) + 0:.2f}]")
    assert "_Needs the runs" in fair_baseline_markdown({"fig10": results["fig10"]}, repeats, sweep)


@pytest.mark.slow
def test_vrs_tune_writes_the_baseline_scenario_and_refuses_mixed_params(tmp_path, capsys):
    from vrs_symbolic.cli import main

    out = tmp_path / "fig11-try.toml"
    assert main(["tune", "--scenario", "fig11", "--params", "bearing_blend_m,derivative_filter_s", "--seeds", "2",
                 "--max-iter", "1", "--popsize", "2", "--no-progress", "--file", str(out)]) == 0
    sc = load_scenario(out)
    assert sc.name == "fig11-try" and sc.controller == "individual_pid" and sc.provenance["training_seeds"] == [2]
    assert sc.provenance["params"] == ["bearing_blend_m", "derivative_filter_s"] and sc.baseline_pid.k_p == 0.56
    capsys.readouterr()
    assert main(["tune", "--scenario", "fig11", "--params", "bearing_blend_m,K_x"]) == 2
    assert "--params" in capsys.readouterr().err
    assert main(["tune", "--scenario", "fig11", "--params", "bearing_blend_m,blend_exponent", "--method", "ipopt"]) == 2
    assert "expected cma" in capsys.readouterr().err
