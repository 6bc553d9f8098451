"""VRS path follower: pure pursuit eqs (3)-(4), dynamic look-ahead eq (5), speed eq (6), PID.

The path geometry (projection, look-ahead point, Menger curvature) is numeric and lives in
:mod:`vrs_symbolic.paths`; everything here is a CasADi expression of the look-ahead point and
the path curvature.
"""

from __future__ import annotations

import casadi as ca

from vrs_symbolic.param_blocks import PursuitGains
from vrs_symbolic.symbolic._util import sym, unpack

LOOKAHEAD_MODES = ("dynamic", "static")
#: Path points ahead of the VRS whose curvature the speed cap previews (rate-aware option).
N_PREVIEW = 16
LOOKAHEAD_READINGS = ("product", "reduction")
_KAPPA_SMALL = 1e-4  # below this, tanh(kappa)/kappa is replaced by its series 1 - kappa^2/3


def tanh_ratio(kappa):
    """tanh(kappa)/kappa with its kappa -> 0 limit 1 (series below 1e-4)."""
    k_safe = ca.fmax(kappa, _KAPPA_SMALL)
    return ca.if_else(kappa < _KAPPA_SMALL, 1 - kappa**2 / 3, ca.tanh(k_safe) / k_safe)


def lookahead_distance(v_F, kappa, g, reading: str = "product"):
    """Dynamic look-ahead distance, clamped to [L_min, L_max].

    ``reading="product"`` (default, docs/readings.rst): L_d = k_kappa (k_v v_F + L0) tanh(kappa)/kappa
    ``reading="reduction"`` (the alternative):          L_d = (k_v v_F + L0)(1 - k_kappa tanh(kappa))
    ``g`` has the attributes of :class:`PursuitGains`.
    """
    base = g.k_v * v_F + g.L0
    kappa = ca.fabs(kappa)
    if reading == "product":
        L_d = g.k_kappa * base * tanh_ratio(kappa)  # eq (5), first reading
    elif reading == "reduction":
        L_d = base * (1 - g.k_kappa * ca.tanh(kappa))  # eq (5), alternative reading
    else:
        raise ValueError(f"lookahead reading: expected one of {LOOKAHEAD_READINGS}, got {reading!r}")
    return ca.fmin(g.L_max, ca.fmax(g.L_min, L_d))


def pure_pursuit_curvature(alpha, L_d):
    # eq (3): kappa_pp = 2 sin(alpha) / L_d
    return 2 * ca.sin(alpha) / L_d


def behind_target_curvature(alpha, L_d, kappa_pp, turn_back):
    """Eq (3) extended to a look-ahead point behind the VRS: steer at the limit towards it.

    Eq (3) assumes the look-ahead point ahead of the vehicle. Behind it (|alpha| > pi/2)
    sin(alpha) shrinks back towards 0 and vanishes for a point straight behind, as on a
    zero-radius hairpin: the VRS would drive off straight. Where ``turn_back`` holds, a target
    behind gets the tightest curvature of eq (3), 2 sign(alpha) / L_d (|sin alpha| = 1),
    turning towards the side of the target; a point exactly behind (alpha = +pi from atan2)
    turns left. The rule is continuous at |alpha| = pi/2 and leaves targets ahead untouched.
    ``kappa_pp`` is the curvature of eq (3), returned where the rule does not apply.
    """
    # eq (3) extended (not in the paper): |alpha| > pi/2 -> kappa_pp = 2 sign(alpha) / L_d
    behind = ca.logic_and(ca.fabs(alpha) > ca.pi / 2, turn_back)
    return ca.if_else(behind, ca.if_else(alpha >= 0, 2, -2) / L_d, kappa_pp)


def steering_angle(kappa_pp):
    # eq (4): delta_F = arctan(kappa_pp)
    return ca.atan(kappa_pp)


def vrs_angular_rate(v_F, delta_F):
    # Sec. 2.2: omega_F = v_F tan(delta_F) (unit wheelbase)
    return v_F * ca.tan(delta_F)


def speed_setpoint(delta_F, g):
    # eq (6): v_F^d = max(v_min, v_max exp(-k_delta |delta_F|))
    return ca.fmax(g.v_min, g.v_max * ca.exp(-g.k_delta * ca.fabs(delta_F)))


def formation_speed_cap(delta_F, v_module_max, l_max):
    """Largest v_F^d with v_F + l_max |omega_F| <= v_module_max (rate-aware option, not in the paper).

    With omega_F = v_F tan(delta_F) (Sec. 2.2) every module's reference speed of eqs (8), (11),
    |v_F [cos th_F, sin th_F] + l_i omega_F [-sin, cos]| <= v_F + l_i |omega_F|, stays below
    ``v_module_max`` when v_F <= v_module_max / (1 + l_max |tan delta_F|).
    """
    return v_module_max / (1 + l_max * ca.fabs(ca.tan(delta_F)))


def preview_speed_cap(kappa_ahead, d_ahead, v_module_max, l_max, a_brake, k_p):
    """Largest v_F^d from which the VRS can brake at ``a_brake`` to the formation cap of every previewed point.

    At a path point of curvature kappa_j the VRS turns at omega_F = v_F kappa_j when it follows
    the path, so the modules' reference speeds stay below ``v_module_max`` at v_F <= cap_j =
    v_module_max / (1 + l_max kappa_j); a point d_j ahead is reached at that speed from
    sqrt(cap_j^2 + 2 a_brake d_j), lowered by the lag a_brake / k_p of the P speed loop on a
    ramp (:func:`braking_speed`) but not below cap_j. The minimum over the points
    (rate-aware option, not in the paper).
    """
    cap = v_module_max / (1 + l_max * ca.fabs(kappa_ahead))
    return ca.mmin(ca.fmax(cap, braking_speed(cap, d_ahead, a_brake, k_p)))


def braking_speed(v_end, d, a, k_p):
    """Speed set-point from which the VRS slows to ``v_end`` within the distance ``d`` (negative: 0) at deceleration ``a``.

    sqrt(v_end^2 + 2 a d) is that speed for the VRS itself; its P speed loop lags a ramp of
    slope a by a / k_p, so the set-point is lowered by that lag (not in the paper).
    """
    lag = a / ca.fmax(k_p, 1e-3)
    return ca.sqrt(v_end**2 + 2 * a * ca.fmax(d, 0)) - lag


def end_of_path_speed_cap(s_remaining, a_stop, k_p):
    """Speed set-point cap that stops the VRS at the end of an open path.

    :func:`braking_speed` to rest within s_remaining at deceleration a_stop, lag included
    (without the lag the VRS overshoots the end by ~0.5 m), and not below 0.
    """
    return ca.fmax(0, braking_speed(0, s_remaining, a_stop, k_p))


def pid_speed_step(e, integral, e_prev, dt, g):
    """PID on the speed error with output clamp and conditional-integration anti-windup.

    Returns ``(a, integral_next)``: the VRS acceleration and the updated error integral. The
    integral is frozen whenever the unclamped output is saturated and the error pushes further
    into the saturation.
    """
    derivative = (e - e_prev) / dt
    a_raw = g.k_p * e + g.k_i * integral + g.k_d * derivative
    a = ca.fmin(g.a_max, ca.fmax(-g.a_max, a_raw))
    saturated = ca.logic_and(ca.fabs(a_raw) > g.a_max, e * a_raw > 0)
    integral_next = ca.if_else(saturated, integral, integral + e * dt)
    return a, integral_next


def lookahead_function(mode: str = "dynamic", reading: str = "product") -> ca.Function:
    """``vrs_lookahead(v_F, kappa, pursuit) -> L_d``: eq (5) (or the static L_d of ref. [19])."""
    if mode not in LOOKAHEAD_MODES:
        raise ValueError(f"lookahead mode: expected one of {LOOKAHEAD_MODES}, got {mode!r}")
    v_F, kappa, p = sym("v_F"), sym("kappa"), sym("pursuit", PursuitGains.size())
    g = unpack(p, PursuitGains)
    L_d = lookahead_distance(v_F, kappa, g, reading) if mode == "dynamic" else g.L_static
    return ca.Function("vrs_lookahead", [v_F, kappa, p], [L_d], ["v_F", "kappa", "pursuit"], ["L_d"])


def ppc_pid_step_function(speed_cap: bool = False) -> ca.Function:
    """``ppc_pid_step``: the VRS controller for one control period, given the look-ahead point.

    Inputs: ``q_F[3]`` (x, y, th), ``v_F`` (measured speed), ``target[2]`` (look-ahead point),
    ``s_remaining`` (path length left, inf on closed paths), ``pid_state[2]`` (error integral,
    previous error), ``pursuit[n]`` (PursuitGains), ``dt``.
    Outputs: ``accel`` (m/s^2), ``delta`` (rad), ``omega_F`` (rad/s), ``v_set`` (m/s),
    ``pid_state_next[2]``, ``kappa_pp`` (1/m).

    The curvature of eq (3) uses the chord to the target, |target - p_F|: it equals L_d when
    the target lies at the look-ahead distance, and stays geometric when the VRS is farther
    from the path than L_d (then the target is the fallback point of ``Path.lookahead_point``).

    A target behind the VRS is steered at the limit (:func:`behind_target_curvature`) while
    the path goes on past it (``s_remaining`` > chord: a hairpin, a U-turn); once the VRS has
    passed the end point of an open path, the end is behind it and eq (3) applies unchanged
    (the VRS stops there instead of turning back).

    ``speed_cap``: one more input ``speed_cap[2 + 2 N_PREVIEW] = (v_module_max, l_max,
    kappa_1..kappa_P, d_1..d_P)`` (curvatures of the path points d_j ahead) and eq (6)'s
    set-point also capped by :func:`formation_speed_cap` and :func:`preview_speed_cap`
    (braking at ``a_stop``): the rate-aware option.
    """
    q_F, v_F, target, s_rem = sym("q_F", 3), sym("v_F"), sym("target", 2), sym("s_remaining")
    pid_state, p, dt = sym("pid_state", 2), sym("pursuit", PursuitGains.size()), sym("dt")
    g = unpack(p, PursuitGains)
    d = target - q_F[:2]
    c, s = ca.cos(q_F[2]), ca.sin(q_F[2])
    local_x, local_y = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    chord = ca.fmax(ca.sqrt(local_x**2 + local_y**2), 1e-6)
    alpha = ca.atan2(local_y, local_x)
    kappa_pp = behind_target_curvature(alpha, chord, pure_pursuit_curvature(alpha, chord), s_rem > chord)
    delta = steering_angle(kappa_pp)
    v_set = ca.fmin(speed_setpoint(delta, g), end_of_path_speed_cap(s_rem, g.a_stop, g.k_p))
    inputs, names = [q_F, v_F, target, s_rem, pid_state, p, dt], ["q_F", "v_F", "target", "s_remaining", "pid_state",
                                                                   "pursuit", "dt"]
    if speed_cap:
        cap = sym("speed_cap", 2 + 2 * N_PREVIEW)
        kappa_ahead, d_ahead = cap[2:2 + N_PREVIEW], cap[2 + N_PREVIEW:]
        v_set = ca.fmin(v_set, ca.fmin(formation_speed_cap(delta, cap[0], cap[1]),
                                       preview_speed_cap(kappa_ahead, d_ahead, cap[0], cap[1], g.a_stop, g.k_p)))
        inputs, names = inputs + [cap], names + ["speed_cap"]
    e = v_set - v_F
    accel, integral_next = pid_speed_step(e, pid_state[0], pid_state[1], dt, g)
    omega_F = vrs_angular_rate(v_F, delta)
    return ca.Function(
        "ppc_pid_step_capped" if speed_cap else "ppc_pid_step", inputs,
        [accel, delta, omega_F, v_set, ca.vertcat(integral_next, e), kappa_pp],
        names, ["accel", "delta", "omega_F", "v_set", "pid_state_next", "kappa_pp"],
    )


def vrs_ode_function() -> ca.Function:
    """``vrs_ode``: VRS unicycle with speed dynamics, x = (x, y, th, v), u = (accel, delta).

    xdot = v cos th, ydot = v sin th, thdot = omega_F = v tan(delta) (Sec. 2.2), vdot = accel.
    """
    x, u = sym("x", 4), sym("u", 2)
    omega = vrs_angular_rate(x[3], u[1])
    xdot = ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), omega, u[0])
    return ca.Function("vrs_ode", [x, u], [xdot], ["x", "u"], ["xdot"])
