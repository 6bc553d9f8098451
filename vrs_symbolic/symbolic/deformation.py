"""Expressions of the deformation planner (issue 21): a moving slot along the VRS arc length s.

CasADi only, no numbers: the planner (:mod:`vrs_symbolic.schedule.planner`) builds its NLP from
these. A slot is its position p_iF = (x, y) in the VRS frame (eq (1) in Cartesian form, so a
slot may pass near the VRS centre); along the path the VRS moves at speed v_F with s-dot = v_F
and turns at omega_F = kappa(s) v_F.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["lateral_offset", "connector_length_squared", "module_velocity_along_path", "polar_slot_derivatives"]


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
    # eq (8) in full, in the VRS frame, with s-dot = v_F and omega_F = kappa v_F:
    # v_F [1, 0] + omega_F J p_iF + d p_iF / dt
    return v_F * (ca.vertcat(1 - kappa * p[1, :], kappa * p[0, :]) + dp_ds)  # one column per instant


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
