"""Planning around the VRS as it runs (issue 21, ``schedule/vrs_aware.py``): the linear pieces
against closed forms, then the exp1 corner cases end to end (slow)."""

import numpy as np
import pytest

from vrs_symbolic.paths import Path
from vrs_symbolic.schedule.schedule import ScheduleWindow
from vrs_symbolic.schedule.vrs_aware import linearised_offsets, spline_weights


def test_spline_weights_give_the_schedules_own_interpolation():
    rng = np.random.default_rng(4)
    stations = np.linspace(10.0, 20.0, 11)
    x, y = rng.normal(size=(3, 11)), rng.normal(size=(3, 11))
    window = ScheduleWindow(stations, x, y, None, None)
    s = np.linspace(10.0, 20.0, 57)
    W = spline_weights(stations, s)
    expected = np.stack([window.positions(float(v))[0] for v in s])  # (n, N, 2), the schedule's splines
    assert np.allclose(W @ x.T, expected[..., 0], atol=1e-12) and np.allclose(W @ y.T, expected[..., 1], atol=1e-12)
    assert np.allclose(W.sum(axis=1), 1.0, atol=1e-12)  # a constant shape stays constant


def test_linearised_offsets_on_a_circle_against_the_closed_form():
    """On a circle of radius R about c, a point w is R - |w - c| left of the path (ccw): the linear
    model's value at p0 is exact and its error at p0 + dp shrinks as |dp|^2."""
    R = 20.0
    path = Path.from_spec({"kind": "circle", "radius": R, "center": [0.0, 0.0], "ds": 0.01, "laps": 0.5})
    rng = np.random.default_rng(7)
    n, N = 5, 3
    s = rng.uniform(5.0, 50.0, n)
    pts = path.point_at(s)
    pose = np.column_stack([pts, [path.heading_at(float(v)) for v in s]])
    pose[:, :2] += rng.normal(scale=0.3, size=(n, 2))  # a VRS off its path,
    pose[:, 2] += rng.normal(scale=0.6, size=n)  # and off its heading
    p0 = rng.normal(scale=0.8, size=(n, N, 2))

    def exact(p):
        c, sn = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
        w = pose[:, None, :2] + np.stack([c * p[..., 0] - sn * p[..., 1], sn * p[..., 0] + c * p[..., 1]], axis=2)
        return R - np.hypot(w[..., 0], w[..., 1])

    A, base, _ = linearised_offsets(path, pose, p0, s)
    assert np.allclose(base + np.sum(A * p0, axis=2), exact(p0), atol=2e-4)  # the polyline's chord error at ds
    for h in (0.2, 0.1, 0.05):
        dp = h * rng.normal(size=(n, N, 2))
        error = np.abs(base + np.sum(A * (p0 + dp), axis=2) - exact(p0 + dp))
        # second order: |w - c| - its tangent plane is at most |dp|^2 / (2 |w - c|), |w - c| > R - 4
        assert np.all(error <= np.sum(dp**2, axis=2) / (2 * (R - 4.0)) + 1e-6)


@pytest.mark.slow
def test_at_exp1s_corner_a_plan_around_the_vrs_runs_where_a_plan_for_the_path_was_refused():
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.params import ParamError
    from vrs_symbolic.report.passage import HELD_OUT_CASES, held_out_scenario
    from vrs_symbolic.schedule import run as schedule_run
    from vrs_symbolic.sim import simulate

    cases = {c[0]: c for c in HELD_OUT_CASES}
    arrow = held_out_scenario(cases["arrow3-compact at exp1's 135 deg corner"])
    result = simulate(arrow)
    m = compute_metrics(result)
    assert result.extra["schedule"].meta["replanned_around_vrs"] >= 1
    assert m["corridor_min_clearance_m"] >= 0.0 and m["corridor_violation_s"] == 0.0 and not m["diverged"]
    # the plan for a VRS on its path alone: refused, a reference past the wall (the figure of before)
    real = schedule_run.run_schedule
    plan_for_path = lambda sc, gs, path, fm, corridor, vrs_for=None: real(sc, gs, path, fm, corridor)  # noqa: E731
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(schedule_run, "run_schedule", plan_for_path)
        with pytest.raises(ParamError, match="leave the corridor"):
            simulate(arrow)
    # the VRS itself 0.6 m off a 1.3 m passage: no plan mends it, and the refusal says it tried
    with pytest.raises(ParamError, match="planned again around the VRS as it runs, it found no schedule"):
        simulate(held_out_scenario(cases["parallel2 at exp1's 135 deg corner"]))


def test_a_ctrl_c_inside_the_planners_ipopt_is_not_swallowed(monkeypatch):
    """casadi's ipopt catches SIGINT and returns (a plan would run on, and `vrs reproduce` with it):
    the planner holds the signal over each solve and raises it after."""
    import os
    import signal
    import threading

    import casadi as ca

    from vrs_symbolic.sim.scenario_plan import plan_scenario

    real = ca.Opti.solve
    sent = []

    def solve_with_a_ctrl_c(self):  # the signal lands inside the passage's big NLP, ipopt at work
        if self.nx > 200 and not sent:
            sent.append(threading.Timer(0.1, lambda: os.kill(os.getpid(), signal.SIGINT)))
            sent[0].start()
        return real(self)

    monkeypatch.setattr(ca.Opti, "solve", solve_with_a_ctrl_c)
    try:
        with pytest.raises(KeyboardInterrupt):
            plan_scenario("passage-cross9")
    finally:
        for timer in sent:
            timer.cancel()
    assert sent
