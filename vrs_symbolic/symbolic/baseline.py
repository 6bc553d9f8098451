"""The Fig. 11 baseline: the individual steering velocity controller of ref. [4], RECONSTRUCTED.

Sec. 4.2 of the paper compares its controller, on the Fig. 10 case, with "the Individual
Steering Velocity Controller based on the PID control method described in [4]", with
k_p = 0.56, k_i = 0.098, k_d = 0.005. The paper prints neither the law nor which errors the
PID acts on; docs/readings.rst: "each module steers to its own desired point with PID". What follows
is our reconstruction of that description (ref. [4], reconstructed), not ref. [4]'s code:
every number it produces is a number of this reconstruction.

Kinematic layer (takes the place of eq (21)), per module, at the control instants t_k = k T,
with the desired point p_i^d = (x_r, y_r) and q_r, V_r = (v_r, omega_r) from
``module_reference`` (eqs (1)-(14)) exactly as for the paper's controller:

    e_x   = cos th (x_r - x) + sin th (y_r - y)            # along-heading error, row 1 of eq (17)
    d     = |p_i^d - p_i|                                  # distance to the desired point
    beta  = wrap(atan2(y_r - y, x_r - x) - th)             # bearing of the desired point
    e_th  = wrap(th_r - th)                                # heading error
    w     = d^2 / (d^2 + d_0^2)                            # blend: w -> 1 far away, w = 0 at the point
    phi   = atan2(w sin beta + (1 - w) sin e_th,
                  w cos beta + (1 - w) cos e_th)           # steering error (blend on the unit circle)
    v_c     = v_r     + PID(e_x)                           # speed command (ref. [4], reconstructed)
    omega_c = omega_r + PID(phi)                           # turn-rate command (ref. [4], reconstructed)
    PID(e)_k = k_p e_k + k_i I_k + k_d D_k                 # same (k_p, k_i, k_d) on both channels
    I_k   = I_{k-1} + e_k T                                # integral, rectangle rule (sample k included)
    D_k   = (e_k - e_{k-1}) / T, 0 at k = 0                # derivative on the error, backward difference
                                                           # (wrap(phi_k - phi_{k-1}) / T for the angle)

Choices the paper leaves open, made here and named:

* The bearing is undefined at the point itself (atan2(0, 0)) and swings by up to pi under
  centimetre position errors next to it, so near the point the module steers on its heading
  error instead. The switch is smooth: the two angles are averaged as unit vectors with the
  weight w(d) above, ``bearing_blend_m`` = d_0 = 0.1 m (a fifth of the 0.5 m module footprint;
  chosen before any run, not tuned). A plain angle average would be wrong across +-pi.
* One gain set for both channels (the paper gives one); no anti-windup, no output clamp
  (the paper mentions none); the torque limit of the plant still applies.
* v_c has no cos(e_th) factor and omega_c no v_r factor (unlike eq (21)): a PID on each error.

Torque layer: the velocity command goes to the SAME adaptive integral sliding mode
(eqs (22)-(27), :func:`vrs_symbolic.symbolic.smc.asmc_step_expressions`, same gains, same
nominal model) as the paper's controller, so fig10 vs fig11 differ only in the kinematic
layer. Sec. 4.4 attributes the difference to exactly that layer ("the limitations in
robustness observed in the kinematic controller used in the previous method"); whether ref.
[4] had such a robust torque layer is not said, so the baseline here is, if anything, favoured.

``ctrl_state`` of the baseline (size 12): the 7 ASMC entries of :mod:`.smc` first, then the
PID state ``(I_x, I_phi, ex_prev, phi_prev, pid_started)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca

from vrs_symbolic.param_blocks import ModelParams, ModuleGains, ParamBlock, ParamError
from vrs_symbolic.symbolic._util import sym, wrap_angle
from vrs_symbolic.symbolic.backstepping import pose_error
from vrs_symbolic.symbolic.layouts import BASELINE_STATE, PID_STATE
from vrs_symbolic.symbolic.smc import MAPPINGS, RESOLUTIONS, asmc_step_expressions

PID_STATE_SIZE = PID_STATE.size  # 5, named in vrs_symbolic.symbolic.layouts
BASELINE_CTRL_STATE_SIZE = BASELINE_STATE.size  # 12: the ASMC entries, then the PID entries
BEARING_BLEND_M = 0.1  # d_0 of the bearing / heading blend, m (chosen; see the module doc)


@dataclass(frozen=True)
class BaselinePidGains(ParamBlock):
    """PID gains of the ref. [4] baseline (Sec. 4.2), the ``pid[3]`` input, on both channels."""

    k_p: float = 0.56  # proportional (paper, Sec. 4.2): 1/s on e_x, 1/s on phi
    k_i: float = 0.098  # integral (paper, Sec. 4.2): 1/s^2
    k_d: float = 0.005  # derivative (paper, Sec. 4.2): dimensionless

    _nonnegative: ClassVar[frozenset[str]] = frozenset({"k_p", "k_i", "k_d"})


def _check_blend(bearing_blend_m) -> float:
    d0 = float(bearing_blend_m)
    if not d0 > 0 or d0 == float("inf"):
        raise ParamError(f"bearing_blend_m: expected a finite number > 0, got {bearing_blend_m!r}")
    return d0


def steering_error(q, q_r, bearing_blend_m=BEARING_BLEND_M):
    """phi: the bearing of p_i^d blended into the heading error near the point (module doc)."""
    dx, dy = q_r[0] - q[0], q_r[1] - q[1]
    d2 = dx**2 + dy**2
    beta = wrap_angle(ca.atan2(dy, dx) - q[2])  # bearing of the desired point
    e_th = wrap_angle(q_r[2] - q[2])  # heading error
    w = d2 / (d2 + bearing_blend_m**2)  # 1 far from the point, 0 at it
    return ca.atan2(w * ca.sin(beta) + (1 - w) * ca.sin(e_th), w * ca.cos(beta) + (1 - w) * ca.cos(e_th))


def individual_pid_law(q, q_r, V_r, pid_state, pid, dt, *, bearing_blend_m=BEARING_BLEND_M):
    """Symbolic body of the baseline's kinematic layer (ref. [4], reconstructed).

    Returns ``V_c[2]``, ``pid_state_next[5]``, ``err[2] = (e_x, phi)``.
    ``pid = (k_p, k_i, k_d)``; ``pid_state = (I_x, I_phi, ex_prev, phi_prev, pid_started)``.
    """
    k_p, k_i, k_d = pid[0], pid[1], pid[2]
    state = PID_STATE.unpack(pid_state)
    I_prev, err_prev, started = state.I, state.err_prev, state.pid_started
    e_x = pose_error(q, q_r, wrap=False)[0]  # along-heading error, row 1 of eq (17)
    phi = steering_error(q, q_r, bearing_blend_m)
    err = ca.vertcat(e_x, phi)
    I = I_prev + err * dt  # rectangle rule, current sample included
    diff = ca.vertcat(e_x - err_prev[0], wrap_angle(phi - err_prev[1]))  # angle difference wrapped
    D = started * diff / dt  # backward difference; 0 on the first call
    u = k_p * err + k_i * I + k_d * D  # PID(e), same gains on both channels
    V_c = ca.vertcat(V_r[0], V_r[1]) + u  # v_c = v_r + PID(e_x), omega_c = omega_r + PID(phi)
    return V_c, PID_STATE.pack(I=I, err_prev=err, pid_started=1), err


def individual_pid_function(bearing_blend_m=BEARING_BLEND_M) -> ca.Function:
    """``individual_pid(q[3], q_r[3], V_r[2], pid_state[5], pid[3], dt) -> V_c[2], pid_state_next[5], err[2]``.

    The kinematic layer alone (for tests and analysis); ``err = (e_x, phi)``.
    """
    d0 = _check_blend(bearing_blend_m)
    q, q_r, V_r, ps, pid, dt = sym("q", 3), sym("q_r", 3), sym("V_r", 2), sym("pid_state", PID_STATE_SIZE), sym("pid", 3), sym("dt")
    V_c, ps_next, err = individual_pid_law(q, q_r, V_r, ps, pid, dt, bearing_blend_m=d0)
    return ca.Function("individual_pid", [q, q_r, V_r, ps, pid, dt], [V_c, ps_next, err],
                       ["q", "q_r", "V_r", "pid_state", "pid", "dt"], ["V_c", "pid_state_next", "err"])


def baseline_module_step_function(resolution="exact", mapping="model", sign_width=None,
                                  bearing_blend_m=BEARING_BLEND_M) -> ca.Function:
    """``baseline_module_step``: one control period of one module under the ref. [4] baseline.

    Inputs 0-7 mean what they mean for ``module_step`` (:func:`.controller.module_step_function`):
    ``q[3]``, ``V[2]`` (measured), ``q_r[3]``, ``V_r[2]``, ``ctrl_state[12]`` (7 ASMC entries,
    then the 5 PID entries, see the module doc), ``gains[8]`` (ModuleGains: only the ASMC
    entries k_s0, k_s1, gamma, eps_v, eps_w are used; K_x, K_y, K_th are ignored), ``model[13]``
    (nominal ModelParams), ``dt``; then input 8, ``pid[3]`` = (k_p, k_i, k_d) (BaselinePidGains).
    Outputs as ``module_step``: ``tau[2]``, ``ctrl_state_next[12]``, ``V_c[2]``, ``e[3]`` (eq (17)
    error, unwrapped, for the logs), ``s[2]``, ``tau_cmd[2]``.
    """
    if resolution not in RESOLUTIONS:
        raise ValueError(f"resolution: expected one of {RESOLUTIONS}, got {resolution!r}")
    if mapping not in MAPPINGS:
        raise ValueError(f"mapping: expected one of {MAPPINGS}, got {mapping!r}")
    d0 = _check_blend(bearing_blend_m)
    q, V, q_r, V_r = sym("q", 3), sym("V", 2), sym("q_r", 3), sym("V_r", 2)
    cs, gv = sym("ctrl_state", BASELINE_CTRL_STATE_SIZE), sym("gains", ModuleGains.size())
    mv, dt, pid = sym("model", ModelParams.size()), sym("dt"), sym("pid", BaselinePidGains.size())
    state = BASELINE_STATE.unpack(cs)
    V_c, pid_next, _ = individual_pid_law(q, q_r, V_r, state.pid, pid, dt, bearing_blend_m=d0)
    tau, asmc_next, s, tau_cmd = asmc_step_expressions(V, V_c, state.asmc, gv, mv, dt, resolution=resolution,
                                                       mapping=mapping, sign_width=sign_width)
    e = pose_error(q, q_r, wrap=False)  # logged like module_step's
    return ca.Function(
        "baseline_module_step",
        [q, V, q_r, V_r, cs, gv, mv, dt, pid],
        [tau, BASELINE_STATE.pack(asmc=asmc_next, pid=pid_next), V_c, e, s, tau_cmd],
        ["q", "V", "q_r", "V_r", "ctrl_state", "gains", "model", "dt", "pid"],
        ["tau", "ctrl_state_next", "V_c", "e", "s", "tau_cmd"],
    )
