"""The loops in stretches of periods (stretch_periods of simulate_linked_trials and simulate_modules) against period by period.

The reference is the same loop with ``stretch_periods=1`` (one call of the compiled step per
period, the loop as it was): a stretch calls the same compiled step on the same inputs, so every
logged number must be equal, bit for bit, and a run must end at the same period.
"""

from __future__ import annotations

import numpy as np
import pytest

import vrs_symbolic.sim.linked as linked
from vrs_symbolic.sim import simulate
from vrs_symbolic.sim.linked import simulate_linked_trials
from vrs_symbolic.symbolic.follower import stretch_function

_FIELDS = ("X", "C", "X_end", "reading_error")


def _capture(monkeypatch, **run):
    """The arguments simulate_linked_trials gets for a fig10 run (and that run)."""
    seen = {}
    real = linked.simulate_linked_trials

    def spy(*args, **kwargs):
        seen["args"], seen["kwargs"] = args, kwargs
        return real(*args, **kwargs)

    monkeypatch.setattr(linked, "simulate_linked_trials", spy)
    result = simulate("fig10", **run)
    monkeypatch.setattr(linked, "simulate_linked_trials", real)
    return seen["args"], seen["kwargs"], result


def _assert_equal_runs(a, b):
    assert a.k_end == b.k_end and a.diverged == b.diverged
    for name in _FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in a.logs:
        np.testing.assert_array_equal(a.logs[name], b.logs[name], err_msg=name)
    for name in ("force", "separation", "measured", "lateral_velocity"):
        np.testing.assert_array_equal(getattr(a.links, name), getattr(b.links, name), err_msg=name)


def test_stretches_give_fig10s_run_period_by_period(monkeypatch):
    args, kwargs, _ = _capture(monkeypatch, duration_s=13.0)  # 131 periods: two stretches of 64 and a tail of 3
    assert len(args[0]) == 131
    by_period = simulate_linked_trials(*args, **{**kwargs, "stretch_periods": 1})
    for S in (64, 7):
        _assert_equal_runs(simulate_linked_trials(*args, **{**kwargs, "stretch_periods": S})[0], by_period[0])


def test_a_run_that_diverges_inside_a_stretch_ends_at_that_period(monkeypatch):
    args, kwargs, _ = _capture(monkeypatch, duration_s=13.0)
    # fig10's module error reaches 0.33 m: a bound of 0.1 m ends the run early, mid-stretch
    kw = {**kwargs, "divergence_bound_m": 0.1}
    ref = simulate_linked_trials(*args, **{**kw, "stretch_periods": 1})[0]
    got = simulate_linked_trials(*args, **{**kw, "stretch_periods": 16})[0]
    assert ref.diverged and 0 < ref.k_end < 131 and ref.k_end % 16 != 0
    _assert_equal_runs(got, ref)


def test_trials_side_by_side_end_on_their_own(monkeypatch):
    args, kwargs, _ = _capture(monkeypatch, duration_s=8.0)
    vrs_pose, vrs_velocity, slots, X0 = args[:4]
    far = X0.copy()
    far[:, :, 0] += 3.0  # trial 1 starts 3 m off its slots: beyond the bound at once; trial 0 runs on
    X0_2 = np.concatenate([X0, far])
    noise = np.concatenate([kwargs["noise"]] * 2, axis=1) if kwargs.get("noise") is not None else None
    force_noise = (np.concatenate([kwargs["force_noise"]] * 2, axis=1) if kwargs.get("force_noise") is not None
                   else None)
    kw = {**kwargs, "noise": noise, "force_noise": force_noise, "divergence_bound_m": 1.0}
    links = args[5]
    call = (vrs_pose, vrs_velocity, slots, X0_2, args[4], [links[0]] * 2 if isinstance(links, list) else links)
    ref = simulate_linked_trials(*call, **{**kw, "stretch_periods": 1})
    got = simulate_linked_trials(*call, **{**kw, "stretch_periods": 16})
    assert not ref[0].diverged and ref[1].diverged and ref[1].k_end < 16
    for a, b in zip(got, ref):
        _assert_equal_runs(a, b)


def test_bad_stretch_periods_are_refused(monkeypatch):
    args, kwargs, _ = _capture(monkeypatch, duration_s=1.0)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="stretch_periods"):
            simulate_linked_trials(*args, **{**kwargs, "stretch_periods": bad})


def test_stretch_function_maps_and_shares_its_inputs():
    import casadi as ca

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    step = ca.Function("step", [x, u, p], [x * p + u, 2 * x], ["x", "u", "p"], ["x_next", "y"])
    f = stretch_function(step, 3, 1, ("u",), "step3")
    out = f.call({"x": 1.0, "u": ca.DM([[1.0, 2.0, 3.0]]), "p": 2.0})
    # x: 1 -> 1 * 2 + 1 = 3 -> 3 * 2 + 2 = 8 -> 8 * 2 + 3 = 19; y: 2 x before each period
    np.testing.assert_array_equal(np.asarray(out["x_next"]).ravel(), [3.0, 8.0, 19.0])
    np.testing.assert_array_equal(np.asarray(out["y"]).ravel(), [2.0, 6.0, 16.0])
    with pytest.raises(ValueError, match="per_period"):
        stretch_function(step, 3, 1, ("q",), "bad")


def _capture_unlinked(monkeypatch, **run):
    import vrs_symbolic.sim as sim

    seen = {}
    real = sim.simulate_modules

    def spy(*args, **kwargs):
        seen["args"], seen["kwargs"] = args, kwargs
        return real(*args, **kwargs)

    monkeypatch.setattr(sim, "simulate_modules", spy)
    simulate("fig10", links=False, **run)
    monkeypatch.setattr(sim, "simulate_modules", real)
    return seen["args"], seen["kwargs"]


def _assert_equal_module_runs(a, b):
    assert a.k_end == b.k_end and a.diverged == b.diverged
    for name in _FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in a.logs:
        np.testing.assert_array_equal(a.logs[name], b.logs[name], err_msg=name)


def test_unlinked_stretches_give_the_run_period_by_period(monkeypatch):
    from vrs_symbolic.sim.modules import simulate_modules

    args, kwargs = _capture_unlinked(monkeypatch, duration_s=13.0)
    assert len(args[0]) == 131
    ref = simulate_modules(*args, **{**kwargs, "stretch_periods": 1})
    for S in (64, 7):
        _assert_equal_module_runs(simulate_modules(*args, **{**kwargs, "stretch_periods": S}), ref)
    # a divergence bound the run crosses mid-stretch: it ends at the same period
    kw = {**kwargs, "divergence_bound_m": 0.1}
    ref = simulate_modules(*args, **{**kw, "stretch_periods": 1})
    assert ref.diverged and 0 < ref.k_end < 131 and ref.k_end % 16 != 0
    _assert_equal_module_runs(simulate_modules(*args, **{**kw, "stretch_periods": 16}), ref)
    with pytest.raises(ValueError, match="stretch_periods"):
        simulate_modules(*args, **{**kwargs, "stretch_periods": 0})
