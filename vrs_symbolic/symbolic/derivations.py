"""Derivations of the error model, W1dot, sdot, tau_eq and L2dot, by the toolkit (the runtime part).

Every derived item is computed from the toolkit's symbolic equations (nothing here types a
control law or a closed form in): the error model eq (18) is the time derivative of the error
transform eq (17) along the kinematics eq (15) of the robot and of the reference, by the chain
rule (``casadi.jtimes``); W1dot is the gradient of eq (19) times that derived model under the
kinematic law eq (21); sdot is the chain-rule derivative of the sliding surface eq (22);
tau_eq solves "derived sdot = 0" with the dynamics eq (16) for the torque; L2dot is s^T sdot
with the controller's torque eq (27) applied to the nominal model.

The verifier and the control bridge evaluate these; the writer of ``derivations/`` (``vrs
derive``, :mod:`vrs_symbolic.derive`) checks them against the closed forms and prints them.
"""

from __future__ import annotations

import functools
from typing import Callable

import casadi as ca

from vrs_symbolic.param_blocks import ModelParams, ModuleGains, RobustGains
from vrs_symbolic.symbolic._util import sat, unpack
from vrs_symbolic.symbolic.backstepping import (
    W1_dot_closed_form,
    error_transform,
    kinematic_law,
    lyapunov_W1,
    pose_error,
)
from vrs_symbolic.symbolic.module import kinematics, track_soil_resistance, velocity_dynamics
from vrs_symbolic.symbolic.smc import (
    asmc_torque,
    channel_switching_torque,
    equivalent_torque,
    estimated_resistance_torque,
    lyapunov_L2,
    reference_lyapunov_rate,
    reference_lyapunov_rates,
    resistance_adaptation_rate,
    resistance_regressor,
    robust_lyapunov,
    robust_lyapunov_rate,
    sliding_surface,
    sliding_surface_rate,
    surface_rate_factor,
    switching_torque,
)

__all__ = [
    "KinematicLaw",
    "law_key",
    "named_symbols",
    "derived_error_model",
    "error_model_function",
    "error_model_general_function",
    "error_model_parts",
    "error_model_in_e_function",
    "derived_w1_dot",
    "w1_dot_function",
    "derived_sliding_surface_rate",
    "derived_equivalent_torque",
    "derived_l2_dot",
    "derived_robust_l_dot",
]


#: kinematic law hook: ``law(e[3], V_r[2], K_x, K_y, K_th) -> V_c[2]`` (CasADi expressions)
KinematicLaw = Callable[..., ca.SX]



# --------------------------------------------------------------------------------------------
# symbols
# --------------------------------------------------------------------------------------------


def named_symbols(*names: str) -> ca.SX:
    """Column of scalar SX symbols with the given names (for readable printed expressions)."""
    return ca.vertcat(*[ca.SX.sym(n) for n in names])


def _gain_symbols() -> ca.SX:
    return named_symbols(*ModuleGains.layout())


def _model_symbols() -> ca.SX:
    return named_symbols(*ModelParams.layout())


# --------------------------------------------------------------------------------------------
# eq (18) from eq (17) and eq (15)
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def error_model_parts():
    q = named_symbols("x", "y", "th")
    q_r = named_symbols("x_r", "y_r", "th_r")
    e = named_symbols("e_x", "e_y", "e_th")
    V = named_symbols("v", "omega")
    V_r = named_symbols("v_r", "omega_r")
    # eq (17) without the angle wrap (the wrap has derivative 1 almost everywhere)
    error = pose_error(q, q_r, wrap=False)
    # chain rule: d/dt e(q, q_r) = de/dq qdot + de/dq_r q_rdot, qdot and q_rdot from eq (15)
    state = ca.vertcat(q, q_r)
    state_rate = ca.vertcat(kinematics(q, V), kinematics(q_r, V_r))
    e_dot_of_poses = ca.jtimes(error, state, state_rate)
    # express in the error coordinates: q_r = q + T_e(th)^-1 e (inverse of eq (17))
    q_r_of_e = q + ca.solve(error_transform(q[2]), e)
    e_dot_general = ca.substitute(e_dot_of_poses, q_r, q_r_of_e)
    # the result does not depend on the robot pose (checked numerically); evaluate at q = 0
    e_dot = ca.substitute(e_dot_general, q, ca.DM.zeros(3))
    return dict(q=q, q_r=q_r, e=e, V=V, V_r=V_r, e_dot_of_poses=e_dot_of_poses,
                e_dot_general=e_dot_general, e_dot=e_dot)


def derived_error_model(e, V, V_r):
    """Error model eq (18) as derived by the toolkit, evaluated at the given expressions.

    Derivation: eq (17) e = T_e(th)(q_r - q) is differentiated along eq (15) for the robot
    (V = (v, omega)) and the reference (V_r = (v_r, omega_r)) with ``casadi.jtimes``; the
    reference pose is then eliminated with q_r = q + T_e(th)^-1 e, and the (pose-independent)
    result is taken at q = 0.

    Parameters
    ----------
    e, V, V_r : casadi SX/MX/DM or array-like
        Error (3), robot velocity (2), reference velocity (2).

    Returns
    -------
    casadi expression (3,)
        edot.
    """
    return error_model_function()(e, V, V_r)


@functools.lru_cache(maxsize=None)
def error_model_function() -> ca.Function:
    """``error_model_derived(e[3], V[2], V_r[2]) -> e_dot[3]``: eq (18) derived from (17), (15)."""
    p = error_model_parts()
    return ca.Function("error_model_derived", [p["e"], p["V"], p["V_r"]], [p["e_dot"]],
                       ["e", "V", "V_r"], ["e_dot"])


@functools.lru_cache(maxsize=None)
def error_model_general_function() -> ca.Function:
    """``error_model_of_poses(q[3], q_r[3], V[2], V_r[2]) -> e_dot[3]`` before eliminating q_r.

    The raw chain-rule result of the derivation (used to check eq (18) at arbitrary poses and
    the pose independence of the reduced model).
    """
    p = error_model_parts()
    return ca.Function("error_model_of_poses", [p["q"], p["q_r"], p["V"], p["V_r"]], [p["e_dot_of_poses"]],
                       ["q", "q_r", "V", "V_r"], ["e_dot"])


@functools.lru_cache(maxsize=None)
def error_model_in_e_function() -> ca.Function:
    p = error_model_parts()
    return ca.Function("error_model_in_e", [p["q"], p["e"], p["V"], p["V_r"]], [p["e_dot_general"]],
                       ["q", "e", "V", "V_r"], ["e_dot"])


# --------------------------------------------------------------------------------------------
# W1dot under a kinematic law
# --------------------------------------------------------------------------------------------


def derived_w1_dot(e, V_r, K_x, K_y, K_th, law: KinematicLaw | None = None):
    """W1dot = grad(W1) . edot with V = V_c from the kinematic law (eq (21) by default).

    ``W1`` is eq (19); ``edot`` the *derived* error model; ``law`` a hook
    ``law(e, V_r, K_x, K_y, K_th) -> V_c`` (default :func:`~vrs_symbolic.symbolic.backstepping.kinematic_law`).
    Works on symbols (``e`` must then be a symbol, for the gradient) and returns an expression.
    """
    law = kinematic_law if law is None else law
    V_c = law(e, V_r, K_x, K_y, K_th)  # eq (21)
    W1 = lyapunov_W1(e, K_y)  # eq (19)
    return ca.dot(ca.gradient(W1, e), derived_error_model(e, V_c, V_r))


def law_key(law):
    return None if law is None or law is kinematic_law else law


@functools.lru_cache(maxsize=32)
def _w1_dot_function_cached(law) -> ca.Function:
    e = named_symbols("e_x", "e_y", "e_th")
    V_r = named_symbols("v_r", "omega_r")
    k = named_symbols("K_x", "K_y", "K_th")
    w1_dot = derived_w1_dot(e, V_r, k[0], k[1], k[2], law)
    closed = W1_dot_closed_form(e, V_r, k[0], k[1], k[2])  # eq (20)
    return ca.Function("w1_dot", [e, V_r, k], [w1_dot, closed], ["e", "V_r", "gains"], ["w1_dot", "w1_dot_eq20"])


def w1_dot_function(law: KinematicLaw | None = None) -> ca.Function:
    """``w1_dot(e[3], V_r[2], gains[3]) -> (w1_dot, w1_dot_eq20)``.

    ``w1_dot`` is derived (grad eq (19) . derived eq (18) under ``law``); ``w1_dot_eq20`` is the
    paper's closed form eq (20) (valid for eq (21) only). ``gains = (K_x, K_y, K_th)``.
    Cached per law object.
    """
    return _w1_dot_function_cached(law_key(law))


# --------------------------------------------------------------------------------------------
# sliding mode: sdot eq (23), tau_eq eq (25), L2dot
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _smc_parts():
    e_c = named_symbols("e_v", "e_omega")
    e_c_dot = named_symbols("edot_v", "edot_omega")
    z = named_symbols("z_v", "z_omega")
    V = named_symbols("v", "omega")
    V_c = named_symbols("v_c", "omega_c")
    Vdot_c = named_symbols("vdot_c", "omegadot_c")
    tau = named_symbols("tau_left", "tau_right")
    gv, mv = _gain_symbols(), _model_symbols()
    g, mp = unpack(gv, ModuleGains), unpack(mv, ModelParams)
    # eq (22) and its time derivative by the chain rule, zdot = e_c (z = integral of e_c)
    s = sliding_surface(e_c, z, g.k_s0, g.k_s1)
    s_dot = ca.jtimes(s, ca.vertcat(e_c, z), ca.vertcat(e_c_dot, e_c))
    s_dot_eq23 = sliding_surface_rate(e_c, e_c_dot, z, g.k_s0, g.k_s1)
    return dict(e_c=e_c, e_c_dot=e_c_dot, z=z, V=V, V_c=V_c, Vdot_c=Vdot_c, tau=tau, gv=gv, mv=mv, g=g, mp=mp,
                s=s, s_dot=s_dot, s_dot_eq23=s_dot_eq23)


def derived_sliding_surface_rate():
    """(inputs, sdot_derived, sdot_eq23): chain-rule derivative of eq (22) vs eq (23).

    Inputs are ``[e_c, e_c_dot, z, module_gains]`` (symbols).
    """
    p = _smc_parts()
    return [p["e_c"], p["e_c_dot"], p["z"], p["gv"]], p["s_dot"], p["s_dot_eq23"]


def _s_dot_with_torque(p, tau, e_c, V, mismatch=None):
    """Derived sdot with the torque ``tau`` applied to the nominal model eq (16)."""
    Vdot = velocity_dynamics(V, tau, p["mp"])  # eq (16)
    if mismatch is not None:
        Vdot = Vdot + mismatch
    e_c_dot = Vdot - p["Vdot_c"]
    return ca.substitute(p["s_dot"], ca.vertcat(p["e_c"], p["e_c_dot"]), ca.vertcat(e_c, e_c_dot))


def derived_equivalent_torque(return_steps: bool = False):
    """(inputs, tau_eq_derived, tau_eq_eq25[, steps]).

    Derived: sdot (chain rule of eq (22)) with Vdot from the nominal dynamics eq (16) is affine
    in tau; tau_eq solves sdot = 0 (``casadi.jacobian`` then ``casadi.solve``). Checked against
    :func:`~vrs_symbolic.symbolic.smc.equivalent_torque` (eq (25), resolution "exact").
    Inputs ``[V, V_c, Vdot_c, z, module_gains, model]``. With ``return_steps`` also
    ``{"J": d sdot / d tau, "c": sdot at tau = 0, "s_dot_tau": sdot(tau), "tau": tau symbols}``.
    """
    p = _smc_parts()
    e_c = p["V"] - p["V_c"]
    s_dot_tau = _s_dot_with_torque(p, p["tau"], e_c, p["V"])
    jac = ca.jacobian(s_dot_tau, p["tau"])
    offset = ca.substitute(s_dot_tau, p["tau"], ca.DM.zeros(2))
    tau_eq_derived = -ca.solve(jac, offset)  # sdot(tau) = jac tau + offset = 0
    tau_eq_eq25 = equivalent_torque(e_c, p["z"], p["Vdot_c"], p["V"], p["mp"], p["g"].k_s0, p["g"].k_s1,
                                    resolution="exact")  # eq (25)
    ins = [p["V"], p["V_c"], p["Vdot_c"], p["z"], p["gv"], p["mv"]]
    if return_steps:
        return ins, tau_eq_derived, tau_eq_eq25, dict(J=jac, c=offset, s_dot_tau=s_dot_tau, tau=p["tau"])
    return ins, tau_eq_derived, tau_eq_eq25


def derived_l2_dot(mapping: str = "model", with_mismatch: bool = False):
    """(inputs, L2dot_derived, L2dot_closed_form, extras) on the nominal model.

    L2 = s^T s / 2 (eq (30)); L2dot = grad(L2) . sdot, sdot the chain-rule derivative of
    eq (22) with the controller's torque tau = tau_eq + tau_sw (eqs (25)-(27), switching
    ``mapping``) applied to the nominal dynamics eq (16). Closed form (mapping "model"):
    L2dot = -gamma sum_i D_i s_i sat(s_i, eps_i), D = 1 + k_s1 sgn(e_c) z.

    With ``with_mismatch`` an additive acceleration mismatch ``d[2]`` (plant minus nominal
    acceleration) is the last input. ``extras`` holds ``s``, ``s_dot``, ``D``, ``tau``.
    """
    p = _smc_parts()
    g, mp = p["g"], p["mp"]
    e_c = p["V"] - p["V_c"]
    s = sliding_surface(e_c, p["z"], g.k_s0, g.k_s1)  # eq (22)
    tau_eq = equivalent_torque(e_c, p["z"], p["Vdot_c"], p["V"], mp, g.k_s0, g.k_s1, resolution="exact")  # (25)
    eps = ca.vertcat(g.eps_v, g.eps_w)
    tau_sw = switching_torque(s, g.gamma, eps, mp, mapping)  # eq (26)
    tau = asmc_torque(tau_eq, tau_sw)  # eq (27)
    d = named_symbols("d_v", "d_omega") if with_mismatch else None
    s_dot = _s_dot_with_torque(p, tau, e_c, p["V"], d)
    s_sym = named_symbols("s_v", "s_omega")
    grad_L2 = ca.substitute(ca.gradient(lyapunov_L2(s_sym), s_sym), s_sym, s)  # eq (30): grad = s
    L2_dot = ca.dot(grad_L2, s_dot)
    D = surface_rate_factor(e_c, p["z"], g.k_s1)
    closed = -g.gamma * ca.dot(D * s, sat(s, eps))
    ins = [p["V"], p["V_c"], p["Vdot_c"], p["z"], p["gv"], p["mv"]] + ([d] if with_mismatch else [])
    return ins, L2_dot, closed, dict(s=s, s_dot=s_dot, D=D, tau=tau)


def derived_robust_l_dot(reference: bool = False, per_channel: bool = False):
    """(inputs, Ldot_derived, Ldot_closed_form) of the resistance adaptation (``[robust]``).

    ``reference``: the ``reference_regressor`` option (tau_eq's resistance theta_hat fbar(V_c) in
    place of fbar(V), regressor at V_c); closed form ``smc.reference_lyapunov_rate``.
    ``per_channel``: the two Ldot_i of L = L_v + L_omega, L_i = s_i^2 / 2 + theta~_i^2 / (2 Gamma_i)
    (2-vectors; the channels decouple on the model: Mbar is diagonal and tau_eq cancels Cbar V).

    The plant is the nominal model eq (16) with its resistance theta * fbar (theta[2] the true
    factors); the controller applies tau = tau_eq (eq (25)) + Bbar^-1 (theta_hat - 1) fbar +
    the per-channel switching term (eq (26)), and theta_hat moves at
    ``smc.resistance_adaptation_rate``. L = s^T s / 2 + theta~^T Gamma^-1 theta~ / 2,
    Ldot = grad_s L . sdot + grad_theta_hat L . theta_hat_dot (``casadi.gradient``). Closed form:
    ``smc.robust_lyapunov_rate`` = -sum_i gamma_i D_i s_i sat(s_i, eps_i).
    Inputs ``[V, V_c, Vdot_c, z, module_gains, model, robust_gains, theta_hat, theta]``.
    """
    p = _smc_parts()
    g, mp = p["g"], p["mp"]
    rv = named_symbols(*(f"robust_{n}" for n in RobustGains.layout()))
    rg = unpack(rv, RobustGains)
    theta_hat, theta = named_symbols("theta_hat_roll", "theta_hat_turn"), named_symbols("theta_roll", "theta_turn")
    e_c = p["V"] - p["V_c"]
    s = sliding_surface(e_c, p["z"], g.k_s0, g.k_s1)  # eq (22)
    gamma, eps = ca.vertcat(rg.gamma_v, rg.gamma_w), ca.vertcat(rg.eps_v, rg.eps_w)
    if reference:  # tau_eq with theta_hat fbar(V_c) in place of fbar(V)
        tau_eq = equivalent_torque(e_c, p["z"], p["Vdot_c"], p["V"], mp, g.k_s0, g.k_s1, resolution="exact",
                                   resistance=theta_hat * track_soil_resistance(p["V_c"], mp))
    else:
        tau_eq = (equivalent_torque(e_c, p["z"], p["Vdot_c"], p["V"], mp, g.k_s0, g.k_s1, resolution="exact")
                  + estimated_resistance_torque(theta_hat, p["V"], mp))
    tau = asmc_torque(tau_eq, channel_switching_torque(s, gamma, eps, mp, "model"))
    # the plant's resistance is theta * fbar: an acceleration -(theta - 1) Mbar^-1 fbar beyond the nominal
    mismatch = -(theta - 1) * resistance_regressor(p["V"], mp)
    s_dot = _s_dot_with_torque(p, tau, e_c, p["V"], mismatch)
    D = surface_rate_factor(e_c, p["z"], g.k_s1)
    rate = ca.vertcat(rg.rate_roll, rg.rate_turn)
    theta_dot = resistance_adaptation_rate(s, D, p["V_c"] if reference else p["V"], mp, rate)
    s_sym = named_symbols("s_v", "s_omega")
    L = robust_lyapunov(s_sym, theta_hat - theta, rate)
    grad_s = ca.substitute(ca.gradient(L, s_sym), s_sym, s)
    grad_th = ca.substitute(ca.gradient(L, theta_hat), s_sym, s)
    L_dot = grad_s * s_dot + grad_th * theta_dot  # per channel: L is a sum of one term per channel
    closed = (reference_lyapunov_rates(s, D, gamma, eps, theta, p["V"], p["V_c"], mp) if reference
              else -gamma * D * s * sat(s, eps))
    if not per_channel:
        L_dot = ca.dot(grad_s, s_dot) + ca.dot(grad_th, theta_dot)
        closed = (reference_lyapunov_rate(s, D, gamma, eps, theta, p["V"], p["V_c"], mp) if reference
                  else robust_lyapunov_rate(s, D, gamma, eps))
    ins = [p["V"], p["V_c"], p["Vdot_c"], p["z"], p["gv"], p["mv"], rv, theta_hat, theta]
    return ins, L_dot, closed
