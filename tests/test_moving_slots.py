"""Moving slots (issue 21, step 2): the full eq (8) and eq (12) of a slot l_i(t), th_iF(t),
checked against finite differences of eq (2) along a closed-form trajectory."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from vrs_symbolic.symbolic import frames
from vrs_symbolic.symbolic.frames import MOVING_SLOT_ROWS, admitted_reference_function

V, W = 1.3, 0.25  # VRS on a circle: constant speed and turn rate (its accelerations are zero)


def vrs_pose(t):
    """Unicycle on a circle: p_F = (v/w) [sin wt, 1 - cos wt], th_F = w t (closed form)."""
    return np.array([V / W * np.sin(W * t), V / W * (1 - np.cos(W * t)), W * t])


def slot(t):
    """A moving slot and its first and second time derivatives (closed form)."""
    l = 1.0 + 0.3 * np.sin(2 * t)
    th = 0.5 + 0.4 * t + 0.2 * np.cos(t)
    return np.array([l, th, 0.6 * np.cos(2 * t), 0.4 - 0.2 * np.sin(t), -1.2 * np.sin(2 * t), -0.2 * np.cos(t)])


def _eval(expr_fn, *args):
    syms = [ca.SX.sym(f"a{i}") for i in range(len(args))]
    f = ca.Function("f", syms, [expr_fn(*syms)])
    return np.array(f(*args)).ravel()


def eq2(t):
    q, sl = vrs_pose(t), slot(t)
    return _eval(lambda x, y, th, l, ths: frames.desired_module_position(ca.vertcat(x, y), th, l, ths), *q, sl[0], sl[1])


@pytest.mark.parametrize("t", [0.3, 1.7, 4.0])
def test_full_eq8_is_the_time_derivative_of_eq2(t):
    h = 1e-5
    fd = (eq2(t + h) - eq2(t - h)) / (2 * h)
    q, sl = vrs_pose(t), slot(t)
    v = _eval(frames.moving_slot_module_velocity, V, W, q[2], sl[0], sl[1], sl[2], sl[3])
    assert v == pytest.approx(fd, abs=1e-8)
    # the fixed-slot eq (8) misses the l-dot and theta-dot terms by far more than that
    v_fixed = _eval(frames.desired_module_velocity, V, W, q[2], sl[0], sl[1])
    assert np.max(np.abs(v_fixed - fd)) > 0.1


@pytest.mark.parametrize("t", [0.3, 1.7, 4.0])
def test_moving_slot_heading_rate_is_the_rate_of_eq13(t):
    def heading(tt):
        q, sl = vrs_pose(tt), slot(tt)
        v = _eval(frames.moving_slot_module_velocity, V, W, q[2], sl[0], sl[1], sl[2], sl[3])
        return np.arctan2(v[1], v[0])

    h = 1e-5
    fd = np.angle(np.exp(1j * (heading(t + h) - heading(t - h)))) / (2 * h)
    w = _eval(frames.moving_slot_heading_rate, V, W, *slot(t))
    assert w == pytest.approx([fd], abs=1e-6)


def test_slot_acceleration_is_the_derivative_of_slot_velocity():
    t, h = 0.9, 1e-5

    def vel(tt):
        return _eval(frames.slot_velocity, *slot(tt)[:4])

    fd = (vel(t + h) - vel(t - h)) / (2 * h)
    assert _eval(frames.slot_acceleration, *slot(t)) == pytest.approx(fd, abs=1e-8)


@pytest.mark.parametrize("reading", ["vector", "compensation", "module_velocity"])
@pytest.mark.parametrize("omega_r", ["vrs", "heading_rate"])
def test_zero_slot_rates_give_the_fixed_slot_reference_bit_for_bit(reading, omega_r):
    fixed = admitted_reference_function(omega_r, reading)
    moving = admitted_reference_function(omega_r, reading, moving_slots=True)
    assert moving.size1_in(2) == len(MOVING_SLOT_ROWS) and fixed.size1_in(2) == 2
    rng = np.random.default_rng(3)
    for _ in range(20):
        q_F, V_F = rng.normal(size=3), rng.normal(size=2)
        sl = np.array([abs(rng.normal()) + 0.5, rng.normal()])
        force, R, v_mod = np.array([abs(rng.normal()) * 50, rng.normal()]), rng.normal(size=4), rng.normal(size=2)
        adm, dt = np.array([20.0, 80.0]), 0.1
        a = fixed(q_F, V_F, sl, force, R, v_mod, adm, dt, 1e-3)
        b = moving(q_F, V_F, np.concatenate([sl, np.zeros(4)]), force, R, v_mod, adm, dt, 1e-3)
        for x, y in zip(a, b):
            assert np.array_equal(np.array(x), np.array(y))


def test_moving_slots_flag_is_checked():
    with pytest.raises(TypeError, match="moving_slots"):
        admitted_reference_function("vrs", "vector", moving_slots=1)


def test_linked_step_with_resting_moving_slots_equals_the_fixed_slot_step():
    from vrs_symbolic.symbolic.loop import LINKED_STEP_INPUTS, linked_formation_step_function

    pairs = ((0, 1),)
    fixed = linked_formation_step_function(2, pairs, substeps=3)
    moving = linked_formation_step_function(2, pairs, substeps=3, moving_slots=True)
    rng = np.random.default_rng(5)
    args = {}
    for i, name in enumerate(LINKED_STEP_INPUTS):
        shape = fixed.size_in(i)
        args[name] = rng.uniform(0.5, 1.5, size=shape) if name not in ("dt",) else np.array([[0.1]])
    args["slots"] = np.array([[0.0, 1.0], [0.0, np.pi]])
    args["admittance_on"] = np.array([[1.0]])
    a = fixed(*[args[n] for n in LINKED_STEP_INPUTS])
    args["slots"] = np.vstack([args["slots"], np.zeros((4, 2))])
    b = moving(*[args[n] for n in LINKED_STEP_INPUTS])
    for x, y in zip(a, b):
        assert np.array_equal(np.array(x), np.array(y))


def test_vrs_frame_eq8_is_the_world_eq8_rotated():
    t = 2.3
    q, sl = vrs_pose(t), slot(t)
    world = _eval(frames.moving_slot_module_velocity, V, W, q[2], sl[0], sl[1], sl[2], sl[3])
    p = np.array([sl[0] * np.cos(sl[1]), sl[0] * np.sin(sl[1])])
    p_dot = _eval(frames.slot_velocity, *sl[:4])
    u = np.array(ca.DM(frames.vrs_frame_module_velocity(V, W, ca.DM(p), ca.DM(p_dot)))).ravel()
    c, s = np.cos(q[2]), np.sin(q[2])
    assert np.array([[c, -s], [s, c]]) @ u == pytest.approx(world, abs=1e-12)
