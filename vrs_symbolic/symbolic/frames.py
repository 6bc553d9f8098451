"""Frames of the virtual rigid framework and the desired module motion, eqs (1)-(2), (7)-(14)."""

from __future__ import annotations

import casadi as ca

from vrs_symbolic._expr import integer
from vrs_symbolic.param_blocks import AdmittanceParams
from vrs_symbolic.symbolic._util import sym, unpack, wrap_angle

OMEGA_R_MODES = ("vrs", "heading_rate")
#: Readings of the velocity term of eq (9) (docs/readings.rst: the paper prints v_a = M_a^-1 (F_ext - B_a v) dt):
#: ``"compensation"``: v is the compensation v_a itself, M_a dv_a/dt + B_a v_a = F_ext (a
#: first-order admittance on the force magnitude, v_a added along the current phi; the printed
#: scalar form, and the one ``module_reference`` -- the unlinked module period -- steps);
#: ``"module_velocity"``: v is the module's measured velocity along phi relative to its eq (8)
#: velocity (the admittance damps the module's own motion); ``"vector"`` (the default of
#: ``LawOptions.admittance``, the linked loop's): the compensation reading on the force vector,
#: M_a dv_a/dt + B_a v_a = F_ext [cos phi, sin phi] with v_a a world-frame vector (equal to
#: "compensation" while phi is constant; a v_a >= 0 carried along a phi that turns, or jumps
#: where the net force passes through zero, it is not).
ADMITTANCE_READINGS = ("compensation", "module_velocity", "vector")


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


def slot_velocity(l, th_slot, l_dot, th_slot_dot):
    # eq (1) differentiated: d/dt p_iF for a moving slot (l_i(t), th_iF(t))
    return ca.vertcat(l_dot * ca.cos(th_slot) - l * th_slot_dot * ca.sin(th_slot),
                      l_dot * ca.sin(th_slot) + l * th_slot_dot * ca.cos(th_slot))


def slot_acceleration(l, th_slot, l_dot, th_slot_dot, l_ddot, th_slot_ddot):
    """d^2/dt^2 p_iF of eq (1) for a moving slot (l_i(t), th_iF(t)), in the VRS frame."""
    c, s = ca.cos(th_slot), ca.sin(th_slot)
    radial = l_ddot - l * th_slot_dot**2
    tangential = l * th_slot_ddot + 2 * l_dot * th_slot_dot
    return ca.vertcat(radial * c - tangential * s, radial * s + tangential * c)


def vrs_frame_module_velocity(v_F, omega_F, p_slot, p_slot_dot):
    # eq (8) in full, in the VRS frame: R(th_F)^T d/dt [p_F + R(th_F) p_iF] = v_F [1, 0] + omega_F J p_iF + d/dt p_iF
    # (columns: one per slot or instant)
    return ca.vertcat(v_F - omega_F * p_slot[1, :], omega_F * p_slot[0, :]) + p_slot_dot


def moving_slot_module_velocity(v_F, omega_F, th_F, l, th_slot, l_dot, th_slot_dot):
    """Eq (8) in full for a moving slot (l_i(t), th_iF(t)), world frame: R(th_F) times :func:`vrs_frame_module_velocity`.

    Written as the fixed slot's eq (8) plus R(th_F) d/dt p_iF so that zero slot rates give the
    fixed slot's numbers bit for bit (x + 0 = x).
    """
    return desired_module_velocity(v_F, omega_F, th_F, l, th_slot) + ca.mtimes(rotation(th_F),
                                                                              slot_velocity(l, th_slot, l_dot, th_slot_dot))


def moving_slot_heading_rate(v_F, omega_F, l, th_slot, l_dot, th_slot_dot, l_ddot, th_slot_ddot):
    """omega_r of eq (12) for a moving slot: omega_F plus the turn rate of the slot's velocity in the VRS frame.

    th_r = th_F + atan2(u_y, u_x) with u = [v_F, 0] + omega_F J p_iF + d/dt p_iF the module's
    eq (8) velocity in the VRS frame, so omega_r = omega_F + (u_x du_y - u_y du_x) / |u|^2 with
    du = omega_F J d/dt p_iF + d^2/dt^2 p_iF (the VRS accelerations dv_F/dt, d omega_F/dt are
    not inputs of the module reference and are left out). A fixed slot gives omega_F (eq (12)).
    """
    p = slot_position(l, th_slot)
    p_dot = slot_velocity(l, th_slot, l_dot, th_slot_dot)
    p_ddot = slot_acceleration(l, th_slot, l_dot, th_slot_dot, l_ddot, th_slot_ddot)
    u = vrs_frame_module_velocity(v_F, omega_F, p, p_dot)
    du = ca.vertcat(-omega_F * p_dot[1], omega_F * p_dot[0]) + p_ddot
    u2 = ca.sumsqr(u)
    return omega_F + ca.if_else(u2 > 1e-12, (u[0] * du[1] - u[1] * du[0]) / ca.fmax(u2, 1e-12), 0)


#: Rows of the ``slot`` input of the moving-slot module references: (l_i, th_iF) and their first
#: and second time derivatives.
MOVING_SLOT_ROWS = ("l", "th", "l_dot", "th_dot", "l_ddot", "th_ddot")


def admittance_velocity(v_a, F_ext, M_a, B_a, dt, damped=None):
    """v_a after one explicit Euler step of the sampling time ``dt``; ``damped``: the velocity B_a damps (default v_a).

    Every reading of :data:`ADMITTANCE_READINGS` is this step: ``"compensation"`` (scalar v_a,
    F_ext), ``"module_velocity"`` (``damped`` = the module's velocity along phi relative to
    eq (8)), ``"vector"`` (world-frame v_a and F_ext [cos phi, sin phi]).
    """
    # eq (9): M_a dv_a/dt + B_a v_a = F_ext
    return v_a + dt / M_a * (F_ext - B_a * (v_a if damped is None else damped))


def compensated_module_velocity(v_nominal, v_a, phi):
    # eq (10): eq (8) plus the admittance compensation along the force direction phi
    return v_nominal + v_a * ca.vertcat(ca.cos(phi), ca.sin(phi))


def _magnitude(size2):
    """sqrt(size2) (size2 >= 0, elementwise), with derivative 0 instead of sqrt's NaN at 0.

    The same value; the branch keeps forward derivatives through a vector at rest finite (the
    tuner differentiates the loop from a start at rest, links unloaded, v_a = 0)."""
    positive = size2 > 0
    return ca.if_else(positive, ca.sqrt(ca.if_else(positive, size2, 1)), 0)


def reference_speed(p_dot):
    # eq (11): v_r = |(xdot_r, ydot_r)|
    return _magnitude(ca.sumsqr(p_dot))


def reference_heading(p_dot, th_hold, v_hold):
    # eq (13): th_r = atan2(ydot_r, xdot_r), held at th_hold while v_r < v_hold (atan2(0, 0))
    v = reference_speed(p_dot)
    return ca.if_else(v > v_hold, ca.atan2(p_dot[1], p_dot[0]), th_hold)


def module_reference_function(omega_r_mode: str = "vrs", moving_slots: bool = False) -> ca.Function:
    """``module_reference``: desired module state q_r, V_r from the VRS motion, eq (14).

    Inputs: ``q_F[3]``, ``V_F[2]`` (v_F, omega_F), ``slot[2]`` (l_i, th_iF), ``force[2]``
    (F_ext magnitude in N along direction phi in rad), ``ref_state[2]`` (th_r of the previous
    step, admittance velocity v_a), ``admittance[2]`` (AdmittanceParams), ``dt``, ``v_hold``.
    Outputs: ``q_r[3]``, ``V_r[2]``, ``ref_state_next[2]``.

    ``omega_r_mode``: ``"vrs"`` (paper eq (12): omega_r = omega_F) or ``"heading_rate"``
    (omega_r = d th_r / dt, backward difference over dt).
    ``moving_slots``: the ``slot`` input has the six rows of :data:`MOVING_SLOT_ROWS`; eq (8) is
    then :func:`moving_slot_module_velocity` and, with ``omega_r_mode="vrs"``, eq (12) is
    :func:`moving_slot_heading_rate` (as in :func:`admitted_reference_function`; the unlinked
    loop's slot schedule). Off (default): the fixed-slot graph, unchanged.
    """
    if omega_r_mode not in OMEGA_R_MODES:
        raise ValueError(f"omega_r_mode: expected one of {OMEGA_R_MODES}, got {omega_r_mode!r}")
    if not isinstance(moving_slots, bool):
        raise TypeError(f"moving_slots: expected True or False, got {moving_slots!r}")
    n_slot = len(MOVING_SLOT_ROWS) if moving_slots else 2
    q_F, V_F, slot, force, ref_state = sym("q_F", 3), sym("V_F", 2), sym("slot", n_slot), sym("force", 2), sym("ref_state", 2)
    adm_vec, dt, v_hold_sym = sym("admittance", AdmittanceParams.size()), sym("dt"), sym("v_hold")
    adm = unpack(adm_vec, AdmittanceParams)
    th_prev, v_a_prev = ref_state[0], ref_state[1]
    v_a = admittance_velocity(v_a_prev, force[0], adm.M_a, adm.B_a, dt)
    nominal = (moving_slot_module_velocity(V_F[0], V_F[1], q_F[2], slot[0], slot[1], slot[2], slot[3])
               if moving_slots else None)
    p_r, v_r, th_r, omega_r = _reference_from_compensation(q_F, V_F, slot, lambda v: compensated_module_velocity(v, v_a, force[1]),
                                                           th_prev, dt, v_hold_sym, omega_r_mode, nominal)
    if moving_slots and omega_r_mode == "vrs":
        omega_r = moving_slot_heading_rate(V_F[0], V_F[1], *(slot[k] for k in range(len(MOVING_SLOT_ROWS))))
    q_r = ca.vertcat(p_r, th_r)
    V_r = ca.vertcat(v_r, omega_r)
    return ca.Function(
        "module_reference_moving" if moving_slots else "module_reference",
        [q_F, V_F, slot, force, ref_state, adm_vec, dt, v_hold_sym],
        [q_r, V_r, ca.vertcat(th_r, v_a)],
        ["q_F", "V_F", "slot", "force", "ref_state", "admittance", "dt", "v_hold"],
        ["q_r", "V_r", "ref_state_next"],
    )


def _reference_from_compensation(q_F, V_F, slot, compensate, th_prev, dt, v_hold, omega_r_mode, nominal=None):
    """p_r, v_r, th_r, omega_r of eqs (2), (10)-(13); ``compensate`` maps eq (8)'s velocity to eq (10)'s.

    ``nominal``: eq (8)'s velocity when it is not the fixed slot's (a moving slot).
    """
    l, th_slot = slot[0], slot[1]
    p_r = desired_module_position(q_F[:2], q_F[2], l, th_slot)
    if nominal is None:
        nominal = desired_module_velocity(V_F[0], V_F[1], q_F[2], l, th_slot)
    p_dot = compensate(nominal)
    v_r = reference_speed(p_dot)
    th_r_raw = reference_heading(p_dot, th_prev, v_hold)
    th_r = th_prev + wrap_angle(th_r_raw - th_prev)  # continuous (unwrapped) heading
    if omega_r_mode == "vrs":
        omega_r = V_F[1]  # eq (12)
    else:
        omega_r = (th_r - th_prev) / dt
    return p_r, v_r, th_r, omega_r


def admitted_reference_function(omega_r_mode: str = "vrs", reading: str = "vector", moving_slots: bool = False) -> ca.Function:
    """``admitted_reference``: eq (14) with the admittance eqs (9)-(10) on a measured force.

    As ``module_reference``, with the reference state of the linked loop
    (``ADMITTED_REFERENCE_STATE``: th_r_prev, v_a, v_a_x, v_a_y; the vector reading keeps its
    world-frame v_a in the last two) and one more input, ``V_module[2]``: the module's
    measured velocity in the world frame (v cos th, v sin th), which the ``"module_velocity"``
    reading of eq (9) (:data:`ADMITTANCE_READINGS`) damps along phi after removing the eq (8)
    velocity; the other readings ignore it. With the ``"compensation"`` reading the outputs are
    ``module_reference``'s.
    ``moving_slots``: the ``slot`` input has the six rows of :data:`MOVING_SLOT_ROWS` (the slot
    and its time derivatives); eq (8) is then :func:`moving_slot_module_velocity` (the l-dot and
    theta-dot terms) and, with ``omega_r_mode="vrs"``, eq (12) is
    :func:`moving_slot_heading_rate`. Off (default): the fixed-slot graph, unchanged.
    Inputs: ``q_F``, ``V_F``, ``slot``, ``force[2]`` (F_ext, phi; phi in the world frame),
    ``ref_state[4]``, ``V_module[2]``, ``admittance``, ``dt``, ``v_hold``.
    Outputs: ``q_r``, ``V_r``, ``ref_state_next[4]``.
    """
    if omega_r_mode not in OMEGA_R_MODES:
        raise ValueError(f"omega_r_mode: expected one of {OMEGA_R_MODES}, got {omega_r_mode!r}")
    if reading not in ADMITTANCE_READINGS:
        raise ValueError(f"reading: expected one of {ADMITTANCE_READINGS}, got {reading!r}")
    if not isinstance(moving_slots, bool):
        raise TypeError(f"moving_slots: expected True or False, got {moving_slots!r}")
    n_slot = len(MOVING_SLOT_ROWS) if moving_slots else 2
    q_F, V_F, slot, force, ref_state = sym("q_F", 3), sym("V_F", 2), sym("slot", n_slot), sym("force", 2), sym("ref_state", 4)
    if moving_slots:
        def nominal_velocity():
            return moving_slot_module_velocity(V_F[0], V_F[1], q_F[2], slot[0], slot[1], slot[2], slot[3])
    else:
        def nominal_velocity():
            return desired_module_velocity(V_F[0], V_F[1], q_F[2], slot[0], slot[1])
    v_mod, adm_vec, dt, v_hold_sym = sym("V_module", 2), sym("admittance", AdmittanceParams.size()), sym("dt"), sym("v_hold")
    adm = unpack(adm_vec, AdmittanceParams)
    th_prev, v_a_prev, v_vec_prev = ref_state[0], ref_state[1], ref_state[2:4]
    F_ext, phi = force[0], force[1]
    if reading == "vector":
        v_vec = admittance_velocity(v_vec_prev, F_ext * ca.vertcat(ca.cos(phi), ca.sin(phi)), adm.M_a, adm.B_a, dt)
        v_a = _magnitude(ca.sumsqr(v_vec))

        def compensate(v):
            return v + v_vec
    else:
        if reading == "compensation":
            v_a = admittance_velocity(v_a_prev, F_ext, adm.M_a, adm.B_a, dt)
        else:
            nominal = nominal_velocity()
            v_along = ca.dot(v_mod - nominal, ca.vertcat(ca.cos(phi), ca.sin(phi)))
            v_a = admittance_velocity(v_a_prev, F_ext, adm.M_a, adm.B_a, dt, damped=v_along)
        v_vec = ca.SX.zeros(2, 1)

        def compensate(v):
            return compensated_module_velocity(v, v_a, phi)
    if moving_slots:
        p_r, v_r, th_r, omega_r = _reference_from_compensation(q_F, V_F, slot, compensate, th_prev, dt, v_hold_sym,
                                                               omega_r_mode, nominal_velocity())
        if omega_r_mode == "vrs":
            omega_r = moving_slot_heading_rate(V_F[0], V_F[1], *(slot[k] for k in range(len(MOVING_SLOT_ROWS))))
    else:
        p_r, v_r, th_r, omega_r = _reference_from_compensation(q_F, V_F, slot, compensate, th_prev, dt, v_hold_sym,
                                                               omega_r_mode)
    return ca.Function(
        "admitted_reference_moving" if moving_slots else "admitted_reference",
        [q_F, V_F, slot, force, ref_state, v_mod, adm_vec, dt, v_hold_sym],
        [ca.vertcat(p_r, th_r), ca.vertcat(v_r, omega_r), ca.vertcat(th_r, v_a, v_vec)],
        ["q_F", "V_F", "slot", "force", "ref_state", "V_module", "admittance", "dt", "v_hold"],
        ["q_r", "V_r", "ref_state_next"],
    )


def net_force_reading(net):
    """(F_ext, phi) of eq (9) from the net connector force ``net`` (2 x N, world frame): |net| and its direction, per column.

    Where ``net`` is exactly zero (links at rest) F_ext = 0 and phi = atan2(+-0, 1) = +-0, with
    finite derivatives: |.| and atan2 have none at zero, and the tuner differentiates the loop.
    """
    size2 = ca.sum1(net**2)
    # atan2(y, x) where loaded (x's sign of zero matters only with y = 0, i.e. unloaded)
    return _magnitude(size2), ca.atan2(net[1, :], ca.if_else(size2 > 0, net[0, :], 1))


#: Connectors one module's admittance step takes (a module of a planar grid has at most four neighbours).
ADMITTANCE_MAX_LINKS = 4


def admittance_step_function(max_links: int = ADMITTANCE_MAX_LINKS) -> ca.Function:
    """``admittance_step``: a module's sensing and eq (9) (reading ``"vector"``) over one control period.

    Inputs: ``v_a[2]`` (world-frame compensation velocity of the previous call, m/s),
    ``F_link[L]`` (N) and ``phi_link[L]`` (rad, in the module's body frame) measured on each of
    up to ``max_links`` connectors (unused entries: F = 0), ``th`` (module heading, rad),
    ``admittance[2]`` (M_a, B_a), ``dt``. Outputs: ``v_a_next[2]`` (add it to eq (8): eq (10))
    and ``force[2]``: the net F_ext (N) and its world-frame direction phi (rad), as the linked
    loop feeds them to ``admitted_reference``.
    """
    L = integer(max_links, where="max_links", minimum=1)
    v_a, F, phi_b, th = sym("v_a", 2), sym("F_link", L), sym("phi_link", L), sym("th")
    adm_vec, dt = sym("admittance", AdmittanceParams.size()), sym("dt")
    adm = unpack(adm_vec, AdmittanceParams)
    net = ca.vertcat(ca.dot(F, ca.cos(phi_b + th)), ca.dot(F, ca.sin(phi_b + th)))  # world frame sum
    F_ext, phi = net_force_reading(net)
    v_next = admittance_velocity(v_a, F_ext * ca.vertcat(ca.cos(phi), ca.sin(phi)), adm.M_a, adm.B_a, dt)
    return ca.Function("admittance_step", [v_a, F, phi_b, th, adm_vec, dt], [v_next, ca.vertcat(F_ext, phi)],
                       ["v_a", "F_link", "phi_link", "th", "admittance", "dt"], ["v_a_next", "force"])


def admittance_euler_pole(M_a, B_a, dt):
    """The pole of eq (9) stepped once per period ``dt``: v_a+ = (1 - dt B_a / M_a) v_a + dt F_ext / M_a.

    Stable iff 0 < dt B_a / M_a < 2; floats or CasADi expressions.
    """
    # eq (9), forward Euler
    return 1 - dt * B_a / M_a
