"""Kinematic backstepping: error transform eq (17), error model eq (18), W1 eq (19), law eq (21)."""

from __future__ import annotations

import casadi as ca

from vrs_symbolic.symbolic._util import sym, wrap_angle


def error_transform(th):
    """T_e(th) of eq (17)."""
    c, s = ca.cos(th), ca.sin(th)
    return ca.vertcat(ca.horzcat(c, s, 0), ca.horzcat(-s, c, 0), ca.horzcat(0, 0, 1))


def pose_error(q, q_r, wrap: bool = True):
    # eq (17): [e_x, e_y, e_th] = T_e(th) (q_r - q); e_th wrapped to (-pi, pi] when wrap
    e = ca.mtimes(error_transform(q[2]), q_r - q)
    if wrap:
        e = ca.vertcat(e[0], e[1], wrap_angle(e[2]))
    return e


def error_model_closed_form(e, V, V_r):
    # eq (18) as docs/readings.rst prints it (the reference the derived model is checked against)
    e_x, e_y, e_th = e[0], e[1], e[2]
    v, omega, v_r, omega_r = V[0], V[1], V_r[0], V_r[1]
    return ca.vertcat(omega * e_y - v + v_r * ca.cos(e_th), -omega * e_x + v_r * ca.sin(e_th), omega_r - omega)


def lyapunov_W1(e, K_y):
    # eq (19): W1 = (e_x^2 + e_y^2)/2 + (1 - cos e_th)/K_y
    return (e[0] ** 2 + e[1] ** 2) / 2 + (1 - ca.cos(e[2])) / K_y


def kinematic_law(e, V_r, K_x, K_y, K_th):
    # eq (21): v_c = v_r cos e_th + K_x e_x, omega_c = omega_r + v_r (K_y e_y + K_th sin e_th)
    v_r, omega_r = V_r[0], V_r[1]
    return ca.vertcat(v_r * ca.cos(e[2]) + K_x * e[0], omega_r + v_r * (K_y * e[1] + K_th * ca.sin(e[2])))


def W1_dot_closed_form(e, V_r, K_x, K_y, K_th):
    # eq (20) under eq (21): W1dot = -K_x e_x^2 - (K_th v_r / K_y) sin^2 e_th
    return -K_x * e[0] ** 2 - K_th * V_r[0] / K_y * ca.sin(e[2]) ** 2


def kinematic_law_function() -> ca.Function:
    """``kinematic_law(q[3], q_r[3], V_r[2], gains[3]) -> V_c[2]``: eqs (17) and (21).

    ``gains = (K_x, K_y, K_th)``.
    """
    q, q_r, V_r, k = sym("q", 3), sym("q_r", 3), sym("V_r", 2), sym("gains", 3)
    # eq (21) uses e_th only through sin and cos: the unwrapped difference gives the same
    # values and saves the atan2 of the wrap (about a fifth of the generated C's time)
    V_c = kinematic_law(pose_error(q, q_r, wrap=False), V_r, k[0], k[1], k[2])
    return ca.Function("kinematic_law", [q, q_r, V_r, k], [V_c], ["q", "q_r", "V_r", "gains"], ["V_c"])


# --------------------------------------------------------------------------------------------
# rate-aware kinematic layer (not in the paper; every piece off by default)
# --------------------------------------------------------------------------------------------

V_SCHEDULE_FLOOR = 1e-6  # |v_r| T below this counts as standing still for the schedule, m


def speed_schedule(v_r, dt, schedule_vT):
    """sigma(v_r) = min(1, schedule_vT / (|v_r| T)): the factor of the speed schedule of eq (21).

    With K_y -> sigma^2 K_y and K_th -> sigma K_th, the linearised one-period map about straight
    motion has the characteristic polynomial of the paper's law at the *effective* v_r T =
    sigma v_r T <= schedule_vT (the map depends on v_r T K_th and (v_r T)^2 K_y only,
    :func:`vrs_symbolic.verify.discrete.analytic_straight_line_condition`); ``schedule_vT`` is
    derived from that map for a spectral radius bound (:mod:`vrs_symbolic.verify.schedule`).
    """
    vT = ca.fmax(ca.fabs(v_r) * dt, V_SCHEDULE_FLOOR)
    return ca.fmin(1, schedule_vT / vT)


def scheduled_gains(K_y, K_th, sigma):
    # eq (21) with scheduled gains: (K_y sigma^2, K_th sigma), both still > 0 for sigma in (0, 1]
    return K_y * sigma**2, K_th * sigma


def limit_yaw_rate(omega_c, omega_prev, started, dt, omega_max=None, rate_max=None):
    """|omega_c| <= omega_max (when given), then |omega_c - omega_prev| <= rate_max T after the first call."""
    if rate_max is not None:
        step = rate_max * dt
        limited = ca.fmin(omega_prev + step, ca.fmax(omega_prev - step, omega_c))
        omega_c = started * limited + (1 - started) * omega_c
    if omega_max is not None:
        omega_c = ca.fmin(omega_max, ca.fmax(-omega_max, omega_c))
    return omega_c


def rate_aware_kinematic_law(e, V_r, K_x, K_y, K_th, ra, dt, options, omega_prev=0.0, started=0.0):
    """Eq (21) with the rate-aware options: scheduled K_y, K_th, then the omega_c limits.

    ``ra`` has the attributes of :class:`vrs_symbolic.params.RateAwareGains`, ``options`` of
    :class:`vrs_symbolic.params.RateAwareOptions`; ``omega_prev`` and ``started`` (the
    previous omega_c and whether there is one) serve the rate limit.
    """
    if options.schedule:
        K_y, K_th = scheduled_gains(K_y, K_th, speed_schedule(V_r[0], dt, ra.schedule_vT))
    V_c = kinematic_law(e, V_r, K_x, K_y, K_th)
    if options.omega_limit or options.omega_rate_limit:
        omega_c = limit_yaw_rate(V_c[1], omega_prev, started, dt,
                                 ra.omega_c_max if options.omega_limit else None,
                                 ra.omega_c_rate_max if options.omega_rate_limit else None)
        V_c = ca.vertcat(V_c[0], omega_c)
    return V_c
