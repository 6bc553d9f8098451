"""Frames of the virtual rigid framework and the desired module motion, eqs (1)-(2), (7)-(14)."""

from __future__ import annotations

import casadi as ca

from vrs_symbolic.params import AdmittanceParams
from vrs_symbolic.symbolic._util import sym, unpack, wrap_angle

OMEGA_R_MODES = ("vrs", "heading_rate")


def rotation(th):
    """R(th) = [[cos, -sin], [sin, cos]], the planar rotation of eq (2)."""
    c, s = ca.cos(th), ca.sin(th)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def slot_position(l, th_slot):
    # eq (1): p_iF = l_i [cos th_iF, sin th_iF]
    return ca.vertcat(l * ca.cos(th_slot), l * ca.sin(th_slot))


def desired_module_position(p_F, th_F, l, th_slot):
    # eq (2): p_i^d = p_F + R(th_F) p_iF
    return p_F + ca.mtimes(rotation(th_F), slot_position(l, th_slot))


def desired_module_velocity(v_F, omega_F, th_F, l, th_slot):
    # eqs (7)-(8): time derivative of eq (2) for a unicycle VRS
    return ca.vertcat(
        v_F * ca.cos(th_F) - l * omega_F * ca.sin(th_F + th_slot),
        v_F * ca.sin(th_F) + l * omega_F * ca.cos(th_F + th_slot),
    )


def admittance_velocity(v_a, F_ext, M_a, B_a, dt):
    # eq (9): M_a dv_a/dt + B_a v_a = F_ext, one explicit Euler step of the sampling time dt
    return v_a + dt / M_a * (F_ext - B_a * v_a)


def compensated_module_velocity(v_nominal, v_a, phi):
    # eq (10): eq (8) plus the admittance compensation along the force direction phi
    return v_nominal + v_a * ca.vertcat(ca.cos(phi), ca.sin(phi))


def reference_speed(p_dot):
    # eq (11): v_r = |(xdot_r, ydot_r)|
    return ca.sqrt(ca.sumsqr(p_dot))


def reference_heading(p_dot, th_hold, v_hold):
    # eq (13): th_r = atan2(ydot_r, xdot_r), held at th_hold while v_r < v_hold (atan2(0, 0))
    v = reference_speed(p_dot)
    return ca.if_else(v > v_hold, ca.atan2(p_dot[1], p_dot[0]), th_hold)


def module_reference_function(omega_r_mode: str = "vrs") -> ca.Function:
    """``module_reference``: desired module state q_r, V_r from the VRS motion, eq (14).

    Inputs: ``q_F[3]``, ``V_F[2]`` (v_F, omega_F), ``slot[2]`` (l_i, th_iF), ``force[2]``
    (F_ext magnitude in N along direction phi in rad), ``ref_state[2]`` (th_r of the previous
    step, admittance velocity v_a), ``admittance[2]`` (AdmittanceParams), ``dt``, ``v_hold``.
    Outputs: ``q_r[3]``, ``V_r[2]``, ``ref_state_next[2]``.

    ``omega_r_mode``: ``"vrs"`` (paper eq (12): omega_r = omega_F) or ``"heading_rate"``
    (omega_r = d th_r / dt, backward difference over dt).
    """
    if omega_r_mode not in OMEGA_R_MODES:
        raise ValueError(f"omega_r_mode: expected one of {OMEGA_R_MODES}, got {omega_r_mode!r}")
    q_F, V_F, slot, force, ref_state = sym("q_F", 3), sym("V_F", 2), sym("slot", 2), sym("force", 2), sym("ref_state", 2)
    adm_vec, dt, v_hold_sym = sym("admittance", AdmittanceParams.size()), sym("dt"), sym("v_hold")
    adm = unpack(adm_vec, AdmittanceParams)
    l, th_slot = slot[0], slot[1]
    th_prev, v_a_prev = ref_state[0], ref_state[1]
    p_r = desired_module_position(q_F[:2], q_F[2], l, th_slot)
    v_a = admittance_velocity(v_a_prev, force[0], adm.M_a, adm.B_a, dt)
    p_dot = compensated_module_velocity(desired_module_velocity(V_F[0], V_F[1], q_F[2], l, th_slot), v_a, force[1])
    v_r = reference_speed(p_dot)
    th_r_raw = reference_heading(p_dot, th_prev, v_hold_sym)
    th_r = th_prev + wrap_angle(th_r_raw - th_prev)  # continuous (unwrapped) heading
    if omega_r_mode == "vrs":
        omega_r = V_F[1]  # eq (12)
    else:
        omega_r = (th_r - th_prev) / dt
    q_r = ca.vertcat(p_r, th_r)
    V_r = ca.vertcat(v_r, omega_r)
    return ca.Function(
        "module_reference",
        [q_F, V_F, slot, force, ref_state, adm_vec, dt, v_hold_sym],
        [q_r, V_r, ca.vertcat(th_r, v_a)],
        ["q_F", "V_F", "slot", "force", "ref_state", "admittance", "dt", "v_hold"],
        ["q_r", "V_r", "ref_state_next"],
    )
