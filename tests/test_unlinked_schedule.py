"""A slot schedule in the unlinked loop (issue 21, "cases the toolkit was never tuned on"): a
formation without links runs its planned deformation with the moving-slot module period
(``module_period_function(..., moving_slots=True)``: the full eq (8), eq (12) of a moving slot).

References independent of the code under test: eq (2) written out here and differentiated by
finite differences along the run (the schedule's slots from its numpy splines, ``positions_at``,
not the CasADi interpolation the run is fed), wall distances on the straight path in closed form,
and the fixed-formation figures of the run before this change (stored)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.scenarios import Scenario
from vrs_symbolic.sim import simulate
from vrs_symbolic.symbolic.frames import MOVING_SLOT_ROWS, module_reference_function
from vrs_symbolic.symbolic.loop import MODULE_PERIOD_INPUTS, module_period_function

DOOR = {"s_start_m": 35.0, "s_end_m": 45.0, "width_m": 1.2}  # arrow3 is 8.7 m wide with its footprints


@functools.lru_cache(maxsize=None)
def door_run():
    sc = Scenario.from_dict({"name": "unlinked-door", "formation": "arrow3", "duration_s": 70.0,
                             "path": {"kind": "line", "length": 80.0}, "passage": [DOOR],
                             "formation_schedule": {"plan": True, "margin_m": 0.1, "transition_m": 10.0}})
    result = simulate(sc)
    return result, compute_metrics(result)


def test_an_unlinked_arrow3_runs_its_schedule_through_a_1_2_m_door():
    result, m = door_run()
    assert result.formation.n_links == 0 and not result.extra["links"]["enabled"]
    assert not m["diverged"] and result.vrs["s"][result.modules.k_end - 1] > 79.0  # through the door to the end
    assert m["corridor_min_clearance_m"] >= 0.0 and m["corridor_violation_s"] == 0.0
    assert m["transition_s"] > 10.0 and m["transition_mean_pos_err_m"] <= 0.06
    assert m["transition_link_stretch_max_m"] is None and m["link_stretch_max_m"] is None  # no links: null
    # independently, on the straight path (the x axis): a module whose centre is beside the door
    # (35 <= x <= 45) has its footprint inside the walls |y| <= 0.6
    X = result.modules.X[: result.modules.k_end, :, :2].reshape(-1, 2)
    beside = (X[:, 0] >= DOOR["s_start_m"]) & (X[:, 0] <= DOOR["s_end_m"])
    assert beside.sum() > 100
    r = result.formation.footprint_radius_m
    assert np.all(np.abs(X[beside, 1]) + r <= DOOR["width_m"] / 2 + 1e-9)
    assert min(DOOR["width_m"] / 2 - np.abs(X[beside, 1]) - r) == pytest.approx(m["corridor_min_clearance_m"], abs=0.03)


def _eq2(x, y, th, slot_xy):
    """Eq (2): p_F + R(th_F) p_iF, (N, 2)."""
    c, s = np.cos(th), np.sin(th)
    return np.array([x, y]) + slot_xy @ np.array([[c, s], [-s, c]])


def test_the_unlinked_moving_period_is_the_derivative_of_eq2_along_the_run():
    """At each control instant of the transition: the VRS moves on (a unicycle at its (v_F, omega_F))
    and s(t) = s_k + v_F t + a t^2 / 2 (a: its acceleration command, as the run's slots take it);
    the module reference speed and heading the run logged are those of the central difference of
    eq (2) (h = 1e-4 s), and omega_r that of the heading (eq (13))."""
    result, _ = door_run()
    mods, vrs, sched = result.modules, result.vrs, result.extra["schedule"]
    K = mods.k_end
    s, v, a, w = (np.asarray(vrs[k], float)[:K] for k in ("s", "v", "accel", "omega"))
    x, y, th = (np.asarray(vrs[k], float)[:K] for k in ("x", "y", "th"))
    moving = np.flatnonzero([sched.window_at(float(sk)) is not None for sk in s])
    assert len(moving) > 100

    def p(k, t, frozen=False):
        st = s[k] if frozen else s[k] + v[k] * t + a[k] * t * t / 2
        return _eq2(x[k] + v[k] * t * np.cos(th[k]), y[k] + v[k] * t * np.sin(th[k]), th[k] + w[k] * t,
                    sched.positions_at(float(st)))

    def velocity(k, t, h=1e-4, frozen=False):
        return (p(k, t + h, frozen) - p(k, t - h, frozen)) / (2 * h)

    q_r, V_r = mods.logs["q_r"], mods.logs["V_r"]
    worst = {"p": 0.0, "v": 0.0, "th": 0.0, "omega": 0.0, "slot_rate": 0.0}
    for k in moving[::2]:
        fd = velocity(k, 0.0)
        speed = np.hypot(fd[:, 0], fd[:, 1])
        worst["p"] = max(worst["p"], np.max(np.abs(q_r[k, :, :2] - p(k, 0.0))))
        worst["v"] = max(worst["v"], np.max(np.abs(V_r[k, :, 0] - speed)))
        fast = speed > 0.2  # eq (13) holds th_r below v_hold; its rate is ill-conditioned near rest
        dth = np.angle(np.exp(1j * (q_r[k, :, 2] - np.arctan2(fd[:, 1], fd[:, 0]))))
        worst["th"] = max(worst["th"], np.max(np.abs(dth[fast]), initial=0.0))
        hh = 1e-3
        ahead, behind = velocity(k, hh), velocity(k, -hh)
        rate = np.angle(np.exp(1j * (np.arctan2(ahead[:, 1], ahead[:, 0]) - np.arctan2(behind[:, 1], behind[:, 0])))) / (2 * hh)
        worst["omega"] = max(worst["omega"], np.max(np.abs(V_r[k, fast, 1] - rate[fast]), initial=0.0))
        worst["slot_rate"] = max(worst["slot_rate"], np.max(np.abs(fd - velocity(k, 0.0, frozen=True))))
    assert worst["p"] <= 1e-9, worst
    assert worst["v"] <= 1e-6 and worst["th"] <= 1e-6, worst
    # the VRS's acceleration is left out of omega_r (frames.moving_slot_heading_rate), not the slot's
    assert worst["omega"] <= 1e-3, worst
    # what the fixed slot's eq (8) would miss: the l-dot and theta-dot terms are large here
    assert worst["slot_rate"] > 0.5, worst


def test_resting_moving_slots_give_the_fixed_module_period_bit_for_bit():
    fixed = module_period_function(substeps=3)
    moving = module_period_function(substeps=3, moving_slots=True)
    assert fixed.name() != moving.name() and "_moving" in moving.name()
    i = MODULE_PERIOD_INPUTS.index("slots")
    assert fixed.size1_in(i) == 2 and moving.size1_in(i) == len(MOVING_SLOT_ROWS)
    rng = np.random.default_rng(11)
    for _ in range(5):
        args = [rng.uniform(0.5, 1.5, size=fixed.size_in(j)) for j in range(fixed.n_in())]
        args[MODULE_PERIOD_INPUTS.index("dt")] = np.array([[0.1]])
        a = fixed(*args)
        args[i] = np.vstack([args[i], np.zeros((4, 1))])
        b = moving(*args)
        for u, z in zip(a, b):
            assert np.array_equal(np.array(u), np.array(z))
    with pytest.raises(TypeError, match="moving_slots"):
        module_period_function(moving_slots=1)
    with pytest.raises(TypeError, match="moving_slots"):
        module_reference_function("vrs", moving_slots="yes")


def test_a_fixed_unlinked_run_is_unchanged_and_never_builds_the_moving_period(monkeypatch):
    """fig9-20hz (arrow3, no links) over 30 s: the figures of the run before the moving-slot
    period existed (main at df81ace, this machine), and the fixed period only."""
    from vrs_symbolic.sim import modules

    built = []
    real = modules.compiled_module_period

    def spy(options, substeps, backend="compiled", moving_slots=False):
        built.append(moving_slots)
        return real(options, substeps, backend, moving_slots)

    monkeypatch.setattr(modules, "compiled_module_period", spy)
    result = simulate("fig9-20hz", duration_s=30.0)
    m = compute_metrics(result)
    assert built == [False]
    assert "schedule" not in result.extra and result.modules.k_end == 601
    assert m["mean_pos_err_m"] == pytest.approx(0.24128284453440274, rel=1e-9)  # a regression pin: loose enough for another libm
    assert m["max_pos_err_m"] == pytest.approx(1.4695291637682457, rel=1e-9)  # a regression pin: loose enough for another libm
    assert m["mean_pos_err_after_5s_m"] == pytest.approx(0.1679902792606969, rel=1e-9)  # a regression pin: loose enough for another libm


def test_simulate_modules_checks_the_shape_of_moving_slots():
    from vrs_symbolic.params import load_gains
    from vrs_symbolic.sim.modules import LoopParameters, simulate_modules

    params = LoopParameters.from_gain_set(load_gains("paper"))
    pose, vel = np.zeros((4, 3)), np.zeros((4, 2))
    with pytest.raises(ValueError, match=r"slots: expected shape \(2, N\) or \(4, 6, N\)"):
        simulate_modules(pose, vel, np.zeros((3, 6, 2)), np.zeros((2, 5)), params, dt=0.1, substeps=2)
    with pytest.raises(ValueError, match="finite"):
        simulate_modules(pose, vel, np.full((4, 6, 2), np.nan), np.zeros((2, 5)), params, dt=0.1, substeps=2)


EIGHT = {"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1}


@pytest.mark.parametrize("passage", [
    {"s_start_m": 25.0, "s_end_m": 40.0, "width_m": 2.0},  # curved
    {"s_start_m": 30.0, "s_end_m": 38.0, "width_m": 1.2, "offset_m": 0.2},  # curved, off-centre
])
def test_an_unlinked_arrow3_through_passages_of_the_figure_eight(passage):
    sc = Scenario.from_dict({"name": "arrow3-eight", "formation": "arrow3", "duration_s": 60.0, "gains": "paper",
                             "path": EIGHT, "vrs": {"initial_pose": [0.0, 0.0, 0.0]},
                             "overrides": {"pursuit": {"v_max": 1.0, "v_min": 0.2}}, "passage": [passage],
                             "formation_schedule": {"plan": True, "margin_m": 0.1, "transition_m": 10.0}})
    result = simulate(sc)
    m = compute_metrics(result)
    assert not m["diverged"] and m["transition_link_stretch_max_m"] is None
    assert m["corridor_min_clearance_m"] >= 0.0 and m["corridor_violation_s"] == 0.0
    assert m["transition_mean_pos_err_m"] <= 0.06
    # independently: distances to the path sampled every 5 mm, for the module centres beside the passage
    n = result.modules.k_end
    near = np.flatnonzero((result.vrs["s"][:n] >= passage["s_start_m"] - 3) & (result.vrs["s"][:n] <= passage["s_end_m"] + 3))
    X = result.modules.X[near, :, :2].reshape(-1, 2)
    s = np.linspace(0.0, result.path.length, int(result.path.length / 0.005) + 1)
    xy = result.path.point_at(s)
    j = np.array([int(np.argmin(np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1]))) for p in X])
    d = np.hypot(xy[j, 0] - X[:, 0], xy[j, 1] - X[:, 1])
    beside = (s[j] >= passage["s_start_m"]) & (s[j] <= passage["s_end_m"])
    assert beside.sum() > 100
    # unsigned distances: the wall nearer to the line (half - |offset|) bounds both sides
    half, off = passage["width_m"] / 2, passage.get("offset_m", 0.0)
    assert np.all(d[beside] + result.formation.footprint_radius_m <= half + abs(off) + 0.01)
