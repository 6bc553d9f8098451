"""Derivations of the error model, W1dot, sdot, tau_eq, L2dot, link energy and eq (9) pole, by the toolkit.

Every derived item is computed from the toolkit's symbolic equations (nothing here types a
control law or a closed form in): the error model eq (18) is the time derivative of the error
transform eq (17) along the kinematics eq (15) of the robot and of the reference, by the chain
rule (``casadi.jtimes``); W1dot is the gradient of eq (19) times that derived model under the
kinematic law eq (21); sdot is the chain-rule derivative of the sliding surface eq (22);
tau_eq solves "derived sdot = 0" with the dynamics eq (16) for the torque; L2dot is s^T sdot
with the controller's torque eq (27) applied to the nominal model; the link energy rate is the
gradient of the linked modules' energy times the linked plant ODE (no torques, no ground
resistance), checked against the damper power (passivity); the admittance pole is the
derivative of one explicit-Euler step of eq (9) with respect to v_a.

Each item is checked against the closed form it should equal (docs/readings.rst; the closed forms
live in :mod:`vrs_symbolic.symbolic`) over random samples with a fixed seed, and written to
``derivations/`` as markdown (LaTeX and a plain infix form). :func:`write_derivations`
(``vrs derive``) regenerates the folder; a test fails if the committed files differ from a
fresh run.

Public API
----------
- :func:`derived_error_model` / :func:`error_model_function`: eq (18) derived from eq (17).
- :func:`derived_w1_dot` / :func:`w1_dot_function`: W1dot under a kinematic law (eq (21) by
  default; the ``law`` hook lets the verifier check any other law).
- :func:`derived_sliding_surface_rate`, :func:`derived_equivalent_torque`, :func:`derived_l2_dot`.
- items 06 (link passivity) and 07 (eq (9) pole) exist only as derivation items.
- :func:`derivation_items`, :func:`render_item`, :func:`write_derivations`.
- :func:`to_latex`, :func:`to_infix`: printers of CasADi SX expressions.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.params import REPO_ROOT, ModelParams, ModuleGains, RobustGains, atomic_write_text
from vrs_symbolic.symbolic._util import sat, unpack
from vrs_symbolic.symbolic.backstepping import (
    W1_dot_closed_form,
    error_model_closed_form,
    error_transform,
    kinematic_law,
    lyapunov_W1,
    pose_error,
)
from vrs_symbolic.symbolic.module import kinematics, velocity_dynamics
from vrs_symbolic.symbolic.smc import (
    asmc_torque,
    channel_switching_torque,
    estimated_resistance_torque,
    resistance_adaptation_rate,
    resistance_regressor,
    robust_lyapunov,
    robust_lyapunov_rate,
    equivalent_torque,
    lyapunov_L2,
    sliding_surface,
    sliding_surface_rate,
    surface_rate_factor,
    switching_torque,
)

__all__ = [
    "KinematicLaw",
    "named_symbols",
    "derived_error_model",
    "error_model_function",
    "error_model_general_function",
    "derived_w1_dot",
    "w1_dot_function",
    "derived_sliding_surface_rate",
    "derived_equivalent_torque",
    "derived_l2_dot",
    "derived_robust_l_dot",
    "DerivationItem",
    "derivation_items",
    "render_item",
    "render_index",
    "write_derivations",
    "to_latex",
    "to_infix",
    "DEFAULT_SEED",
    "DEFAULT_SAMPLES",
    "deviation_bound",
]

#: kinematic law hook: ``law(e[3], V_r[2], K_x, K_y, K_th) -> V_c[2]`` (CasADi expressions)
KinematicLaw = Callable[..., ca.SX]

DEFAULT_SEED = 20241212  # fixed seed: the derivation documents are deterministic
DEFAULT_SAMPLES = 20000  # random samples per item for the closed-form deviation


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
def _error_model_parts():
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
    p = _error_model_parts()
    return ca.Function("error_model_derived", [p["e"], p["V"], p["V_r"]], [p["e_dot"]],
                       ["e", "V", "V_r"], ["e_dot"])


@functools.lru_cache(maxsize=None)
def error_model_general_function() -> ca.Function:
    """``error_model_of_poses(q[3], q_r[3], V[2], V_r[2]) -> e_dot[3]`` before eliminating q_r.

    The raw chain-rule result of the derivation (used to check eq (18) at arbitrary poses and
    the pose independence of the reduced model).
    """
    p = _error_model_parts()
    return ca.Function("error_model_of_poses", [p["q"], p["q_r"], p["V"], p["V_r"]], [p["e_dot_of_poses"]],
                       ["q", "q_r", "V", "V_r"], ["e_dot"])


@functools.lru_cache(maxsize=None)
def _error_model_in_e_function() -> ca.Function:
    p = _error_model_parts()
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


def _law_key(law):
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
    return _w1_dot_function_cached(_law_key(law))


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


def derived_robust_l_dot():
    """(inputs, Ldot_derived, Ldot_closed_form) of the resistance adaptation (``[robust]``).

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
    tau = asmc_torque(equivalent_torque(e_c, p["z"], p["Vdot_c"], p["V"], mp, g.k_s0, g.k_s1, resolution="exact")
                      + estimated_resistance_torque(theta_hat, p["V"], mp),
                      channel_switching_torque(s, gamma, eps, mp, "model"))
    # the plant's resistance is theta * fbar: an acceleration -(theta - 1) Mbar^-1 fbar beyond the nominal
    mismatch = -(theta - 1) * resistance_regressor(p["V"], mp)
    s_dot = _s_dot_with_torque(p, tau, e_c, p["V"], mismatch)
    D = surface_rate_factor(e_c, p["z"], g.k_s1)
    rate = ca.vertcat(rg.rate_roll, rg.rate_turn)
    theta_dot = resistance_adaptation_rate(s, D, p["V"], mp, rate)
    s_sym = named_symbols("s_v", "s_omega")
    L = robust_lyapunov(s_sym, theta_hat - theta, rate)
    grad_s = ca.substitute(ca.gradient(L, s_sym), s_sym, s)
    grad_th = ca.substitute(ca.gradient(L, theta_hat), s_sym, s)
    L_dot = ca.dot(grad_s, s_dot) + ca.dot(grad_th, theta_dot)
    closed = robust_lyapunov_rate(s, D, gamma, eps)
    ins = [p["V"], p["V_c"], p["Vdot_c"], p["z"], p["gv"], p["mv"], rv, theta_hat, theta]
    return ins, L_dot, closed


# --------------------------------------------------------------------------------------------
# printers
# --------------------------------------------------------------------------------------------

_GREEK = {"omega": r"\omega", "th": r"\theta", "theta": r"\theta", "gamma": r"\gamma", "eps": r"\varepsilon",
          "mu": r"\mu", "tau": r"\tau", "kappa": r"\kappa"}
_PREC_ADD, _PREC_MUL, _PREC_NEG, _PREC_POW, _PREC_ATOM = 1, 2, 3, 4, 5
_LATEX_SHORT = ("\\sin ", "\\cos ", "\\tan ", "\\tanh ")  # functions printed without parentheses


def _latex_base(word: str) -> str:
    if word.endswith("dot") and len(word) > 3:
        return r"\dot{" + _latex_base(word[:-3]) + "}"
    if word in _GREEK:
        return _GREEK[word]
    if len(word) == 1:
        return word
    return r"\mathrm{" + word + "}"


def _latex_symbol(name: str) -> str:
    parts = name.split("_")
    base = _latex_base(parts[0])
    if len(parts) == 1:
        return base
    subs = ",".join(_GREEK.get(s, s if len(s) <= 2 else r"\mathrm{" + s + "}") for s in parts[1:])
    return f"{base}_{{{subs}}}"


def _const_text(value: float) -> str:
    if math.isfinite(value) and value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(float(value))


class _Printer:
    """Tree printer of scalar SX expressions (infix or LaTeX), with operator precedence."""

    def __init__(self, latex: bool):
        self.latex = latex

    def __call__(self, x) -> str:
        return self.expr(x)[0]

    def paren(self, text: str) -> str:
        return rf"\left({text}\right)" if self.latex else f"({text})"

    def wrap(self, item, min_prec: int) -> str:
        text, prec = item
        return self.paren(text) if prec < min_prec else text

    def func(self, name: str, *args) -> tuple[str, int]:
        inner = ", ".join(a[0] for a in args)
        if self.latex:
            op = {"sin": r"\sin", "cos": r"\cos", "tan": r"\tan", "tanh": r"\tanh", "exp": r"\exp",
                  "log": r"\log", "min": r"\min", "max": r"\max", "atan": r"\arctan"}.get(name, rf"\operatorname{{{name}}}")
            if len(args) == 1 and args[0][1] >= _PREC_ATOM and name in ("sin", "cos", "tan", "tanh"):
                return f"{op} {args[0][0]}", _PREC_POW
            return f"{op}{self.paren(inner)}", _PREC_ATOM
        return f"{name}({inner})", _PREC_ATOM

    def expr(self, x) -> tuple[str, int]:
        if x.is_symbolic():
            return (_latex_symbol(x.name()) if self.latex else x.name()), _PREC_ATOM
        if x.is_constant():
            value = float(x)
            text = _const_text(value)
            return (text, _PREC_NEG) if value < 0 else (text, _PREC_ATOM)
        op = x.op()
        args = [self.expr(x.dep(i)) for i in range(x.n_dep())]
        lat = self.latex
        if op == ca.OP_ADD:
            a, b = args
            if x.dep(1).op() == ca.OP_NEG and not x.dep(1).is_symbolic() and not x.dep(1).is_constant():
                inner = self.expr(x.dep(1).dep(0))
                return f"{a[0]} - {self.wrap(inner, _PREC_MUL)}", _PREC_ADD
            return f"{a[0]} + {self.wrap(b, _PREC_MUL if b[1] == _PREC_NEG else _PREC_ADD)}", _PREC_ADD
        if op == ca.OP_SUB:
            a, b = args
            return f"{a[0]} - {self.wrap(b, _PREC_MUL)}", _PREC_ADD
        if op == ca.OP_MUL:
            a, b = args
            sep = r" \, " if lat else "*"
            left_min = _PREC_NEG if a[1] == _PREC_NEG else (_PREC_ATOM if a[1] == _PREC_POW and lat and
                                                             a[0].startswith(_LATEX_SHORT) else _PREC_MUL)
            return f"{self.wrap(a, left_min)}{sep}{self.wrap(b, _PREC_POW)}", _PREC_MUL
        if op == ca.OP_TWICE:
            sep = r" \, " if lat else "*"
            return f"2{sep}{self.wrap(args[0], _PREC_POW)}", _PREC_MUL
        if op in (ca.OP_DIV, ca.OP_INV):
            a, b = (("1", _PREC_ATOM), args[0]) if op == ca.OP_INV else args
            if lat:
                return rf"\frac{{{a[0]}}}{{{b[0]}}}", _PREC_ATOM
            return f"{self.wrap(a, _PREC_MUL)}/{self.wrap(b, _PREC_POW)}", _PREC_MUL
        if op == ca.OP_NEG:
            return f"-{self.wrap(args[0], _PREC_MUL)}", _PREC_NEG
        if op == ca.OP_SQ:
            base = self.wrap(args[0], _PREC_ATOM)
            return (f"{{{base}}}^{{2}}" if lat else f"{base}^2"), _PREC_POW
        if op in (ca.OP_POW, ca.OP_CONSTPOW):
            base, expo = self.wrap(args[0], _PREC_ATOM), args[1][0]
            return (f"{{{base}}}^{{{expo}}}" if lat else f"{base}^{self.wrap(args[1], _PREC_ATOM)}"), _PREC_POW
        if op == ca.OP_SQRT:
            return (rf"\sqrt{{{args[0][0]}}}", _PREC_ATOM) if lat else self.func("sqrt", *args)
        if op == ca.OP_FABS:
            return (rf"\left|{args[0][0]}\right|" if lat else f"|{args[0][0]}|"), _PREC_ATOM
        names = {ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_TANH: "tanh", ca.OP_EXP: "exp",
                 ca.OP_LOG: "log", ca.OP_SIGN: "sgn", ca.OP_FMIN: "min", ca.OP_FMAX: "max", ca.OP_ATAN2: "atan2",
                 ca.OP_ATAN: "atan", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh"}
        if op in names:
            return self.func(names[op], *args)
        cmp = {ca.OP_LT: "<", ca.OP_LE: r"\le" if lat else "<=", ca.OP_EQ: "==", ca.OP_NE: r"\ne" if lat else "!="}
        if op in cmp:
            return f"{self.wrap(args[0], _PREC_MUL)} {cmp[op]} {self.wrap(args[1], _PREC_MUL)}", 0
        if op == ca.OP_IF_ELSE_ZERO:
            return (rf"\left[{args[0][0]}\right] {self.wrap(args[1], _PREC_POW)}" if lat
                    else f"if_else_zero({args[0][0]}, {args[1][0]})"), _PREC_MUL
        if op == ca.OP_NOT:
            return (rf"\lnot {self.wrap(args[0], _PREC_ATOM)}" if lat else f"!{self.wrap(args[0], _PREC_ATOM)}"), _PREC_ATOM
        raise ValueError(f"printer: unsupported CasADi operation {op} in {x}")


def _components(expr) -> list:
    expr = ca.SX(expr)
    return [expr[i] for i in range(expr.numel())]


def to_infix(expr) -> list[str]:
    """Plain infix text of each component of an SX expression (``*``, ``/``, ``^``, ``|.|``)."""
    printer = _Printer(latex=False)
    return [printer(c) for c in _components(expr)]


def to_latex(expr) -> list[str]:
    """LaTeX of each component of an SX expression."""
    printer = _Printer(latex=True)
    return [printer(c) for c in _components(expr)]


# --------------------------------------------------------------------------------------------
# items
# --------------------------------------------------------------------------------------------


@dataclass
class DerivationItem:
    """One derived quantity, the closed form it is checked against and the sampled deviation."""

    key: str
    title: str
    equations: str
    method: list[str]
    labels: list[str]
    derived: ca.SX
    closed_form: ca.SX
    closed_form_source: str
    max_abs_dev: float
    max_rel_dev: float
    n_samples: int
    sampling: list[str]
    notes: list[str] = field(default_factory=list)
    extra_checks: list[tuple[str, float]] = field(default_factory=list)
    #: largest abs(closed form) over the samples: the scale the deviation is read against (nan if not recorded)
    closed_form_max_abs: float = math.nan
    #: intermediate derived quantities shown before the result: (heading, labels, expression)
    derived_steps: list[tuple[str, list[str], ca.SX]] = field(default_factory=list)

    @property
    def filename(self) -> str:
        return f"{self.key}.md"


def _uniform(rng, low, high, n):
    return rng.uniform(low, high, size=n)


def _evaluate_columns(fun: ca.Function, columns: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Evaluate ``fun`` on columns (each input an (n_i, N) array) with one mapped call."""
    n = columns[0].shape[1]
    mapped = fun.map(n)
    outs = mapped(*[ca.DM(np.asfortranarray(c)) for c in columns])
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    return [np.array(o) for o in outs]


def _deviation(derived_vals: np.ndarray, closed_vals: np.ndarray) -> tuple[float, float]:
    diff = np.abs(derived_vals - closed_vals)
    return float(diff.max()), float((diff / (1.0 + np.abs(closed_vals))).max())


def _sample_gains(rng, n):
    g = ModuleGains()
    cols = {
        "K_x": _uniform(rng, 0.05, 5.0, n), "K_y": _uniform(rng, 0.05, 10.0, n), "K_th": _uniform(rng, 0.05, 5.0, n),
        "k_s0": _uniform(rng, 0.0, 2.0, n), "k_s1": _uniform(rng, 0.0, 0.1, n), "gamma": _uniform(rng, 0.1, 5.0, n),
        "eps_v": _uniform(rng, 0.02, 1.0, n), "eps_w": _uniform(rng, 0.02, 1.0, n),
    }
    return np.vstack([cols[name] for name in g.layout()])


def _sample_model(rng, n):
    nominal = ModelParams().to_vector()[:, None]
    return nominal * rng.uniform(0.5, 1.5, size=(nominal.shape[0], n))


def _item_error_model(rng, n) -> DerivationItem:
    parts = _error_model_parts()
    general = error_model_general_function()
    q = np.vstack([_uniform(rng, -20, 20, n), _uniform(rng, -20, 20, n), _uniform(rng, -math.pi, math.pi, n)])
    q_r = np.vstack([_uniform(rng, -20, 20, n), _uniform(rng, -20, 20, n), _uniform(rng, -3 * math.pi, 3 * math.pi, n)])
    V = np.vstack([_uniform(rng, -2, 8, n), _uniform(rng, -3, 3, n)])
    V_r = np.vstack([_uniform(rng, -2, 8, n), _uniform(rng, -3, 3, n)])
    e_s, q_s, qr_s, V_s, Vr_s = (ca.SX.sym("e", 3), ca.SX.sym("q", 3), ca.SX.sym("qr", 3), ca.SX.sym("V", 2),
                                ca.SX.sym("Vr", 2))
    compare = ca.Function("cmp", [q_s, qr_s, V_s, Vr_s], [
        general(q_s, qr_s, V_s, Vr_s),
        error_model_closed_form(pose_error(q_s, qr_s), V_s, Vr_s),  # eq (18) at e = eq (17)
        error_model_function()(pose_error(q_s, qr_s), V_s, Vr_s),
    ])
    derived_vals, closed_vals, reduced_vals = _evaluate_columns(compare, [q, q_r, V, V_r])
    dev_abs, dev_rel = _deviation(derived_vals, closed_vals)
    invariance = ca.Function("inv", [q_s, e_s, V_s, Vr_s], [_error_model_in_e_function()(q_s, e_s, V_s, Vr_s)
                                                             - error_model_function()(e_s, V_s, Vr_s)])
    e = np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n), _uniform(rng, -math.pi, math.pi, n)])
    (inv_vals,) = _evaluate_columns(invariance, [q, e, V, V_r])
    red_abs, _ = _deviation(reduced_vals, closed_vals)
    return DerivationItem(
        key="01_error_model",
        title="Error model eq (18), derived from eq (17) and the kinematics eq (15)",
        equations="(15), (17) -> (18)",
        method=[
            "e = T_e(th) (q_r - q) (eq (17), angle wrap omitted: its derivative is 1 almost everywhere).",
            "edot = de/dq qdot + de/dq_r q_rdot with qdot = S(th) V and q_rdot = S(th_r) V_r (eq (15) for the "
            "robot and for the reference), computed by the chain rule with `casadi.jtimes`.",
            "q_r eliminated with q_r = q + T_e(th)^-1 e (`casadi.solve`); the result is independent of the robot "
            "pose q (checked below), so it is shown at q = 0.",
        ],
        labels=["\\dot e_x", "\\dot e_y", "\\dot e_\\theta"],
        derived=parts["e_dot"],
        closed_form=error_model_closed_form(parts["e"], parts["V"], parts["V_r"]),
        closed_form_source="docs/readings.rst eq (18); `backstepping.error_model_closed_form`",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["robot and reference poses x, y in [-20, 20] m, th in [-pi, pi], th_r in [-3 pi, 3 pi]",
                  "v, v_r in [-2, 8] m/s, omega, omega_r in [-3, 3] rad/s",
                  "deviation: chain-rule result at the sampled poses vs eq (18) at e = eq (17) (wrapped)"],
        extra_checks=[("pose independence: max abs(edot(q, e) - edot(0, e)) over random q, e", _deviation(inv_vals, 0 * inv_vals)[0]),
                      ("reduced (q = 0) model vs eq (18), same samples", red_abs)],
    )


def _item_w1_dot(rng, n) -> DerivationItem:
    f = w1_dot_function()
    e_s, Vr_s, k_s = named_symbols("e_x", "e_y", "e_th"), named_symbols("v_r", "omega_r"), named_symbols("K_x", "K_y", "K_th")
    derived = derived_w1_dot(e_s, Vr_s, k_s[0], k_s[1], k_s[2])
    closed = W1_dot_closed_form(e_s, Vr_s, k_s[0], k_s[1], k_s[2])  # eq (20)
    e = np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n), _uniform(rng, -math.pi, math.pi, n)])
    V_r = np.vstack([_uniform(rng, -2, 8, n), _uniform(rng, -3, 3, n)])
    k = np.vstack([_uniform(rng, 0.05, 5, n), _uniform(rng, 0.05, 10, n), _uniform(rng, 0.05, 5, n)])
    d_vals, c_vals = _evaluate_columns(f, [e, V_r, k])
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="02_w1_dot",
        title="W1dot under the kinematic law eq (21), checked against eq (20)",
        equations="(19), (21), derived (18) -> (20)",
        method=[
            "W1 = (e_x^2 + e_y^2)/2 + (1 - cos e_th)/K_y (eq (19)).",
            "W1dot = grad(W1) . edot with edot the *derived* error model (item 01) and V = V_c of eq (21).",
            "CasADi does not apply trigonometric identities, so the derived expression is shown unsimplified; the "
            "sampled deviation shows it equals eq (20).",
        ],
        labels=["\\dot W_1"],
        derived=derived, closed_form=closed,
        closed_form_source="docs/readings.rst eq (20); `backstepping.W1_dot_closed_form`",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["e_x, e_y in [-5, 5] m, e_th in [-pi, pi]", "v_r in [-2, 8] m/s, omega_r in [-3, 3] rad/s",
                  "K_x in [0.05, 5], K_y in [0.05, 10], K_th in [0.05, 5]"],
        notes=["W1dot is only negative *semi*-definite: it vanishes on e_x = 0, e_th = 0 for every e_y "
               "(and for every e_th when v_r = 0). `vrs verify` reports what that does and does not prove."],
    )


def _item_s_dot(rng, n) -> DerivationItem:
    ins, derived, closed = derived_sliding_surface_rate()
    f = ca.Function("sdot", ins, [derived, closed])
    cols = [np.vstack([_uniform(rng, -2, 2, n), _uniform(rng, -2, 2, n)]),
            np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n)]),
            np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n)]),
            _sample_gains(rng, n)]
    d_vals, c_vals = _evaluate_columns(f, cols)
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="03_s_dot",
        title="Sliding-surface rate eq (23), derived from eq (22)",
        equations="(22) -> (23)",
        method=[
            "s = e_c + K_s(t) z with K_s = k_s0 + k_s1 |e_c| and z = integral of e_c (eq (22)).",
            "sdot by the chain rule (`casadi.jtimes`) with d/dt(e_c, z) = (edot_c, e_c); d|x|/dx = sgn(x).",
        ],
        labels=["\\dot s_v", "\\dot s_\\omega"],
        derived=derived, closed_form=closed,
        closed_form_source="docs/readings.rst eq (23); `smc.sliding_surface_rate`",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["e_c in [-2, 2]^2, edot_c in [-5, 5]^2, z in [-5, 5]^2", "module gains around the paper's"],
    )


def _smc_columns(rng, n, mismatch=False):
    V = np.vstack([_uniform(rng, -1, 6, n), _uniform(rng, -2, 2, n)])
    V_c = V - np.vstack([_uniform(rng, -1.5, 1.5, n), _uniform(rng, -1.5, 1.5, n)])
    Vdot_c = np.vstack([_uniform(rng, -3, 3, n), _uniform(rng, -3, 3, n)])
    z = np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n)])
    cols = [V, V_c, Vdot_c, z, _sample_gains(rng, n), _sample_model(rng, n)]
    if mismatch:
        cols.append(np.vstack([_uniform(rng, -1, 1, n), _uniform(rng, -1, 1, n)]))
    return cols


def _item_tau_eq(rng, n) -> DerivationItem:
    ins, derived, closed, steps = derived_equivalent_torque(return_steps=True)
    f = ca.Function("tau_eq", ins, [derived, closed])
    d_vals, c_vals = _evaluate_columns(f, _smc_columns(rng, n))
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="04_tau_eq",
        title="Equivalent torque eq (25): the torque that makes sdot = 0 on the nominal model",
        equations="(16), (22), (23) -> (25)",
        method=[
            "sdot from item 03 with edot_c = Vdot - Vdot_c and Vdot = Mbar^-1 (Bbar tau - Cbar V - fbar) (eq (16), "
            "nominal model).",
            "sdot is affine in tau: sdot = J tau + c with J = d sdot / d tau (`casadi.jacobian`); tau_eq = -J^-1 c "
            "(`casadi.solve`). This resolves the implicit edot_c of eq (25) exactly (resolution 'exact').",
        ],
        labels=["\\tau_{eq,left}", "\\tau_{eq,right}"],
        derived=derived, closed_form=closed,
        closed_form_source="docs/readings.rst eq (25), resolution 'exact'; `smc.equivalent_torque`",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["V in [-1, 6] m/s x [-2, 2] rad/s, V - V_c in [-1.5, 1.5]^2, Vdot_c in [-3, 3]^2, z in [-5, 5]^2",
                  "module gains around the paper's, model parameters 0.5..1.5 x nominal"],
        notes=["The displayed expressions keep every model parameter symbolic (no numbers baked in)."],
        derived_steps=[
            ("J = d sdot / d tau (row-major: J_vl, J_vr, J_wl, J_wr)", ["J_{v,l}", "J_{v,r}", "J_{\\omega,l}", "J_{\\omega,r}"],
             ca.reshape(steps["J"].T, 4, 1)),
            ("c = sdot at tau = 0", ["c_v", "c_\\omega"], steps["c"]),
        ],
    )


def _item_l2_dot(rng, n) -> DerivationItem:
    ins, derived, closed, _ = derived_l2_dot("model")
    f = ca.Function("l2_dot", ins, [derived, closed])
    d_vals, c_vals = _evaluate_columns(f, _smc_columns(rng, n))
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="05_l2_dot",
        title="L2dot on the nominal model under tau = tau_eq + tau_sw (eqs (25)-(27), (30))",
        equations="(16), (22)-(27), (30)",
        method=[
            "L2 = s^T s / 2 (eq (30)); L2dot = grad(L2) . sdot with sdot from item 03.",
            "edot_c = Vdot - Vdot_c with Vdot from the nominal dynamics eq (16) driven by the controller's torque "
            "tau = tau_eq + tau_sw (eq (27)), tau_eq eq (25) ('exact'), tau_sw = -gamma Bbar^-1 Mbar sat(s, eps) "
            "(eq (26), mapping 'model').",
            "Closed form checked against: L2dot = -gamma sum_i D_i s_i sat(s_i, eps_i), D = 1 + k_s1 sgn(e_c) z "
            "(`smc.surface_rate_factor`): negative outside the boundary layer whenever D > 0 (|z| < 1/k_s1).",
        ],
        labels=["\\dot L_2"],
        derived=derived, closed_form=closed,
        closed_form_source="smc.py module documentation (sign convention of eq (26)); docs/readings.rst eq (26)",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["as item 04, plus gamma in [0.1, 5], eps in [0.02, 1]"],
        notes=["Torque saturation is not part of this identity (it holds while |tau| <= tau_max)."],
    )


def _robust_columns(rng, n):
    """Samples of ``derived_robust_l_dot``'s inputs: the SMC samples, robust gains, theta_hat and theta."""
    cols = _smc_columns(rng, n)
    names = RobustGains.layout()
    low = dict(gamma_v=0.1, gamma_w=0.1, eps_v=0.02, eps_w=0.02, rate_roll=0.01, rate_turn=0.01, resistance_min=0.5,
               resistance_max=2.0, observer_bandwidth_hz=0.1)
    high = dict(gamma_v=6.0, gamma_w=6.0, eps_v=1.0, eps_w=1.0, rate_roll=200.0, rate_turn=5.0, resistance_min=0.5,
                resistance_max=2.0, observer_bandwidth_hz=5.0)
    cols.append(np.vstack([_uniform(rng, low[k], high[k], n) for k in names]))
    cols += [np.vstack([_uniform(rng, 0.5, 2.0, n), _uniform(rng, 0.5, 2.0, n)]) for _ in range(2)]
    return cols


def _item_robust_l_dot(rng, n) -> DerivationItem:
    ins, derived, closed = derived_robust_l_dot()
    f = ca.Function("robust_l_dot", ins, [derived, closed])
    d_vals, c_vals = _evaluate_columns(f, _robust_columns(rng, n))
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="08_robust_l_dot",
        title="Ldot of the resistance adaptation ([robust] estimate_resistance, not in the paper)",
        equations="(16), (22)-(27), (30) + the adaptation law",
        method=[
            "Plant: eq (16) with the resistance theta * fbar(V) (theta the true factors per channel); controller: "
            "tau = tau_eq (eq (25), 'exact') + Bbar^-1 (theta_hat - 1) fbar(V) + tau_sw = -Bbar^-1 Mbar diag(gamma) "
            "sat(s, eps) (eq (26) per channel).",
            "theta_hat_dot = -Gamma D s Mbar^-1 fbar(V) (`smc.resistance_adaptation_rate`; the controller steps it "
            "once per period and projects it onto [resistance_min, resistance_max], which can only lower Ldot).",
            "L = s^T s / 2 + theta~^T Gamma^-1 theta~ / 2, theta~ = theta_hat - theta; Ldot = grad_s L . sdot + "
            "grad_theta_hat L . theta_hat_dot with sdot from item 03 (`casadi.gradient`).",
            "Closed form checked against: Ldot = -sum_i gamma_i D_i s_i sat(s_i, eps_i): <= 0 while D > 0, < 0 "
            "outside the boundary layer; the theta~ terms cancel.",
        ],
        labels=["\\dot L"],
        derived=derived, closed_form=closed,
        closed_form_source="`smc.robust_lyapunov_rate`; smc.py module documentation",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["as item 04, plus gamma_i in [0.1, 6], eps_i in [0.02, 1], Gamma_roll in [0.01, 200], "
                  "Gamma_turn in [0.01, 5]", "theta_hat, theta in [0.5, 2]^2"],
        notes=["Mass and inertia mismatch are not part of this identity: they are left to gamma (issue 20).",
               "Torque saturation is not part of this identity (it holds while |tau| <= tau_max)."],
    )


def _link_energy_states(rng, n) -> np.ndarray:
    """(12, n) states of two linked modules, each module drawn independently (a shared draw would only move the
    link rigidly, and the damper power the check compares against would vanish)."""
    return np.vstack([np.vstack([_uniform(rng, -3, 3, n), _uniform(rng, -3, 3, n), _uniform(rng, -math.pi, math.pi, n),
                                 _uniform(rng, -2, 2, n), _uniform(rng, -2, 2, n), _uniform(rng, -0.5, 0.5, n)])
                      for _ in "ab"])


def _item_link_energy(rng, n) -> DerivationItem:
    from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS, LINKED_PLANT_STATE
    from vrs_symbolic.symbolic.links import linked_energy_function, linked_plant_ode_function

    pairs = ((0, 1),)
    x = named_symbols(*[f"{e}_{m}" for m in "ab" for e in LINKED_PLANT_STATE.entries])
    mp = named_symbols("m", "I", "r", "b")
    link = named_symbols(*LINK_PARAMETERS.entries[:-1])  # no force limit: a clipped force is not a spring
    plant = ModelParams()
    column = []
    for name in ModelParams.layout():  # mass, inertia, geometry symbolic; no ground resistance
        column.append(mp[("m", "I", "r", "b").index(name)] if name in ("m", "I", "r", "b")
                      else 0 if name in ("mu_roll", "mu_turn", "c_v", "c_w") else getattr(plant, name))
    p = ca.vertcat(*column, *column, link, ca.inf)
    E, power = linked_energy_function(2, pairs)(x, p)
    xdot = linked_plant_ode_function(2, pairs)(x, ca.DM.zeros(4), p)
    derived = ca.jtimes(E, x, xdot)
    closed = -power
    f = ca.Function("link_energy", [x, mp, link], [derived, closed])
    X = _link_energy_states(rng, n)
    M = np.vstack([_uniform(rng, 10, 60, n), _uniform(rng, 0.5, 5, n), _uniform(rng, 0.05, 0.2, n), _uniform(rng, 0.1, 0.4, n)])
    Lp = np.vstack([_uniform(rng, -0.5, 0.5, n), _uniform(rng, -0.5, 0.5, n), _uniform(rng, -0.5, 0.5, n),
                    _uniform(rng, -0.5, 0.5, n), np.zeros(n), _uniform(rng, 1e2, 1e5, n),
                    _uniform(rng, 0, 2e3, n), _uniform(rng, 0, 100, n)])
    # rest lengths within 5 % of the sampled separation: the spring then stretches by at most 5 %, and the spring
    # power (here up to ~8e4 W) stays of the size of the damper power (up to ~3e4 W, the modules move
    # independently), so the check reads at rounding level relative to the damper power
    P = []
    for off, (rx, ry) in ((0, (Lp[0], Lp[1])), (6, (Lp[2], Lp[3]))):
        c, s_ = np.cos(X[off + 2]), np.sin(X[off + 2])
        P.append(np.vstack([X[off] + c * rx - s_ * ry, X[off + 1] + s_ * rx + c * ry]))
    Lp[4] = np.linalg.norm(P[1] - P[0], axis=0) * _uniform(rng, 0.95, 1.05, n)
    d_vals, c_vals = _evaluate_columns(f, [X, M, Lp])
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    damper_power_max = float(np.max(np.abs(c_vals)))
    return DerivationItem(
        key="06_link_energy",
        title="Passivity of a link: dE/dt of two linked modules without torques and ground resistance",
        equations="(15)-(16) with the links' wrench and lateral slip (symbolic/links.py)",
        method=[
            "E = sum (m (v^2 + v_lat^2) + I omega^2)/2 + (k (|d| - L0)^2 + k_rot wrap(th_b - th_a)^2)/2 "
            "(`links.linked_energy_function`).",
            "dE/dt = grad(E) . xdot (`casadi.jtimes`) along the linked plant ODE (`links.linked_plant_ode_function`) "
            "with zero torques and zero ground resistance (mu_roll = mu_turn = c_v = c_w = 0).",
        ],
        labels=["\\dot E"],
        derived=derived, closed_form=closed,
        closed_form_source="-c (d|d|/dt)^2, the damper's power (`links.linked_energy_function`, output damper_power)",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["positions in [-3, 3] m, headings in [-pi, pi], v, omega in [-2, 2], v_lat in [-0.5, 0.5]",
                  "m in [10, 60] kg, I in [0.5, 5] kg m^2; attachment points in [-0.5, 0.5] m, L0 within 5 % of the "
                  "sampled separation, k in [1e2, 1e5] N/m, c in [0, 2e3] N s/m, k_rot in [0, 100] N m/rad"],
        notes=["dE/dt = -c (d|d|/dt)^2 <= 0: the links are passive; the rotating-frame terms of the lateral slip "
               "and the lateral reaction do no work.",
               f"The two modules are drawn independently, so the link stretches and the damper works: the largest "
               f"sampled damper power is {deviation_bound(damper_power_max)} W, the scale of the deviations above."],
        closed_form_max_abs=damper_power_max,
    )


def _item_admittance_pole(rng, n) -> DerivationItem:
    from vrs_symbolic.symbolic.frames import admittance_euler_pole, admittance_velocity

    syms = named_symbols("v_a", "F_ext", "M_a", "B_a", "dt")
    v, F, M, B, dt = ca.vertsplit(syms)
    derived = ca.jacobian(admittance_velocity(v, F, M, B, dt), v)
    closed = admittance_euler_pole(M, B, dt)
    f = ca.Function("pole", [syms], [derived, closed])
    cols = np.vstack([_uniform(rng, -2, 2, n), _uniform(rng, 0, 500, n), _uniform(rng, 1, 1000, n),
                      _uniform(rng, 0, 2000, n), _uniform(rng, 0.001, 0.2, n)])
    d_vals, c_vals = _evaluate_columns(f, [cols])
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="07_admittance_pole",
        title="Discrete pole of eq (9) stepped once per control period",
        equations="(9)",
        method=["v_a+ = v_a + dt/M_a (F_ext - B_a v_a) (`frames.admittance_velocity`, explicit Euler; the vector "
                "reading steps each component the same way).",
                "pole = d v_a+ / d v_a (`casadi.jacobian`)."],
        labels=["\\lambda"],
        derived=derived, closed_form=closed,
        closed_form_source="1 - dt B_a / M_a: stable iff 0 < dt B_a / M_a < 2 (`verify.links.admittance_discrete_stability`)",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["F_ext in [0, 500] N, M_a in [1, 1000] kg, B_a in [0, 2000] N s/m, dt in [0.001, 0.2] s"],
        notes=["The exact discretisation has the pole exp(-dt B_a / M_a); with the shipped M_a = 200 kg, "
               "B_a = 150 N s/m at 10 Hz the two are 0.925 and 0.928."],
    )


def derivation_items(seed: int = DEFAULT_SEED, n_samples: int = DEFAULT_SAMPLES) -> list[DerivationItem]:
    """All derivation items with their sampled deviations (deterministic for a given seed)."""
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError(f"n_samples: expected a positive integer, got {n_samples!r}")
    builders = [_item_error_model, _item_w1_dot, _item_s_dot, _item_tau_eq, _item_l2_dot, _item_link_energy,
                _item_admittance_pole, _item_robust_l_dot]
    return [build(np.random.default_rng(seed + i), int(n_samples)) for i, build in enumerate(builders)]


# --------------------------------------------------------------------------------------------
# markdown
# --------------------------------------------------------------------------------------------


def deviation_bound(value: float) -> str:
    """A decade bound ("<= 1e-13"): the committed files must not change with the last digit
    of a round-off that another libm or CasADi build may produce."""
    if value == 0.0:
        return "0"
    if not np.isfinite(value):
        return str(value)
    return f"<= 1e{int(np.ceil(np.log10(value)))}"


_LONG_LATEX = 700  # characters; longer expressions are shown as plain infix in a collapsed block


def _render_expression(heading: str, labels: Sequence[str], expr) -> list[str]:
    latex, plain = to_latex(expr), to_infix(expr)
    lines = ["", f"### {heading}" if heading.startswith("step") else f"## {heading}", ""]
    if max(len(t) for t in latex) <= _LONG_LATEX:
        lines += ["$$", "\\begin{aligned}"]
        lines += [f"{label} &= {text} \\\\" for label, text in zip(labels, latex)]
        lines += ["\\end{aligned}", "$$", "", "```text"]
        lines += [f"{_plain_label(label)} = {text}" for label, text in zip(labels, plain)]
        lines += ["```"]
    else:
        size = sum(len(t) for t in plain)
        lines += [f"<details><summary>{', '.join(_plain_label(l) for l in labels)}: {size} characters of "
                  "unsimplified infix (CasADi applies no algebraic simplification)</summary>", "", "```text"]
        lines += [f"{_plain_label(label)} = {text}" for label, text in zip(labels, plain)]
        lines += ["```", "", "</details>"]
    return lines


def render_item(item: DerivationItem) -> str:
    """Markdown text of one item (deterministic)."""
    lines = [f"# {item.title}", "", f"Equations: {item.equations}. Generated by `vrs derive`; do not edit.", "",
             "## How the toolkit derives it", ""]
    lines += [f"{i + 1}. {step}" for i, step in enumerate(item.method)]
    if item.derived_steps:
        lines += ["", "## Intermediate derived quantities"]
        for k, (heading, labels, expr) in enumerate(item.derived_steps):
            lines += _render_expression(f"step {k + 1}: {heading}", labels, expr)
    lines += _render_expression("Derived expression", item.labels, item.derived)
    lines += _render_expression(f"Closed form ({item.closed_form_source})", item.labels, item.closed_form)
    lines += ["", "## Check", "", f"Random samples: {item.n_samples} (seed fixed).", ""]
    lines += [f"- {s}" for s in item.sampling]
    lines += ["", "| quantity | value |", "|---|---|",
              f"| largest absolute deviation, derived vs closed form | {deviation_bound(item.max_abs_dev)} |",
              f"| largest relative deviation, abs(dev) / (1 + abs(closed form)) | {deviation_bound(item.max_rel_dev)} |"]
    lines += [f"| {label} | {deviation_bound(value)} |" for label, value in item.extra_checks]
    if item.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in item.notes]
    return "\n".join(lines) + "\n"


def _plain_label(label: str) -> str:
    return (label.replace("\\dot ", "d/dt ").replace("\\theta", "th").replace("\\omega", "omega")
            .replace("\\tau_{eq,", "tau_eq_").replace("{", "").replace("}", "").replace("\\", ""))


def render_index(items: Sequence[DerivationItem]) -> str:
    """Markdown index of all items with their deviations."""
    lines = ["# Derivations", "", "Generated by `vrs derive` (vrs_symbolic/derive.py); a test regenerates this folder "
             "and fails if the committed files differ. Every expression is derived by the toolkit from the paper's "
             "equations (CasADi), then checked against the closed form of docs/readings.rst over random samples.", "",
             "| item | equations | largest abs. deviation | samples |", "|---|---|---|---|"]
    for item in items:
        lines.append(f"| [{item.title}]({item.filename}) | {item.equations} | {deviation_bound(item.max_abs_dev)} | {item.n_samples} |")
    return "\n".join(lines) + "\n"


def write_derivations(out_dir: str | os.PathLike | None = None, *, seed: int = DEFAULT_SEED,
                      n_samples: int = DEFAULT_SAMPLES, items: Sequence[DerivationItem] | None = None) -> list[Path]:
    """Write ``README.md`` and one markdown file per item into ``out_dir`` (atomically).

    Parameters
    ----------
    out_dir : path, optional
        Target folder; default ``derivations/`` of the checkout.
    seed, n_samples : int
        Sampling of the deviation check (fixed defaults keep the files deterministic).

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out_dir) if out_dir is not None else REPO_ROOT / "derivations"
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: expected a folder, got {str(out)!r}, which exists and is not one")
    items = derivation_items(seed, n_samples) if items is None else items
    written = []
    for item in items:
        path = out / item.filename
        atomic_write_text(path, render_item(item))
        written.append(path)
    index = out / "README.md"
    atomic_write_text(index, render_index(items))
    written.append(index)
    return written
