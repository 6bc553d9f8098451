"""Adaptive integral sliding mode: eqs (22)-(27) and L2 eq (30).

Velocity error e_c = V - V_c = (e_v, e_omega). Controller state, in order:
``ctrl_state = (z_v, z_omega, Vc_prev_v, Vc_prev_omega, ec_prev_v, ec_prev_omega, started)``
with z = integral of e_c (rectangle rule at the control rate), the previous V_c (for the
backward difference that gives Vdot_c) and the previous e_c (for the "previous" resolution).
``started`` is 0 on the first call (no previous sample: Vdot_c and edot_c taken as 0).

Two choices the paper leaves open, explicit here:

* ``resolution``: eq (25) contains edot_c, which depends on the very torque being computed.
  ``"exact"`` (default) solves it: eq (23) is elementwise, sdot = D edot_c + K_s e_c with
  D = 1 + k_s1 sgn(e_c) z, so sdot = 0 gives edot_c = -K_s e_c / D and
  tau_eq = Bbar^-1 (Mbar (Vdot_c - K_s e_c / D) + Cbar V + fbar).
  ``"previous"`` evaluates eq (25) as printed with edot_c from the previous step's backward
  difference.
* ``mapping`` of the switching term eq (26): ``"model"`` (default) tau_sw = -gamma Bbar^-1 Mbar
  sat(s, eps), which on the nominal model gives sdot = -gamma D sat(s, eps), so
  s^T sdot < 0 outside the boundary layer whenever D > 0. ``"direct"`` is eq (26) as printed,
  tau_sw = -gamma sat(s, eps) in torque units (no guarantee). ``"swapped_tracks"`` maps
  through the Bbar of the opposite track order: it exists to show that a wrong mapping breaks
  s^T sdot < 0, and must never be used to control anything.

The robust torque layer (not in the paper; a gain file's ``[robust]``, all off by default,
which leaves every expression below as it was) adds, outside the saturation:

* ``per_channel``: gamma = (gamma_v, gamma_w) and eps per channel in eq (26);
* ``estimate_resistance``: tau_eq uses theta_hat * fbar(V) (per channel) for the nominal fbar,
  with theta_hat adapted by :func:`resistance_adaptation`. On the model
  Mbar Vdot = Bbar tau - theta * fbar(V) the surface obeys
  sdot = D (M^-1 (theta_hat - theta) fbar - gamma sat(s, eps)), so with
  L = s^T s / 2 + theta~^T Gamma^-1 theta~ / 2 and theta_hat_dot = -Gamma D s M^-1 fbar,
  Ldot = -sum_i gamma_i D_i s_i sat(s_i) <= 0 (the projection only lowers it);
  with ``reference_regressor`` the resistance term is theta_hat * fbar(V_c) (at the command, not
  the measured V) and theta_hat_dot = -Gamma D s Mbar^-1 fbar(V_c); the theta~ terms cancel
  alike and Ldot = -sum_i D_i s_i (gamma_i sat(s_i) + theta_i (Y_i(V) - Y_i(V_c))), whose second
  term is <= 0 wherever s_i e_i >= 0 (Y_i is non-decreasing: the plant's own friction damping,
  which the measured-V compensation cancels at the control rate);
* ``disturbance_observer``: d_hat, a first-order low-pass estimate of the acceleration the
  nominal model misses (:func:`disturbance_observer_update`), subtracted in tau_eq.

The controller state is then ASMC_STATE followed by the entries of
:func:`vrs_symbolic.symbolic.layouts.asmc_state_layout`.
"""

from __future__ import annotations

import casadi as ca

from vrs_symbolic.param_blocks import ModelParams, ModuleGains, RobustGains, RobustOptions
from vrs_symbolic.symbolic._util import sat, smooth_sign, sym, unpack
from vrs_symbolic.symbolic.layouts import ASMC_STATE, asmc_state_layout
from vrs_symbolic.symbolic.module import coriolis_matrix, inertia_matrix, input_matrix, saturate_torque, track_soil_resistance

RESOLUTIONS = ("exact", "previous")
MAPPINGS = ("model", "direct", "swapped_tracks")
CTRL_STATE_SIZE = ASMC_STATE.size  # 7, named in vrs_symbolic.symbolic.layouts


def adaptive_gain(e_c, k_s0, k_s1):
    # eq (22): K_s(t) = k_s0 + k_s1 |e_c|, elementwise
    return k_s0 + k_s1 * ca.fabs(e_c)


def sliding_surface(e_c, z, k_s0, k_s1):
    # eq (22): s = e_c + K_s(t) * integral(e_c dt), z = integral(e_c dt)
    return e_c + adaptive_gain(e_c, k_s0, k_s1) * z


def sliding_surface_rate(e_c, e_c_dot, z, k_s0, k_s1, sign=ca.sign):
    # eq (23): sdot = edot_c + K_s e_c + k_s1 sgn(e_c) edot_c integral(e_c)
    return e_c_dot + adaptive_gain(e_c, k_s0, k_s1) * e_c + k_s1 * sign(e_c) * e_c_dot * z


def surface_rate_factor(e_c, z, k_s1, sign=ca.sign):
    """D = 1 + k_s1 sgn(e_c) z: the factor of edot_c in eq (23)."""
    return 1 + k_s1 * sign(e_c) * z


def nominal_torque_for(Vdot, V, mp, resistance=None):
    """Bbar^-1 (Mbar Vdot + Cbar V + fbar): torque that gives acceleration Vdot on the nominal model.

    ``resistance``: the resistance the torque compensates in place of fbar(V) (the robust layer's
    ``reference_regressor``: theta_hat fbar(V_c)); None: fbar(V)."""
    fbar = track_soil_resistance(V, mp) if resistance is None else resistance
    rhs = ca.mtimes(inertia_matrix(mp), Vdot) + ca.mtimes(coriolis_matrix(mp, V), V) + fbar
    return ca.solve(input_matrix(mp), rhs)


def equivalent_torque(e_c, z, Vdot_c, V, mp, k_s0, k_s1, resolution="exact", e_c_dot_prev=None, sign=ca.sign,
                      resistance=None):
    # eq (25): torque with sdot = 0 on the nominal model (edot_c resolved as `resolution` says);
    # `resistance` in place of fbar(V) (nominal_torque_for)
    K_s = adaptive_gain(e_c, k_s0, k_s1)
    if resolution == "exact":
        D = surface_rate_factor(e_c, z, k_s1, sign)
        Vdot_des = Vdot_c - K_s * e_c / D
    elif resolution == "previous":
        if e_c_dot_prev is None:
            raise ValueError("equivalent_torque: resolution='previous' needs e_c_dot_prev")
        Vdot_des = Vdot_c - K_s * e_c - k_s1 * sign(e_c) * e_c_dot_prev * z
    else:
        raise ValueError(f"resolution: expected one of {RESOLUTIONS}, got {resolution!r}")
    return nominal_torque_for(Vdot_des, V, mp, resistance)


def switching_torque(s, gamma, eps, mp, mapping="model"):
    # eq (26): tau_sw = -gamma Bbar^-1 Mbar sat(s, eps)  (mapping "model"; see module doc)
    sat_s = sat(s, eps)
    if mapping == "model":
        return -gamma * ca.solve(input_matrix(mp), ca.mtimes(inertia_matrix(mp), sat_s))
    if mapping == "direct":
        return -gamma * sat_s
    if mapping == "swapped_tracks":
        wrong_B = ca.vertcat(ca.horzcat(1, 1), ca.horzcat(mp.b, -mp.b)) / mp.r
        return -gamma * ca.solve(wrong_B, ca.mtimes(inertia_matrix(mp), sat_s))
    raise ValueError(f"mapping: expected one of {MAPPINGS}, got {mapping!r}")


def channel_switching_torque(s, gamma, eps, mp, mapping="model"):
    # eq (26) with a switching gain per channel: tau_sw = -Bbar^-1 Mbar diag(gamma) sat(s, eps)
    gamma_sat = gamma * sat(s, eps)
    if mapping == "model":
        return -ca.solve(input_matrix(mp), ca.mtimes(inertia_matrix(mp), gamma_sat))
    if mapping == "direct":
        return -gamma_sat
    if mapping == "swapped_tracks":
        wrong_B = ca.vertcat(ca.horzcat(1, 1), ca.horzcat(mp.b, -mp.b)) / mp.r
        return -ca.solve(wrong_B, ca.mtimes(inertia_matrix(mp), gamma_sat))
    raise ValueError(f"mapping: expected one of {MAPPINGS}, got {mapping!r}")


def resistance_regressor(V, mp, fbar=None):
    """Y(V) = Mbar^-1 fbar(V): the nominal resistance as an acceleration, per channel (the
    regressor of the resistance factors theta: the model's deceleration is theta * Y).
    ``fbar``: fbar(V) when the caller has it already (one evaluation in the generated code)."""
    return (track_soil_resistance(V, mp) if fbar is None else fbar) / ca.vertcat(mp.m, mp.I)


def estimated_resistance_torque(theta, V, mp):
    """Bbar^-1 (theta - 1) fbar(V): what tau_eq adds when the resistance is theta * fbar, not fbar."""
    return ca.solve(input_matrix(mp), (theta - 1) * track_soil_resistance(V, mp))


def resistance_adaptation_rate(s, D, V, mp, rate, fbar=None):
    """theta_hat_dot = -Gamma D s Mbar^-1 fbar(V), elementwise: the adaptation law before projection
    (it cancels the theta~ term of Ldot for L = :func:`robust_lyapunov`); ``fbar`` as for
    :func:`resistance_regressor`."""
    return -rate * D * s * resistance_regressor(V, mp, fbar)


def resistance_adaptation(theta, s, D, V, mp, rate, dt, theta_min, theta_max, fbar=None):
    # theta_hat_dot = proj(-Gamma D s Mbar^-1 fbar(V)): one explicit Euler step at the control rate,
    # then clipped onto [theta_min, theta_max] (the projection onto the declared box)
    theta_next = theta + dt * resistance_adaptation_rate(s, D, V, mp, rate, fbar)
    return ca.fmin(theta_max, ca.fmax(theta_min, theta_next))


def robust_lyapunov(s, theta_error, rate):
    """L = s^T s / 2 + theta~^T Gamma^-1 theta~ / 2 of the resistance adaptation."""
    return ca.dot(s, s) / 2 + ca.dot(theta_error, theta_error / rate) / 2


def robust_lyapunov_rate(s, D, gamma, eps):
    """Closed form of Ldot under the adaptation: -sum_i gamma_i D_i s_i sat(s_i, eps_i) (<= 0 while D > 0)."""
    return -ca.dot(gamma * D * s, sat(s, eps))


def reference_lyapunov_rates(s, D, gamma, eps, theta, V, V_c, mp):
    """Per channel, the closed form of Ldot_i (L_i = s_i^2 / 2 + theta~_i^2 / (2 Gamma_i)) with the
    reference regressor: -D_i s_i (gamma_i sat(s_i, eps_i) + theta_i (Y_i(V) - Y_i(V_c)))."""
    friction = theta * (resistance_regressor(V, mp) - resistance_regressor(V_c, mp))
    return -D * s * (gamma * sat(s, eps) + friction)


def reference_lyapunov_rate(s, D, gamma, eps, theta, V, V_c, mp):
    """Closed form of Ldot with the reference regressor: the sum of :func:`reference_lyapunov_rates`."""
    return ca.sum1(reference_lyapunov_rates(s, D, gamma, eps, theta, V, V_c, mp))


def disturbance_observer_update(d_hat, V, V_prev, tau_prev, mp, bandwidth_hz, dt):
    # first-order observer of d = Vdot - Mbar^-1 (Bbar tau - Cbar V - fbar(V)) (the acceleration the model
    # misses): d_hat += alpha (measured - predicted - d_hat), alpha = w T / (1 + w T), w = 2 pi f_bw: the
    # backward-Euler pole 1 / (1 + w T) of the low-pass (no exp: it keeps the M4F image within 8 KiB)
    measured = (V - V_prev) / dt
    predicted = ca.solve(inertia_matrix(mp), ca.mtimes(input_matrix(mp), tau_prev)
                         - ca.mtimes(coriolis_matrix(mp, V_prev), V_prev) - track_soil_resistance(V_prev, mp))
    w_dt = 2 * ca.pi * bandwidth_hz * dt
    alpha = w_dt / (1 + w_dt)
    return d_hat + alpha * (measured - predicted - d_hat)


def asmc_torque(tau_eq, tau_sw):
    # eq (27): tau = tau_eq + tau_sw
    return tau_eq + tau_sw


def lyapunov_L2(s):
    # eq (30): L2 = s^T s / 2
    return ca.dot(s, s) / 2


def integral_update(z, e_c, dt, tau_cmd, tau_max, anti_windup: bool = False):
    """z + e_c dt: the rectangle-rule integral of eq (22), optionally with conditional integration.

    With ``anti_windup`` a channel's z is frozen while a track torque saturates
    (|tau_cmd| > tau_max on either track) and integrating would grow |z| (not in the paper).
    """
    z_next = z + e_c * dt
    if not anti_windup:
        return z_next
    saturated = ca.logic_or(ca.fabs(tau_cmd[0]) > tau_max, ca.fabs(tau_cmd[1]) > tau_max)
    grows = ca.fabs(z_next) > ca.fabs(z)
    return ca.if_else(ca.logic_and(saturated, grows), z, z_next)


def asmc_step_expressions(V, V_c, ctrl_state, gains_vec, model_vec, dt, *, resolution="exact", mapping="model",
                          sign_width=None, anti_windup: bool = False, robust: RobustOptions | None = None,
                          robust_vec=None):
    """Symbolic body of ``asmc_step`` (shared by ``asmc_step`` and ``module_step``).

    ``sign_width``: None for the exact sgn, or a width for the smooth surrogate tanh(x/width)
    (used by the tuner for gradients only). ``anti_windup``: conditional integration of the
    integral of eq (22) (:func:`integral_update`). ``robust``: the switches of the robust
    layer (see the module doc) with its numbers ``robust_vec`` (the RobustGains vector);
    ``ctrl_state`` then has the layout ``asmc_state_layout(robust)``. None or all off: the
    paper's law, the same graph as before.
    """
    if robust is not None and robust.any:
        return _robust_asmc_step_expressions(V, V_c, ctrl_state, gains_vec, model_vec, dt, resolution, mapping,
                                             sign_width, anti_windup, robust, robust_vec)
    g = unpack(gains_vec, ModuleGains)
    mp = unpack(model_vec, ModelParams)
    sign = ca.sign if sign_width is None else (lambda x: smooth_sign(x, sign_width))
    state = ASMC_STATE.unpack(ctrl_state)
    z, Vc_prev, ec_prev, started = state.z, state.Vc_prev, state.ec_prev, state.started
    e_c = V - V_c
    s = sliding_surface(e_c, z, g.k_s0, g.k_s1)
    Vdot_c = started * (V_c - Vc_prev) / dt
    e_c_dot_prev = started * (e_c - ec_prev) / dt
    tau_eq = equivalent_torque(e_c, z, Vdot_c, V, mp, g.k_s0, g.k_s1, resolution, e_c_dot_prev, sign)
    eps = ca.vertcat(g.eps_v, g.eps_w)
    tau_sw = switching_torque(s, g.gamma, eps, mp, mapping)
    tau_cmd = asmc_torque(tau_eq, tau_sw)
    tau = saturate_torque(tau_cmd, mp.tau_max)
    z_next = integral_update(z, e_c, dt, tau_cmd, mp.tau_max, anti_windup)
    ctrl_next = ASMC_STATE.pack(z=z_next, Vc_prev=V_c, ec_prev=e_c, started=1)
    return tau, ctrl_next, s, tau_cmd


def _robust_asmc_step_expressions(V, V_c, ctrl_state, gains_vec, model_vec, dt, resolution, mapping, sign_width,
                                  anti_windup, robust, robust_vec):
    """The ASMC with the robust layer (``asmc_step_expressions`` with ``robust`` on)."""
    g = unpack(gains_vec, ModuleGains)
    rg = unpack(robust_vec, RobustGains)
    mp = unpack(model_vec, ModelParams)
    sign = ca.sign if sign_width is None else (lambda x: smooth_sign(x, sign_width))
    layout = asmc_state_layout(robust)
    state = layout.unpack(ctrl_state)
    z, Vc_prev, ec_prev, started = state.z, state.Vc_prev, state.ec_prev, state.started
    e_c = V - V_c
    s = sliding_surface(e_c, z, g.k_s0, g.k_s1)
    Vdot_c = started * (V_c - Vc_prev) / dt
    e_c_dot_prev = started * (e_c - ec_prev) / dt
    parts = {}
    if robust.estimate_resistance:
        theta = 1 + started * (state.theta - 1)  # the nominal model (theta = 1) before the first call
    fbar_y = None  # fbar at the regressor's velocity, when tau_eq has it already
    if robust.estimate_resistance and robust.reference_regressor:  # theta_hat fbar(V_c) in place of fbar(V)
        fbar_y = track_soil_resistance(V_c, mp)
        tau_eq = equivalent_torque(e_c, z, Vdot_c, V, mp, g.k_s0, g.k_s1, resolution, e_c_dot_prev, sign,
                                   resistance=theta * fbar_y)
    else:
        tau_eq = equivalent_torque(e_c, z, Vdot_c, V, mp, g.k_s0, g.k_s1, resolution, e_c_dot_prev, sign)
    if robust.estimate_resistance:
        if robust.reference_regressor:  # the regressor at the command
            V_y = V_c
        else:
            tau_eq = tau_eq + estimated_resistance_torque(theta, V, mp)
            V_y = V
        D = surface_rate_factor(e_c, z, g.k_s1, sign)
        rate = ca.vertcat(rg.rate_roll, rg.rate_turn)
        parts["theta"] = resistance_adaptation(theta, s, D, V_y, mp, rate, dt, rg.resistance_min, rg.resistance_max,
                                               fbar_y)
    if robust.disturbance_observer:
        V_prev = Vc_prev + ec_prev  # e_c = V - V_c one period ago
        d_hat = started * disturbance_observer_update(state.d, V, V_prev, state.tau_prev, mp,
                                                      rg.observer_bandwidth_hz, dt)
        tau_eq = tau_eq - ca.solve(input_matrix(mp), ca.mtimes(inertia_matrix(mp), d_hat))
        parts["d"] = d_hat
    if robust.per_channel:
        tau_sw = channel_switching_torque(s, ca.vertcat(rg.gamma_v, rg.gamma_w), ca.vertcat(rg.eps_v, rg.eps_w),
                                          mp, mapping)
    else:
        tau_sw = switching_torque(s, g.gamma, ca.vertcat(g.eps_v, g.eps_w), mp, mapping)
    tau_cmd = asmc_torque(tau_eq, tau_sw)
    tau = saturate_torque(tau_cmd, mp.tau_max)
    z_next = integral_update(z, e_c, dt, tau_cmd, mp.tau_max, anti_windup)
    if robust.disturbance_observer:
        parts["tau_prev"] = tau
    ctrl_next = layout.pack(z=z_next, Vc_prev=V_c, ec_prev=e_c, started=1, **parts)
    return tau, ctrl_next, s, tau_cmd


def asmc_step_function(resolution="exact", mapping="model", sign_width=None, anti_windup: bool = False) -> ca.Function:
    """``asmc_step(V[2], V_c[2], ctrl_state[7], gains[8], model[13], dt)``.

    ``anti_windup``: conditional integration of eq (22) (:func:`integral_update`).

    Outputs ``tau[2]`` (saturated to +-tau_max), ``ctrl_state_next[7]``, ``s[2]``,
    ``tau_cmd[2]`` (before saturation).
    """
    if resolution not in RESOLUTIONS:
        raise ValueError(f"resolution: expected one of {RESOLUTIONS}, got {resolution!r}")
    if mapping not in MAPPINGS:
        raise ValueError(f"mapping: expected one of {MAPPINGS}, got {mapping!r}")
    V, V_c, cs = sym("V", 2), sym("V_c", 2), sym("ctrl_state", CTRL_STATE_SIZE)
    gv, mv, dt = sym("gains", ModuleGains.size()), sym("model", ModelParams.size()), sym("dt")
    tau, cs_next, s, tau_cmd = asmc_step_expressions(V, V_c, cs, gv, mv, dt, resolution=resolution,
                                                     mapping=mapping, sign_width=sign_width, anti_windup=anti_windup)
    return ca.Function(
        "asmc_step", [V, V_c, cs, gv, mv, dt], [tau, cs_next, s, tau_cmd],
        ["V", "V_c", "ctrl_state", "gains", "model", "dt"], ["tau", "ctrl_state_next", "s", "tau_cmd"],
    )
