"""Expressions of the deformation planner (issue 21): a moving slot along the VRS arc length s.

CasADi only, no numbers: the planner (:mod:`vrs_symbolic.schedule.planner`) builds its NLP from
these. A slot is its position p_iF = (x, y) in the VRS frame (eq (1) in Cartesian form, so a
slot may pass near the VRS centre); along the path the VRS moves at speed v_F with s-dot = v_F
and turns at omega_F = kappa(s) v_F.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["lateral_offset", "connector_length_squared", "module_velocity_along_path", "polar_slot_derivatives",
           "piecewise_cubic", "scheduled_slot", "scheduled_slot_function"]


def lateral_offset(p, kappa):
    """Signed distance (left > 0) of a slot at p = (x, y) from a path of curvature ``kappa`` at the VRS.

    Second order in x: the path point x ahead of the VRS lies kappa x^2 / 2 to its left, so the
    slot is y - kappa x^2 / 2 off the path (eq (2) with the VRS on the path, heading along it).
    """
    return p[1, :] - kappa * p[0, :] ** 2 / 2  # rows: one column per slot


def connector_length_squared(p_a, p_b, attach_a, attach_b):
    """|p_b + r_b - p_a - r_a|^2: a link's connector length when both modules head as the VRS (VRS frame)."""
    d = p_b + attach_b - p_a - attach_a  # one column per instant
    return ca.sum1(d**2)


def module_velocity_along_path(p, dp_ds, v_F, kappa):
    """Eq (8) in full in the VRS frame (``frames.vrs_frame_module_velocity``) along a path:
    s-dot = v_F, omega_F = kappa v_F, d p_iF / dt = v_F d p_iF / ds (one column per instant)."""
    from vrs_symbolic.symbolic.frames import vrs_frame_module_velocity

    return vrs_frame_module_velocity(v_F, kappa * v_F, p, v_F * dp_ds)


def polar_slot_derivatives(p, dp, ddp):
    """(l, th, l', th', l'', th'') of a slot from p = (x, y) and its first two derivatives (any variable).

    l = |p|, th = atan2(y, x): l' = p.p'/l, th' = (x y' - y x')/l^2 and their derivatives
    (eq (1) inverted; singular at l = 0, where the planner keeps no moving slot).
    """
    x, y, xd, yd, xdd, ydd = p[0], p[1], dp[0], dp[1], ddp[0], ddp[1]
    l2 = x**2 + y**2
    l = ca.sqrt(l2)
    cross = x * yd - y * xd
    l_d = (x * xd + y * yd) / l
    th_d = cross / l2
    l_dd = (xd**2 + yd**2 + x * xdd + y * ydd) / l - l_d**2 / l
    th_dd = (x * ydd - y * xdd) / l2 - 2 * cross * (x * xd + y * yd) / l2**2
    return ca.vertcat(l, ca.atan2(y, x), l_d, th_d, l_dd, th_dd)


def piecewise_cubic(s, breaks, coeffs):
    """Value, first and second derivative at ``s`` of a piecewise cubic (scipy PPoly layout).

    ``breaks`` (K,) increasing; ``coeffs`` (4, K-1): on [b_j, b_j+1] the cubic
    c0 t^3 + c1 t^2 + c2 t + c3 with t = s - b_j. ``s`` is clamped to [b_0, b_K-1] and the
    derivatives are zero outside (a schedule window holds its end shapes there). Branch-free
    (one mask per interval), so the generated C has no data-dependent loop.
    """
    K = breaks.numel()
    inside = (s >= breaks[0]) * (s <= breaks[K - 1])
    sc = ca.fmin(ca.fmax(s, breaks[0]), breaks[K - 1])
    value, d1, d2 = 0, 0, 0
    for j in range(K - 1):
        upper = (sc <= breaks[j + 1]) if j == K - 2 else (sc < breaks[j + 1])
        mask = (sc >= breaks[j]) * upper
        t = sc - breaks[j]
        c0, c1, c2, c3 = coeffs[0, j], coeffs[1, j], coeffs[2, j], coeffs[3, j]
        value += mask * (((c0 * t + c1) * t + c2) * t + c3)
        d1 += mask * ((3 * c0 * t + 2 * c1) * t + c2)
        d2 += mask * (6 * c0 * t + 2 * c1)
    return value, inside * d1, inside * d2


def scheduled_slot(s, s_dot, s_ddot, breaks, coeffs_x, coeffs_y, nominal_theta):
    """The moving slot (rows of ``frames.MOVING_SLOT_ROWS``) of one module at arc length ``s``.

    Its VRS-frame position (x(s), y(s)) is a piecewise cubic; time derivatives by the chain rule
    (s-dot, s-ddot); then eq (1) inverted (:func:`polar_slot_derivatives`), th kept within pi of
    ``nominal_theta``. A slot at the VRS centre (|p| < 1e-9 m) is (0, nominal_theta, 0, ...).
    """
    from vrs_symbolic.symbolic._util import wrap_angle

    x, dx, ddx = piecewise_cubic(s, breaks, coeffs_x)
    y, dy, ddy = piecewise_cubic(s, breaks, coeffs_y)
    p = ca.vertcat(x, y)
    dp = ca.vertcat(dx, dy) * s_dot
    ddp = ca.vertcat(ddx, ddy) * s_dot**2 + ca.vertcat(dx, dy) * s_ddot
    centre = ca.sumsqr(p) < 1e-18
    safe = ca.if_else(centre, ca.vertcat(1, 0), p)  # no 0/0 in the branch not taken
    polar = polar_slot_derivatives(safe, dp, ddp)
    theta = nominal_theta + wrap_angle(polar[1] - nominal_theta)
    moving = ca.vertcat(polar[0], theta, polar[2:6])
    return ca.if_else(centre, ca.vertcat(0, nominal_theta, 0, 0, 0, 0), moving)


def scheduled_slot_function(n_stations: int) -> ca.Function:
    """``scheduled_slot(s, s_dot, s_ddot, breaks[K], coeffs_x[4x(K-1)], coeffs_y[4x(K-1)], theta_nominal) -> slot[6]``.

    One module's moving slot from its schedule window (:func:`scheduled_slot`): what the
    simulator evaluates and what a module computes on board (generated C).
    """
    K = int(n_stations)
    if K < 2:
        raise ValueError(f"n_stations: expected an integer >= 2, got {n_stations!r}")
    s, sd, sdd = ca.SX.sym("s"), ca.SX.sym("s_dot"), ca.SX.sym("s_ddot")
    b, cx, cy, th0 = ca.SX.sym("breaks", K), ca.SX.sym("coeffs_x", 4, K - 1), ca.SX.sym("coeffs_y", 4, K - 1), ca.SX.sym("theta_nominal")
    return ca.Function(f"scheduled_slot_k{K}", [s, sd, sdd, b, cx, cy, th0], [scheduled_slot(s, sd, sdd, b, cx, cy, th0)],
                       ["s", "s_dot", "s_ddot", "breaks", "coeffs_x", "coeffs_y", "theta_nominal"], ["slot"])
