"""The compiled VRS follower (symbolic/follower.py, sim/follower.py) against independent references.

References: the Python follower of :func:`simulate_vrs` (``search="python"``: the numpy path code
of :class:`vrs_symbolic.paths.Path` and one VRS step per call), closed forms on a straight line
and a circle, and the period Function called period by period for the stretch.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np
import pytest

from vrs_symbolic.params import GainSet, PursuitGains
from vrs_symbolic.paths import Path
from vrs_symbolic.paths.table import default_window, path_table
from vrs_symbolic.sim import follower as follower_module
from vrs_symbolic.sim.follower import LOOKAHEAD_SIZED_M, STRETCH, follower_sizes
from vrs_symbolic.sim.vrs import END_TOLERANCE_M, VRS_COLUMNS, simulate_vrs
from vrs_symbolic.symbolic.follower import (FOLLOWER_INPUTS, FOLLOWER_ROW, FOLLOWER_STATE, follower_period_function,
                                            follower_stretch_function)

TOL_M = 1e-9


def _figure_eight():
    return Path.from_spec({"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1})  # fig10's


def _both(path, gains, **kw):
    return (simulate_vrs(path, gains, search="compiled", **kw), simulate_vrs(path, gains, search="python", **kw))


def _assert_same_run(got, ref, tol=TOL_M):
    assert len(got) == len(ref)
    assert (got.reached_end, got.diverged, got.lost_path) == (ref.reached_end, ref.diverged, ref.lost_path)
    for c in VRS_COLUMNS:
        np.testing.assert_allclose(got[c], ref[c], rtol=0, atol=tol, err_msg=c)


def test_fig10s_figure_eight_matches_the_python_follower():
    # 64 s at 10 Hz: 641 instants, ten stretches of 64 and one period of an eleventh
    got, ref = _both(_figure_eight(), GainSet().pursuit, initial_pose=(2.0, 5.0, 0.0), dt=0.1, duration=64.0)
    assert len(got) == 641 and len(got) % STRETCH != 0
    _assert_same_run(got, ref)


def test_a_straight_line_is_followed_on_the_line_and_ends_at_its_end():
    heading, length = 0.3, 40.0
    path = Path.from_spec({"kind": "line", "start": [0.0, 0.0], "heading": heading, "length": length})
    got, ref = _both(path, PursuitGains(v_max=3.0), initial_pose=[0, 0, heading], duration=200.0)
    _assert_same_run(got, ref)
    # closed form: started on the line heading along it, the VRS stays on it (no lateral motion at all)
    xy = np.column_stack([got["x"], got["y"]])
    lateral = xy @ np.array([-math.sin(heading), math.cos(heading)])
    along = xy @ np.array([math.cos(heading), math.sin(heading)])
    assert np.max(np.abs(lateral)) < 1e-9
    np.testing.assert_allclose(got["th"], heading, rtol=0, atol=1e-9)
    # its progress is the distance travelled, up to the end (where the projection stops)
    before = along < length
    np.testing.assert_allclose(got["s"][before], along[before], rtol=0, atol=1e-9)
    assert np.max(np.abs(got["cross_track"][before])) < 1e-9
    # and it stops at the end: within the end tolerance (it may roll past it: the distance to the end), at rest
    assert got.reached_end and not got.diverged
    assert abs(along[-1] - length) < END_TOLERANCE_M and abs(got["v"][-1]) < 0.02
    np.testing.assert_allclose(np.abs(got["cross_track"][~before]), along[~before] - length, rtol=0, atol=1e-9)


def test_a_circle_is_lapped_at_its_radius():
    R = 10.0
    path = Path.from_spec({"kind": "circle", "radius": R})
    got, ref = _both(path, PursuitGains(v_max=2.0), initial_pose=[R, 0.0, math.pi / 2], duration=60.0)
    _assert_same_run(got, ref)
    assert not got.reached_end and got["s"][-1] > path.length  # more than one lap, progress unwrapped
    # closed form: the distance to the centre is the radius minus the cross-track (left of the path: inside)
    r = np.hypot(got["x"], got["y"])
    np.testing.assert_allclose(r, R - got["cross_track"], rtol=0, atol=2e-3)  # the polygon's sagitta at ds
    assert np.max(np.abs(got["cross_track"][50:])) < 0.2


def test_one_lap_stop_and_divergence_stop_at_the_python_followers_step():
    path, gains = _figure_eight(), GainSet().pursuit
    kw = dict(initial_pose=(2.0, 5.0, 0.0), dt=0.1, duration=400.0)
    got, ref = _both(path, gains, stop_at_s=path.length, **kw)
    assert got.reached_end and got["s"][-1] >= path.length > got["s"][-2]
    _assert_same_run(got, ref)
    # started on the path heading backwards: the cross-track grows while the VRS turns, past a bound of 0.3 m
    start = (*path.point_at(0.0), path.heading_at(0.0) + math.pi)
    got, ref = _both(path, gains, initial_pose=start, dt=0.1, duration=60.0, divergence_bound_m=0.3)
    assert got.diverged and len(got) > 2 and abs(got["cross_track"][0]) < 0.3
    _assert_same_run(got, ref)


@pytest.mark.parametrize("w2, pattern", [(2, [0]), (24, [7, 0])])
def test_a_search_cut_by_its_window_runs_on_the_python_follower(monkeypatch, w2, pattern):
    # a look-ahead window too small: path_search says so and the cut period runs on the Python follower, then the
    # compiled one again; a cut on a stretch's first period hands the rest of the run to the Python follower.
    # fig10's L_d grows from 1.8 m: 24 segments of 0.25 m hold the look-ahead for 7 periods, 2 for none
    monkeypatch.setattr(follower_module, "compiled_follower", lambda n, w1, _w2, *a, real=follower_module.compiled_follower:
                        real(n, w1, w2, *a))
    fitted = []
    real_stretch = follower_module.CompiledFollower.stretch

    def spy(self, z, p):
        Z, rows = real_stretch(self, z, p)
        ok = rows[:, follower_module.ROW["lookahead_ok"]] == 1
        fitted.append(int(np.argmin(ok)) if not ok.all() else len(ok))
        return Z, rows

    monkeypatch.setattr(follower_module.CompiledFollower, "stretch", spy)
    got, ref = _both(_figure_eight(), GainSet().pursuit, initial_pose=(2.0, 5.0, 0.0), dt=0.1, duration=30.0)
    assert fitted == pattern  # the periods each compiled call served before its cut
    _assert_same_run(got, ref)


def test_speed_cap_runs_and_untabled_paths_take_the_python_follower(monkeypatch):
    def no_compiled(*args, **kwargs):
        raise AssertionError("the compiled follower was built")

    monkeypatch.setattr(follower_module, "compiled_follower", no_compiled)
    gains = GainSet().pursuit
    path = Path(np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [6.0, 0.0]]), [0.0, 1.0, 3.0, 6.0], 6.0)
    run = simulate_vrs(path, gains, initial_pose=(0.0, 0.0, 0.0), duration=5.0)  # stations not at k ds
    assert len(run) > 1
    simulate_vrs(_figure_eight(), gains, initial_pose=(2.0, 5.0, 0.0), duration=2.0, speed_cap=(1.5, 2.0))
    simulate_vrs(_figure_eight(), gains, initial_pose=(2.0, 5.0, 0.0), duration=2.0, v_max_at=lambda s: 0.5)
    with pytest.raises(ValueError, match="search"):
        simulate_vrs(_figure_eight(), gains, initial_pose=(2.0, 5.0, 0.0), duration=2.0, search="numpy")


@functools.lru_cache(maxsize=None)
def _period(n_max, w1, w2):
    return follower_period_function(n_max, w1, w2, 10)


def test_the_stretch_is_its_period_called_period_by_period():
    path, gains = _figure_eight(), GainSet().pursuit
    n_max, w1, w2 = follower_sizes(path, gains)
    period = _period(n_max, w1, w2)
    K = 7
    stretch = follower_stretch_function(period, K)
    xy, info = path_table(path, n_max)
    shared = {"path_xy": xy, "path_info": info, "window": default_window(path), "pursuit": gains.to_vector(),
              "dt": 0.1, "s_remaining_max": 1e9}
    z0 = np.array([2.0, 5.0, 0.0, 0.4, 0.0, 0.0, path.project((2.0, 5.0))[0]])
    assert len(z0) == len(FOLLOWER_STATE) and list(stretch.name_in()) == list(FOLLOWER_INPUTS)
    out = stretch.call({"z": z0, **shared})
    Z, rows = np.asarray(out["Z"]), np.asarray(out["rows"])
    assert Z.shape == (len(FOLLOWER_STATE), K) and rows.shape == (len(FOLLOWER_ROW), K)
    z = z0
    for j in range(K):
        one = period.call({"z": z, **shared})
        np.testing.assert_array_equal(np.asarray(one["row"]).ravel(), rows[:, j])
        z = np.asarray(one["z_next"]).ravel()
        np.testing.assert_array_equal(z, Z[:, j])
    # and the period is path_search then vrs_closed_step: its row holds the projection the numpy code finds
    s_proj, _, cross = path.project(z0[:2], z0[6])
    np.testing.assert_allclose(rows[FOLLOWER_ROW.index("s"), 0], s_proj, rtol=0, atol=TOL_M)
    np.testing.assert_allclose(rows[FOLLOWER_ROW.index("cross_track"), 0], cross, rtol=0, atol=TOL_M)
    assert np.all(rows[FOLLOWER_ROW.index("window_ok")] == 1) and np.all(rows[FOLLOWER_ROW.index("lookahead_ok")] == 1)


def test_sizes_are_powers_of_two_that_hold_the_windows():
    path, gains = _figure_eight(), GainSet().pursuit
    n_max, w1, w2 = follower_sizes(path, gains)
    for n in (n_max, w1, w2):
        assert n & (n - 1) == 0
    assert n_max >= path.n
    back, ahead = default_window(path)
    assert w1 >= (back + ahead) / path.ds + 2
    L = min(gains.L_max, LOOKAHEAD_SIZED_M)
    assert w2 >= (3 * L + 2 * path.ds) / path.ds + 2 and w2 < 2 * ((3 * L + 2 * path.ds) / path.ds + 3)
    assert isinstance(_period(n_max, w1, w2), ca.Function)


def test_a_plan_names_the_follower_it_runs_among_its_builds():
    import dataclasses

    from vrs_symbolic.sim import plan_run

    plan = plan_run("fig10")
    recipes = [r for r, _ in plan.run_recipes()]
    assert recipes[0].startswith("follower_stretch_function(follower_period_function(")
    assert len(recipes) == 2  # the follower and the linked step
    # a rate-aware speed cap runs the Python follower: no follower build is asked for
    capped = dataclasses.replace(plan, gains=dataclasses.replace(
        plan.gains, rate_aware_options=dataclasses.replace(plan.gains.rate_aware_options, speed_cap=True)))
    assert capped.vrs_recipe() is None
