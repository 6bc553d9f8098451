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
    w     = d^n / (d^n + d_0^n)                            # blend: w -> 1 far away, w = 0 at the point
    phi   = atan2(w sin beta + (1 - w) sin e_th,
                  w cos beta + (1 - w) cos e_th)           # steering error (blend on the unit circle)
    v_c     = v_r     + PID(e_x)                           # speed command (ref. [4], reconstructed)
    omega_c = omega_r + s_phi PID(phi)                     # turn-rate command (ref. [4], reconstructed)
    PID(e)_k = k_p e_k + k_i I_k + k_d D_k                 # same (k_p, k_i, k_d) on both channels
    I_k   = I_{k-1} + e_k T                                # integral, rectangle rule (sample k included)
    a     = T / (T + T_f)                                  # derivative filter (backward Euler), a = 1 at T_f = 0
    D_k   = a (e_k - f_{k-1}) / T, 0 at k = 0              # derivative of the filtered error f
    f_k   = e_k - (1 - a)(e_k - f_{k-1}), f_0 = e_0        # = a e_k + (1 - a) f_{k-1}: first-order low pass
                                                           # (wrap(phi_k - f_{k-1}) for the angle)

With T_f = 0, f_k = e_k and D_k is the plain backward difference (e_k - e_{k-1}) / T.

Choices the paper leaves open, made here and named. Every NUMBER among them is an entry of the
``pid`` input (:class:`BaselinePidGains`, after the paper's k_p, k_i, k_d), a runtime parameter of
the Function, not baked into it; the defaults are the reconstruction as first shipped (fig11),
and ``vrs_symbolic.tune.baseline`` tunes them within :data:`BASELINE_CONSTANT_BOUNDS`:

* ``bearing_blend_m`` = d_0 = 0.1 m. The bearing is undefined at the point itself (atan2(0, 0))
  and swings by up to pi under centimetre position errors next to it, so near the point the
  module steers on its heading error instead. The switch is smooth: the two angles are averaged
  as unit vectors with the weight w(d) above (a fifth of the 0.5 m module footprint; chosen
  before any run). A plain angle average would be wrong across +-pi.
* ``blend_exponent`` = n = 2: how sharply w switches from heading to bearing about d_0.
* ``derivative_filter_s`` = T_f = 0 s: no filter on the derivative (the paper mentions none).
* ``heading_gain_scale`` = s_phi = 1: one gain set on both channels (the paper gives one);
  s_phi scales the turn-rate channel's PID against the speed channel's.

Structural choices (not numbers, kept): no anti-windup, no output clamp (the paper mentions
none; the torque limit of the plant still applies); v_c has no cos(e_th) factor and omega_c no
v_r factor (unlike eq (21)): a PID on each error.

Torque layer: the velocity command goes to the SAME adaptive integral sliding mode
(eqs (22)-(27), :func:`vrs_symbolic.symbolic.smc.asmc_step_expressions`, same gains, same
nominal model) as the paper's controller, so fig10 vs fig11 differ only in the kinematic
layer. Sec. 4.4 attributes the difference to exactly that layer ("the limitations in
robustness observed in the kinematic controller used in the previous method"); whether ref.
[4] had such a robust torque layer is not said, so the baseline here is, if anything, favoured.

``ctrl_state`` of the baseline (size 12): the 7 ASMC entries of :mod:`.smc` first, then the
PID state ``(I_x, I_phi, ex_prev, phi_prev, pid_started)``; ``ex_prev`` and ``phi_prev`` hold the
filtered errors f (the previous errors themselves when T_f = 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca

from vrs_symbolic.param_blocks import ModelParams, ModuleGains, ParamBlock
from vrs_symbolic.symbolic._util import sym, wrap_angle
from vrs_symbolic.symbolic.backstepping import pose_error
from vrs_symbolic.symbolic.layouts import BASELINE_STATE, PID_STATE, Layout
from vrs_symbolic.symbolic.smc import MAPPINGS, RESOLUTIONS, asmc_step_expressions

PID_STATE_SIZE = PID_STATE.size  # 5, named in vrs_symbolic.symbolic.layouts
BASELINE_CTRL_STATE_SIZE = BASELINE_STATE.size  # 12: the ASMC entries, then the PID entries
BEARING_BLEND_M = 0.1  # d_0 of the bearing / heading blend, m (chosen; see the module doc)


@dataclass(frozen=True)
class BaselinePidGains(ParamBlock):
    """Parameters of the ref. [4] baseline, the ``pid[7]`` input: the paper's PID gains (Sec. 4.2,
    on both channels), then the constants the reconstruction chose (module doc), all runtime inputs.

    The defaults are the paper's gains and the reconstruction as first shipped (fig11); with
    them the Function is the one that had d_0 baked in (tests/test_baseline_fair.py).
    """

    k_p: float = 0.56  # proportional (paper, Sec. 4.2): 1/s on e_x, 1/s on phi
    k_i: float = 0.098  # integral (paper, Sec. 4.2): 1/s^2
    k_d: float = 0.005  # derivative (paper, Sec. 4.2): dimensionless
    bearing_blend_m: float = BEARING_BLEND_M  # d_0 of the blend w = d^n / (d^n + d_0^n), m (chosen)
    blend_exponent: float = 2.0  # n of the blend (chosen)
    derivative_filter_s: float = 0.0  # T_f of the derivative's low pass, s; 0: none (chosen)
    heading_gain_scale: float = 1.0  # s_phi: the turn-rate channel's PID is s_phi x the speed channel's (chosen)

    _nonnegative: ClassVar[frozenset[str]] = frozenset({"k_p", "k_i", "k_d", "derivative_filter_s"})
    _positive: ClassVar[frozenset[str]] = frozenset({"bearing_blend_m", "blend_exponent", "heading_gain_scale"})


PID_PARAMS = Layout.of_block(BaselinePidGains)  # the ``pid`` input: k_p, k_i, k_d, then the chosen constants

#: The constants the reconstruction chose (module doc) and the range the tuner may move each in
#: (``vrs_symbolic.tune.baseline``). d_0 from 2 cm (the position a module covers in one 0.1 s
#: period at 0.25 m/s, fig10's speed noise) to 2 m (cross9's radius: beyond it the module steers
#: on its heading most of the time and is no longer "steering to its point"); n from 1 (a soft
#: switch) to 4 (nearly a step at d_0); T_f from 0 (no filter) to 1 s (ten control periods at
#: 10 Hz, past which the derivative lags the loop's own time scale); s_phi within a factor 4 of
#: the paper's one gain set, both ways. The paper's k_p, k_i, k_d are not in it: they are given.
BASELINE_CONSTANT_BOUNDS: dict[str, tuple[float, float]] = {
    "bearing_blend_m": (0.02, 2.0),
    "blend_exponent": (1.0, 4.0),
    "derivative_filter_s": (0.0, 1.0),
    "heading_gain_scale": (0.25, 4.0),
}


def steering_error(q, q_r, bearing_blend_m=BEARING_BLEND_M, blend_exponent=2.0):
    """phi: the bearing of p_i^d blended into the heading error near the point (module doc).

    ``bearing_blend_m`` (d_0) and ``blend_exponent`` (n) may be numbers or symbols.
    """
    dx, dy = q_r[0] - q[0], q_r[1] - q[1]
    d2 = dx**2 + dy**2
    beta = wrap_angle(ca.atan2(dy, dx) - q[2])  # bearing of the desired point
    e_th = wrap_angle(q_r[2] - q[2])  # heading error
    half = blend_exponent / 2
    dn, d0n = d2**half, (bearing_blend_m**2) ** half  # d^n and d_0^n (d^2 itself at n = 2: x^1 = x exactly)
    w = dn / (dn + d0n)  # 1 far from the point, 0 at it
    return ca.atan2(w * ca.sin(beta) + (1 - w) * ca.sin(e_th), w * ca.cos(beta) + (1 - w) * ca.cos(e_th))


def individual_pid_law(q, q_r, V_r, pid_state, pid, dt):
    """Symbolic body of the baseline's kinematic layer (ref. [4], reconstructed).

    Returns ``V_c[2]``, ``pid_state_next[5]``, ``err[2] = (e_x, phi)``.
    ``pid`` = :class:`BaselinePidGains` ``(k_p, k_i, k_d, d_0, n, T_f, s_phi)``;
    ``pid_state = (I_x, I_phi, f_x, f_phi, pid_started)`` (f: the filtered errors, module doc).
    """
    p = PID_PARAMS.unpack(pid)
    state = PID_STATE.unpack(pid_state)
    I_prev, f_prev, started = state.I, state.err_prev, state.pid_started
    e_x = pose_error(q, q_r, wrap=False)[0]  # along-heading error, row 1 of eq (17)
    phi = steering_error(q, q_r, p.bearing_blend_m, p.blend_exponent)
    err = ca.vertcat(e_x, phi)
    I = I_prev + err * dt  # rectangle rule, current sample included
    delta = ca.vertcat(e_x - f_prev[0], wrap_angle(phi - f_prev[1]))  # to the filtered error; angle wrapped
    a = dt / (dt + p.derivative_filter_s)  # backward-Euler low pass; exactly 1 at T_f = 0
    D = started * (a * delta) / dt  # derivative of the filtered error; 0 on the first call
    f = err - started * (1 - a) * delta  # a e + (1 - a) f_prev; e itself on the first call and at T_f = 0
    u = p.k_p * err + p.k_i * I + p.k_d * D  # PID(e), same gains on both channels
    u = ca.vertcat(u[0], p.heading_gain_scale * u[1])  # s_phi on the turn-rate channel
    V_c = ca.vertcat(V_r[0], V_r[1]) + u  # v_c = v_r + PID(e_x), omega_c = omega_r + s_phi PID(phi)
    return V_c, PID_STATE.pack(I=I, err_prev=f, pid_started=1), err


def individual_pid_function() -> ca.Function:
    """``individual_pid(q[3], q_r[3], V_r[2], pid_state[5], pid[7], dt) -> V_c[2], pid_state_next[5], err[2]``.

    The kinematic layer alone (for tests and analysis); ``err = (e_x, phi)``; ``pid`` is
    :class:`BaselinePidGains` (the paper's gains, then the reconstruction's constants).
    """
    q, q_r, V_r, ps, dt = sym("q", 3), sym("q_r", 3), sym("V_r", 2), sym("pid_state", PID_STATE_SIZE), sym("dt")
    pid = sym("pid", BaselinePidGains.size())
    V_c, ps_next, err = individual_pid_law(q, q_r, V_r, ps, pid, dt)
    return ca.Function("individual_pid", [q, q_r, V_r, ps, pid, dt], [V_c, ps_next, err],
                       ["q", "q_r", "V_r", "pid_state", "pid", "dt"], ["V_c", "pid_state_next", "err"])


def baseline_module_step_function(resolution="exact", mapping="model", sign_width=None) -> ca.Function:
    """``baseline_module_step``: one control period of one module under the ref. [4] baseline.

    Inputs 0-7 mean what they mean for ``module_step`` (:func:`.controller.module_step_function`):
    ``q[3]``, ``V[2]`` (measured), ``q_r[3]``, ``V_r[2]``, ``ctrl_state[12]`` (7 ASMC entries,
    then the 5 PID entries, see the module doc), ``gains[8]`` (ModuleGains: only the ASMC
    entries k_s0, k_s1, gamma, eps_v, eps_w are used; K_x, K_y, K_th are ignored), ``model[13]``
    (nominal ModelParams), ``dt``; then input 8, ``pid[7]`` (BaselinePidGains: k_p, k_i, k_d and
    the reconstruction's d_0, n, T_f, s_phi).
    Outputs as ``module_step``: ``tau[2]``, ``ctrl_state_next[12]``, ``V_c[2]``, ``e[3]`` (eq (17)
    error, unwrapped, for the logs), ``s[2]``, ``tau_cmd[2]``.
    """
    if resolution not in RESOLUTIONS:
        raise ValueError(f"resolution: expected one of {RESOLUTIONS}, got {resolution!r}")
    if mapping not in MAPPINGS:
        raise ValueError(f"mapping: expected one of {MAPPINGS}, got {mapping!r}")
    q, V, q_r, V_r = sym("q", 3), sym("V", 2), sym("q_r", 3), sym("V_r", 2)
    cs, gv = sym("ctrl_state", BASELINE_CTRL_STATE_SIZE), sym("gains", ModuleGains.size())
    mv, dt, pid = sym("model", ModelParams.size()), sym("dt"), sym("pid", BaselinePidGains.size())
    state = BASELINE_STATE.unpack(cs)
    V_c, pid_next, _ = individual_pid_law(q, q_r, V_r, state.pid, pid, dt)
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
