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
    # eq (18) as READING.md prints it (the reference the derived model is checked against)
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
