"""The on-board path search (symbolic/pathsearch.py) against the numpy path code of paths/.

The reference is :class:`vrs_symbolic.paths.Path` (project, curvature_ahead, lookahead_point,
remaining) and the simulator's VRS follower, which uses it; the Function is evaluated by
CasADi on the same inputs (mapped over the samples).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest

from vrs_symbolic.params import GainSet
from vrs_symbolic.paths import Path
from vrs_symbolic.paths._checks import PathError
from vrs_symbolic.paths.table import default_window, path_table
from vrs_symbolic.sim.vrs import simulate_vrs
from vrs_symbolic.symbolic.pathsearch import PATH_PROJECTION, PATH_STATUS, path_search_function
from vrs_symbolic.symbolic.pursuit import lookahead_function

N_MAX = 1200
TOL_M = 1e-9


@functools.lru_cache(maxsize=None)
def _search(n_max=N_MAX, window=256, look=256):
    return path_search_function(n_max, window, look)


def _figure_eight():
    return Path.from_spec({"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1})  # fig10's, closed


def _open_path():
    x = np.linspace(0, 60, 40)
    return Path.from_waypoints(np.column_stack([x, 6 * np.sin(x / 8)]), ds=0.25)


def _evaluate(path, p, v, s_prev, window=None, f=None):
    """The Function on k samples: one (k, size) array per output."""
    f = f or _search()
    xy, info = path_table(path, f.numel_in(3) // 2)
    window = default_window(path) if window is None else np.asarray(window, float)
    k = len(v)
    mapped = f.map(k)
    out = mapped(ca.DM(np.asarray(p, float).T), ca.DM(np.asarray(v, float)[None, :]),
                 ca.DM(np.asarray(s_prev, float)[None, :]), ca.DM(xy), ca.DM(info), ca.DM(window),
                 ca.DM(GainSet().pursuit.to_vector()))
    return [np.asarray(o, float).reshape(-1, k).T for o in out]


def _reference(path, p, v, s_prev):
    """What the numpy follower computes for the same inputs."""
    look = lookahead_function()
    pv = GainSet().pursuit.to_vector()
    rows = []
    for pk, vk, sk in zip(p, v, s_prev):
        s_proj, dist, cross = path.project(pk, sk)
        kappa = path.curvature_ahead(s_proj)
        L_d = float(look(vk, kappa, pv))
        target, s_t = path.lookahead_point(pk, s_proj, L_d)
        rows.append([s_proj, dist, cross, kappa, L_d, target[0], target[1], s_t, path.remaining(s_proj)])
    return np.array(rows)


def _compare(path, p, v, s_prev):
    out = _evaluate(path, p, v, s_prev)
    got = np.column_stack([out[0][:, :3], out[1], out[2], out[3], out[4], out[5]])
    ref = _reference(path, p, v, s_prev)
    assert np.all(out[6] == 1), "every sample fits the windows"
    finite = np.isfinite(ref)
    assert np.array_equal(np.isfinite(got), finite)  # s_remaining = +inf on the closed path, exactly there
    np.testing.assert_allclose(got[finite], ref[finite], rtol=0, atol=TOL_M)
    return out


def _samples(path, rng, n, spread, s_range):
    s_prev = rng.uniform(*s_range, n)
    base = path.point_at(s_prev)
    p = base + rng.normal(0, spread, size=(n, 2))
    return p, rng.uniform(-0.5, 5, n), s_prev


def test_ports_are_documented_layouts():
    f = _search()
    assert [f.name_out(j) for j in range(f.n_out())] == ["projection", "kappa", "L_d", "target", "s_target",
                                                        "s_remaining", "status"]
    assert f.numel_out(0) == len(PATH_PROJECTION) and f.numel_out(6) == len(PATH_STATUS)
    assert f.numel_in(3) == 2 * N_MAX


def test_open_path_matches_numpy_including_its_end():
    path = _open_path()
    rng = np.random.default_rng(11)
    # along the path, near it and off it (look-ahead fallback), and around and past its end
    p, v, s_prev = _samples(path, rng, 300, 1.0, (0, path.length))
    p_far, v_far, s_far = _samples(path, rng, 60, 30.0, (0, path.length))
    p_end, v_end, s_end = _samples(path, rng, 120, 0.5, (path.length - 6, path.length + 3))
    beyond = path.point_at(path.length) + np.array([[2.0, 0.3], [5.0, -1.0], [0.5, 0.0]])
    p = np.vstack([p, p_far, p_end, beyond])
    v = np.concatenate([v, v_far, v_end, [1.0, 2.0, 0.3]])
    s_prev = np.concatenate([s_prev, s_far, s_end, [path.length] * 3])
    out = _compare(path, p, v, s_prev)
    s_target = out[4][:, 0]
    assert np.any(s_target == path.length)  # the end point is the target near the end (the circle leaves the path)
    assert np.all(out[5][:, 0] >= 0)


def test_closed_lap_matches_numpy_across_the_wrap_around():
    path = _figure_eight()
    rng = np.random.default_rng(12)
    p, v, s_prev = _samples(path, rng, 300, 1.0, (0, 2 * path.length))  # unwrapped progress, two laps
    p_w, v_w, s_w = _samples(path, rng, 100, 0.5, (path.length - 3, path.length + 3))  # across s = length
    out = _compare(path, np.vstack([p, p_w]), np.concatenate([v, v_w]), np.concatenate([s_prev, s_w]))
    s_proj = out[0][:, 0]
    assert np.any(s_proj > path.length) and np.all(np.isinf(out[5][:, 0]))


def test_the_centre_of_the_figure_eight_keeps_its_branch():
    # at the crossing both branches are at the same distance: the window keeps the projection on its own
    path = _figure_eight()
    s_cross = [s for s in np.linspace(0, path.length, 2000) if np.hypot(*path.point_at(s)) < 0.2]
    s_prev = np.array([s_cross[0] - 0.5, s_cross[-1] - 0.5])
    p = np.zeros((2, 2))
    out = _compare(path, p, np.array([1.0, 1.0]), s_prev)
    assert abs(out[0][0, 0] - out[0][1, 0]) > 10  # two different arc lengths for the same point


def test_replays_the_simulators_follower_on_fig10():
    # the VRS follower of the simulator (numpy path code) on fig10's path: the Function, fed the logged
    # position, speed and previous projection, gives the logged projection, cross-track, curvature and L_d
    path = _figure_eight()
    gains = GainSet()
    run = simulate_vrs(path, gains.pursuit, initial_pose=(2.0, 5.0, 0.0), dt=0.1, duration=40.0, search="python")
    log = run.data
    s = np.asarray(log["s"])
    p = np.column_stack([log["x"], log["y"]])[1:]
    out = _evaluate(path, p, np.asarray(log["v"])[1:], s[:-1])
    np.testing.assert_allclose(out[0][:, 0], s[1:], rtol=0, atol=TOL_M)
    np.testing.assert_allclose(out[0][:, 2], np.asarray(log["cross_track"])[1:], rtol=0, atol=TOL_M)
    np.testing.assert_allclose(out[1][:, 0], np.asarray(log["kappa"])[1:], rtol=0, atol=TOL_M)
    np.testing.assert_allclose(out[2][:, 0], np.asarray(log["L_d"])[1:], rtol=0, atol=TOL_M)


def test_a_window_too_small_for_the_spacing_is_reported():
    path = _open_path()
    small = path_search_function(N_MAX, 8, 8)
    out = _evaluate(path, path.point_at(10.0)[None, :], np.array([1.0]), np.array([10.0]), f=small)
    assert out[6][0, 0] == 0  # (2 + 10) m at ds = 0.25 m is 50 segments, not 8
    ok = _evaluate(path, path.point_at(10.0)[None, :], np.array([1.0]), np.array([10.0]),
                   window=[0.5, 1.0], f=small)
    assert ok[6][0, 0] == 1


def test_path_table_rejects_what_the_table_cannot_hold():
    path = _open_path()
    with pytest.raises(PathError, match="n_max"):
        path_table(path, path.n - 1)
    with pytest.raises(TypeError, match="path"):
        path_table(np.zeros((3, 2)), 10)
    with pytest.raises(PathError, match="stations"):
        path_table(Path(np.array([[0, 0], [1, 0], [3, 0]]), [0.0, 1.0, 3.0], 3.0), 10)
    xy, info = path_table(path, path.n + 5)
    assert xy.size == 2 * (path.n + 5) and list(info) == [path.n, path.ds, path.length, 0.0]


def test_path_search_and_vrs_step_reproduce_the_simulated_vrs():
    # the VRS follower as a module that runs it on board would: path_search then the exported vrs_step, period
    # after period with their own state, against the simulator's follower (numpy path code) on fig10's path
    from vrs_symbolic.codegen.onboard import VRS_STEP_SUBSTEPS
    from vrs_symbolic.symbolic.loop import vrs_step_function

    path, gains = _figure_eight(), GainSet()
    dt, steps = 0.1, 300
    run = simulate_vrs(path, gains.pursuit, initial_pose=(2.0, 5.0, 0.0), dt=dt, duration=steps * dt,
                       substeps=VRS_STEP_SUBSTEPS, search="python")
    search, step = _search(), vrs_step_function(VRS_STEP_SUBSTEPS)
    xy, info = path_table(path, N_MAX)
    pv, window = gains.pursuit.to_vector(), default_window(path)
    x, pid = np.array([2.0, 5.0, 0.0, 0.0]), np.zeros(2)
    s_prev = path.project(x[:2])[0]  # the start: the simulator's global search
    xs = []
    for _ in range(steps + 1):
        xs.append(x)
        out = [np.asarray(o).ravel() for o in search(x[:2], x[3], s_prev, xy, info, window, pv)]
        s_prev = out[0][0]
        s_rem = 1e9 if np.isinf(out[5][0]) else out[5][0]  # the simulator's finite stand-in on a closed path
        res = step(x, out[3], s_rem, pid, pv, dt)
        x, pid = np.asarray(res[0]).ravel(), np.asarray(res[1]).ravel()
    logged = np.column_stack([run.data[k] for k in ("x", "y", "th", "v")])
    assert logged.shape == (steps + 1, 4)
    np.testing.assert_allclose(np.array(xs), logged, rtol=0, atol=1e-9)
