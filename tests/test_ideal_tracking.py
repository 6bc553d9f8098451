"""The kinematic layer alone (sim/ideal.py): against closed forms of eq (15) and eq (21)."""

import numpy as np
import pytest

from vrs_symbolic.params import load_gains
from vrs_symbolic.sim.ideal import ideal_velocity_tracking
from vrs_symbolic.sim.modules import LoopParameters
from vrs_symbolic.symbolic.controllers import LawOptions
from vrs_symbolic.symbolic.module import velocity_hold_step_function


def _arc(q, v, w, h):
    """Exact pose after h s at constant (v, w != 0) from q: the unicycle's circular arc."""
    x, y, th = q
    return np.array([x + v / w * (np.sin(th + w * h) - np.sin(th)), y - v / w * (np.cos(th + w * h) - np.cos(th)),
                     th + w * h])


@pytest.mark.parametrize("v, w", [(1.0, 1.0), (13.3, -1.4), (0.2, 0.05)])
def test_velocity_hold_step_is_the_exact_arc(v, w):
    q0 = np.array([1.0, -2.0, 0.7])
    got = np.array(velocity_hold_step_function(20)(q0, [v, w], 0.1)).ravel()
    np.testing.assert_allclose(got, _arc(q0, v, w, 0.1), atol=1e-11)


def test_straight_line_along_track_error_decays_as_one_minus_kx_t():
    # eq (21) with e_y = e_th = 0 on a straight reference: v_c = v_r + K_x e_x, omega_c = 0, so an
    # ideal torque layer gives e_x(k+1) = (1 - K_x T) e_x(k) exactly
    gs = load_gains("paper")
    T, v_r, K, e0 = 0.1, 2.0, 40, 0.5
    k = np.arange(K)
    q_r = np.zeros((K, 1, 3))
    q_r[:, 0, 0] = v_r * T * k
    V_r = np.tile([v_r, 0.0], (K, 1, 1))
    X0 = np.array([[-e0, 0.0, 0.0, v_r, 0.0]])
    options = LawOptions()
    C0 = np.zeros((1, options.controller_function().size1_in(4)))
    err = ideal_velocity_tracking(q_r, V_r, X0, C0, options, LoopParameters.from_gain_set(gs), dt=T)
    np.testing.assert_allclose(err[:, 0], e0 * (1 - gs.module.K_x * T) ** k, rtol=1e-9, atol=1e-12)


def test_bad_inputs_are_named():
    gs = load_gains("paper")
    lp, opts = LoopParameters.from_gain_set(gs), LawOptions()
    q_r, V_r = np.zeros((3, 1, 3)), np.zeros((3, 1, 2))
    X0, C0 = np.zeros((1, 5)), np.zeros((1, opts.controller_function().size1_in(4)))
    with pytest.raises(ValueError, match="dt"):
        ideal_velocity_tracking(q_r, V_r, X0, C0, opts, lp, dt=0.0)
    with pytest.raises(ValueError, match="V_r"):
        ideal_velocity_tracking(q_r, np.zeros((3, 2, 2)), X0, C0, opts, lp, dt=0.1)
    with pytest.raises(ValueError, match="X0"):
        ideal_velocity_tracking(q_r, V_r, np.full((1, 5), np.nan), C0, opts, lp, dt=0.1)
    with pytest.raises(TypeError, match="options"):
        ideal_velocity_tracking(q_r, V_r, X0, C0, "paper", lp, dt=0.1)
