"""python-control bridge: exact-Jacobian linearisations of the toolkit's loops.

All matrices are exact Jacobians (``casadi.jacobian``) of the toolkit's CasADi expressions:

* the closed-loop error dynamics of a module about a reference motion (straight: omega_r = 0,
  or a steady turn: omega_r != 0), with e = 0 and V = V_c(e) of the kinematic law eq (21),
  input the velocity tracking error dV = V - V_c of the inner (ASMC) loop, output e:
  continuous (derived eq (18)) and discrete at the control period (the sampled-data map of
  :func:`vrs_symbolic.verify.sampled_step_function`, zero-order hold);
* the open-loop error plant (V as input) and the gain matrix K = dV_c/de, so that a user can
  discretise the plant with ``control.c2d`` and close the loop himself (a cross-check);
* the VRS speed loop (PID of eq (6)'s set-point tracking on the VRS acceleration, integrated
  by the VRS unicycle): open-loop transfer function, continuous and discrete, with
  ``control.stability_margins``.
"""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import control
import numpy as np

from vrs_symbolic.symbolic import derivations
from vrs_symbolic.params import GainSet, PursuitGains
from vrs_symbolic.scenarios import Scenario
from vrs_symbolic.sim.plan import RunPlan
from vrs_symbolic.symbolic._util import unpack
from vrs_symbolic.symbolic.backstepping import kinematic_law
from vrs_symbolic.symbolic.module import zoh_integrator_function
from vrs_symbolic.symbolic.pursuit import pid_speed_step, vrs_ode_function
from vrs_symbolic.verify import (
    DEFAULT_SUBSTEPS,
    _positive_finite,
    check_kinematic_gains,
    linearised_step_function,
    resolve_gains,
    resolve_law,
)

__all__ = [
    "error_dynamics_jacobians_function",
    "error_statespace",
    "open_loop_error_plant",
    "kinematic_gain_matrix",
    "straight_and_turn_models",
    "poles_and_damping",
    "speed_loop_open_loop",
    "speed_loop_margins",
]

_STATES = ["e_x", "e_y", "e_th"]
_INPUTS = ["dv", "domega"]


@functools.lru_cache(maxsize=32)
def _jacobians(law) -> ca.Function:
    e = derivations.named_symbols("e_x", "e_y", "e_th")
    V_r = derivations.named_symbols("v_r", "omega_r")
    k = derivations.named_symbols("K_x", "K_y", "K_th")
    dV = derivations.named_symbols("dv", "domega")
    V = derivations.named_symbols("v", "omega")
    law = kinematic_law if law is None else law
    V_c = law(e, V_r, k[0], k[1], k[2])  # eq (21)
    f_closed = derivations.derived_error_model(e, V_c + dV, V_r)  # derived eq (18), V = V_c + dV
    f_open = derivations.derived_error_model(e, V, V_r)
    at = [ca.vertcat(e, dV), ca.DM.zeros(5)]
    A = ca.substitute(ca.jacobian(f_closed, e), *at)
    B = ca.substitute(ca.jacobian(f_closed, dV), *at)
    V0 = ca.substitute(V_c, e, ca.DM.zeros(3))  # V at the equilibrium e = 0
    A_open = ca.substitute(ca.substitute(ca.jacobian(f_open, e), e, ca.DM.zeros(3)), V, V0)
    B_open = ca.substitute(ca.substitute(ca.jacobian(f_open, V), e, ca.DM.zeros(3)), V, V0)
    K = ca.substitute(ca.jacobian(V_c, e), e, ca.DM.zeros(3))
    return ca.Function("error_jacobians", [V_r, k], [A, B, A_open, B_open, K, V0],
                       ["V_r", "gains"], ["A", "B", "A_open", "B_open", "K", "V_eq"])


def error_dynamics_jacobians_function(law=None) -> ca.Function:
    """``error_jacobians(V_r[2], gains[3]) -> (A, B, A_open, B_open, K, V_eq)`` at e = 0.

    A, B: closed loop edot = A e + B dV (V = V_c(e) + dV); A_open, B_open: the error plant
    with V as input at V = V_eq = V_c(0); K = dV_c/de at e = 0. From the derived eq (18) and
    the law (eq (21) by default).
    """
    fn, _ = resolve_law(law)
    return _jacobians(derivations.law_key(fn))


def _module(gains):
    gs = resolve_gains(gains) if not isinstance(gains, GainSet) else gains
    check_kinematic_gains(gs.module)
    return gs.module


def error_statespace(gains, v_r: float, omega_r: float = 0.0, rate_hz: float | None = None, law=None,
                     substeps: int = DEFAULT_SUBSTEPS) -> control.StateSpace:
    """Closed-loop error dynamics about (v_r, omega_r) as a ``control.StateSpace``.

    Parameters
    ----------
    gains : GainSet, ModuleGains, gain-file name or None (the paper's)
    v_r, omega_r : float
        Reference speed (m/s) and yaw rate (rad/s) of the steady motion.
    rate_hz : float, optional
        None: continuous time. Otherwise discrete with ``dt = 1/rate_hz``: the exact Jacobian
        of the sampled-data one-period map (zero-order hold of V_c and dV).
    law : optional kinematic law hook (default eq (21)).

    Returns
    -------
    control.StateSpace
        States and outputs (e_x, e_y, e_th), inputs the velocity tracking error (dv, domega).
    """
    module = _module(gains)
    V_r = [float(v_r), float(omega_r)]
    if rate_hz is None:
        jac = error_dynamics_jacobians_function(law)(V_r=V_r, gains=module.kinematic)
        A, B, dt = jac["A"], jac["B"], 0
    else:
        T = 1.0 / _positive_finite("rate_hz", rate_hz)
        jac = linearised_step_function(law, substeps)(V_r=V_r, gains=module.kinematic, T=T)
        A, B, dt = jac["A_d"], jac["B_d"], T
    return control.ss(np.array(A), np.array(B), np.eye(3), np.zeros((3, 2)), dt,
                      states=_STATES, inputs=_INPUTS, outputs=_STATES,
                      name=f"error_{'continuous' if rate_hz is None else 'discrete'}")


def open_loop_error_plant(gains, v_r: float, omega_r: float = 0.0, law=None) -> control.StateSpace:
    """The error plant edot = A_open e + B_open (V - V_eq) about e = 0 (continuous).

    Discretise it with ``control.c2d(plant, T, "zoh")`` and close it with
    :func:`kinematic_gain_matrix` (V = V_eq + K e at the samples) to reproduce the discrete
    closed loop of :func:`error_statespace` independently.
    """
    module = _module(gains)
    jac = error_dynamics_jacobians_function(law)(V_r=[v_r, omega_r], gains=module.kinematic)
    return control.ss(np.array(jac["A_open"]), np.array(jac["B_open"]), np.eye(3), np.zeros((3, 2)), states=_STATES,
                      inputs=["v", "omega"], outputs=_STATES, name="error_plant")


def kinematic_gain_matrix(gains, v_r: float, omega_r: float = 0.0, law=None) -> np.ndarray:
    """K = dV_c/de at e = 0 (2 x 3) of the kinematic law (eq (21) by default)."""
    module = _module(gains)
    return np.array(error_dynamics_jacobians_function(law)(V_r=[v_r, omega_r], gains=module.kinematic)["K"])


def poles_and_damping(sys: control.StateSpace) -> list[dict[str, Any]]:
    """Poles with natural frequency and damping (``control.damp``), sorted by frequency.

    For a discrete system the poles are mapped to s = log(z)/dt by python-control; the
    discrete pole itself and its modulus are included.
    """
    wn, zeta, poles = control.damp(sys, doprint=False)
    rows = []
    for w, z, p in sorted(zip(wn, zeta, poles), key=lambda r: (float(r[0]), float(np.imag(r[2])))):
        rows.append(dict(pole=[float(np.real(p)), float(np.imag(p))], modulus=float(abs(p)),
                         wn_radps=float(w), zeta=float(z)))
    return rows


def straight_and_turn_models(gains, v_r: float, omega_r_turn: float, rate_hz: float, law=None) -> dict[str, Any]:
    """Continuous and discrete closed-loop error models about straight motion and a steady turn.

    Returns
    -------
    dict
        ``{"straight": {...}, "turn": {...}}``, each with ``continuous`` and ``discrete``
        StateSpace objects, ``poles_continuous`` / ``poles_discrete`` (see
        :func:`poles_and_damping`) and ``spectral_radius``.
    """
    out = {}
    for name, w in (("straight", 0.0), ("turn", float(omega_r_turn))):
        c = error_statespace(gains, v_r, w, None, law)
        d = error_statespace(gains, v_r, w, rate_hz, law)
        out[name] = dict(v_r=float(v_r), omega_r=w, continuous=c, discrete=d, poles_continuous=poles_and_damping(c),
                         poles_discrete=poles_and_damping(d),
                         spectral_radius=float(np.max(np.abs(np.linalg.eigvals(d.A)))))
    return out


# --------------------------------------------------------------------------------------------
# VRS speed loop
# --------------------------------------------------------------------------------------------


#: RK4 substeps of the VRS ODE per period where no run plan says (a scenario's default ``vrs_substeps``).
DEFAULT_VRS_SUBSTEPS = Scenario.vrs_substeps


@functools.lru_cache(maxsize=8)
def _speed_loop_jacobians(substeps: int) -> ca.Function:
    e, integral, e_prev, dt = ca.SX.sym("e"), ca.SX.sym("integral"), ca.SX.sym("e_prev"), ca.SX.sym("dt")
    p = ca.SX.sym("pursuit", PursuitGains.size())
    g = unpack(p, PursuitGains)
    accel, integral_next = pid_speed_step(e, integral, e_prev, dt, g)  # PID of Sec. 2.2
    ctrl_in = ca.vertcat(integral, e_prev)
    ctrl_next = ca.vertcat(integral_next, e)
    at = [ca.vertcat(e, integral, e_prev), ca.DM.zeros(3)]  # unsaturated operating point
    Ac = ca.substitute(ca.jacobian(ctrl_next, ctrl_in), *at)
    Bc = ca.substitute(ca.jacobian(ctrl_next, e), *at)
    Cc = ca.substitute(ca.jacobian(accel, ctrl_in), *at)
    Dc = ca.substitute(ca.jacobian(accel, e), *at)
    # plant: VRS unicycle, vdot = accel (vrs_ode), over one period with the acceleration held
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    ode = vrs_ode_function()
    zoh = zoh_integrator_function(ca.Function("vrs_ode_xu", [x, u], [ode(x, u)]), substeps, "vrs_zoh")
    x_next = zoh(x, u, dt)
    at_p = [ca.vertcat(x, u), ca.DM([0, 0, 0, 1.0, 0, 0])]  # moving at 1 m/s, straight, no acceleration
    Ap = ca.substitute(ca.jacobian(x_next[3], x[3]), *at_p)
    Bp = ca.substitute(ca.jacobian(x_next[3], u[0]), *at_p)
    vdot = ode(x, u)[3]
    Ap_c = ca.substitute(ca.jacobian(vdot, x[3]), *at_p)
    Bp_c = ca.substitute(ca.jacobian(vdot, u[0]), *at_p)
    # continuous PID coefficients of the same expression: a = k_p e + k_i int(e) + k_d edot
    kp = Dc + ca.substitute(ca.jacobian(accel, e_prev), *at)
    ki = Cc[0]
    kd = -ca.substitute(ca.jacobian(accel, e_prev), *at) * dt
    return ca.Function("speed_loop_jacobians", [p, dt], [Ac, Bc, Cc, Dc, Ap, Bp, Ap_c, Bp_c, kp, ki, kd], ["pursuit", "dt"],
                       ["Ac", "Bc", "Cc", "Dc", "Ap", "Bp", "Ap_c", "Bp_c", "kp", "ki", "kd"])


def _of_plan(plan, pursuit, rate_hz):
    """``(pursuit, rate_hz, substeps)`` of a run plan (its gains' pursuit, control rate and VRS substeps), or the
    arguments as given (``plan`` None; the default VRS substeps)."""
    if plan is None:
        return pursuit, rate_hz, DEFAULT_VRS_SUBSTEPS
    if not isinstance(plan, RunPlan):
        raise TypeError(f"plan: expected a RunPlan (vrs_symbolic.sim.plan_run) or None, got {type(plan).__name__}")
    if pursuit is not None:
        raise TypeError("pursuit: the plan's gains give it; pass one of plan and pursuit")
    return plan.gains.pursuit, plan.scenario.control_rate_hz, plan.scenario.vrs_substeps


def speed_loop_open_loop(pursuit: PursuitGains | GainSet | None = None, rate_hz: float | None = 10.0,
                         derivative_filter_hz: float = 20.0, *, plan=None) -> control.TransferFunction:
    """Open-loop transfer function L = C P of the VRS speed loop (speed error -> VRS speed).

    ``C`` is the PID of the toolkit's ``pid_speed_step`` (linearised exactly, unsaturated),
    ``P`` the VRS speed integrator of ``vrs_ode`` (vdot = accel).

    Parameters
    ----------
    pursuit : PursuitGains, GainSet or None (the paper's)
    rate_hz : float or None
        Discrete loop at this rate (controller state-space and ZOH plant from the Jacobians of
        the one-period maps); None for the continuous loop C(s) = k_p + k_i/s + k_d s/(1 + s/N)
        (N = 2 pi derivative_filter_hz, only if k_d != 0), P(s) = 1/s.
    plan : RunPlan, optional
        A run's plan (:func:`vrs_symbolic.sim.plan_run`): its pursuit gains, control rate and
        VRS substeps (``vrs_substeps``) instead of ``pursuit`` and ``rate_hz`` (discrete).
    """
    pursuit, rate_hz, substeps = _of_plan(plan, pursuit, rate_hz)
    if pursuit is None:
        pursuit = resolve_gains(None).pursuit
    elif isinstance(pursuit, GainSet):
        pursuit = pursuit.pursuit
    T = 0.1 if rate_hz is None else 1.0 / _positive_finite("rate_hz", rate_hz)
    J = {k: np.array(v) for k, v in _speed_loop_jacobians(substeps)(pursuit=pursuit.to_vector(), dt=T).items()}
    if rate_hz is None:
        s = control.tf("s")
        C = J["kp"].item() + J["ki"].item() / s
        if abs(J["kd"].item()) > 0:
            N = 2 * np.pi * _positive_finite("derivative_filter_hz", derivative_filter_hz)
            C = C + J["kd"].item() * s / (1 + s / N)
        P = control.ss(J["Ap_c"], J["Bp_c"], [[1.0]], [[0.0]])
        return control.minreal(control.tf(control.series(control.ss(C), P)), verbose=False)
    C = control.ss(J["Ac"], J["Bc"], J["Cc"], J["Dc"], T)
    P = control.ss(J["Ap"], J["Bp"], [[1.0]], [[0.0]], T)
    return control.minreal(control.tf(control.series(C, P)), verbose=False)


def speed_loop_margins(pursuit: PursuitGains | GainSet | None = None, rate_hz: float | None = 10.0, *,
                       plan=None) -> dict[str, Any]:
    """Gain and phase margins of the VRS speed loop (``control.stability_margins``).

    ``pursuit``, ``rate_hz`` and ``plan`` as for :func:`speed_loop_open_loop`.

    Returns
    -------
    dict
        ``gain_margin`` (upper gain margin, factor > 1; None if infinite), ``gain_margin_db``,
        ``lower_gain_margin`` (factor < 1 from the low-frequency -180 deg crossing of a type-2
        loop, None if none), ``python_control_gain_margin`` (as returned), ``phase_margin_deg``,
        ``stability_margin``, ``phase_crossover_radps``, ``gain_crossover_radps``,
        ``closed_loop_poles`` and ``closed_loop_stable``, ``open_loop`` (the TransferFunction).
    """
    L = speed_loop_open_loop(pursuit, rate_hz, plan=plan)
    rate_hz = rate_hz if plan is None else plan.scenario.control_rate_hz
    gm, pm, sm, wpc, wgc, _ = control.stability_margins(L)
    gms, pms, sms, wpcs, wgcs, wms = (np.atleast_1d(np.asarray(a, dtype=float)) for a in
                                      control.stability_margins(L, returnall=True))
    cl = control.feedback(L, 1)
    poles = np.atleast_1d(control.poles(cl))
    stable = bool(np.all(np.abs(poles) < 1)) if L.isdtime(strict=True) else bool(np.all(np.real(poles) < 0))

    def fin(v):
        v = float(v)
        return v if np.isfinite(v) else None

    # a type-2 loop (PI on an integrator) crosses -180 deg at low frequency too: that crossing
    # gives a *lower* gain margin (< 1); the upper one (> 1) is the usual robustness figure
    upper = [(g, w) for g, w in zip(gms, wpcs) if np.isfinite(g) and g > 1]
    if L.isdtime(strict=True):  # python-control omits the Nyquist frequency, where z = -1
        at_nyquist = complex(np.squeeze(L(-1.0 + 0j)))
        if abs(at_nyquist.imag) <= 1e-9 * max(1.0, abs(at_nyquist)) and at_nyquist.real < 0 and -1 / at_nyquist.real > 1:
            upper.append((-1 / at_nyquist.real, np.pi / L.dt))
    lower = [(g, w) for g, w in zip(gms, wpcs) if np.isfinite(g) and 0 < g < 1]
    gm_up, w_up = min(upper) if upper else (np.inf, np.nan)
    gm_lo, w_lo = max(lower) if lower else (0.0, np.nan)
    return dict(rate_hz=rate_hz, gain_margin=fin(gm_up), gain_margin_db=fin(20 * np.log10(gm_up)) if upper else None,
                gain_margin_crossover_radps=fin(w_up), lower_gain_margin=fin(gm_lo) if lower else None,
                lower_gain_margin_crossover_radps=fin(w_lo), python_control_gain_margin=fin(gm),
                phase_margin_deg=fin(pm), stability_margin=fin(sm), phase_crossover_radps=fin(wpc),
                gain_crossover_radps=fin(wgc), closed_loop_poles=[[float(np.real(p)), float(np.imag(p))] for p in poles],
                closed_loop_stable=stable, open_loop=L)
