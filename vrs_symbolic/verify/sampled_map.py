"""The sampled-data one-period error map of the kinematic loop, and its exact linearisation.

Builders of CasADi Functions only (no numbers of a gain set or a scenario): the verifier's
checks at the control rate (:mod:`vrs_symbolic.verify.discrete`), the tuner's stability
constraints (:mod:`vrs_symbolic.tune.stability`) and the python-control bridge
(:mod:`vrs_symbolic.control_bridge`) all use these, so the map exists once.

The map: V = V_c(e) of the kinematic law (eq (21) by default) plus a velocity tracking error
dV, evaluated at the sample and held over the period T (zero-order hold); reference
(v_r, omega_r) constant over the period; the derived error model eq (18)
(:func:`vrs_symbolic.derive.error_model_function`) integrated with RK4 substeps.
"""

from __future__ import annotations

import functools

import casadi as ca

from vrs_symbolic import derive
from vrs_symbolic.symbolic._util import wrap_angle
from vrs_symbolic.symbolic.backstepping import kinematic_law
from vrs_symbolic.symbolic.module import zoh_integrator_function
from vrs_symbolic.verify.inputs import _positive_int, resolve_law

__all__ = ["DEFAULT_SUBSTEPS", "sampled_step_function", "linearised_step_function"]

DEFAULT_SUBSTEPS = 10  # RK4 substeps per control period for the sampled-data map


@functools.lru_cache(maxsize=32)
def _sampled_step(law, substeps: int) -> ca.Function:
    e = derive.named_symbols("e_x", "e_y", "e_th")
    V_r = derive.named_symbols("v_r", "omega_r")
    k = derive.named_symbols("K_x", "K_y", "K_th")
    T = ca.SX.sym("T")
    dV = derive.named_symbols("dv", "domega")
    law = kinematic_law if law is None else law
    e_wrapped = ca.vertcat(e[0], e[1], wrap_angle(e[2]))
    V = law(e_wrapped, V_r, k[0], k[1], k[2]) + dV  # eq (21) at the sample, held over the period (ZOH)
    ode = derive.error_model_function()  # derived eq (18): ode(e, V, V_r)
    zoh = zoh_integrator_function(ode, substeps, "error_zoh")  # RK4 substeps, input held
    e_next = zoh(e, V, V_r, T)
    e_next = ca.vertcat(e_next[0], e_next[1], wrap_angle(e_next[2]))
    return ca.Function("sampled_error_step", [e, V_r, k, T, dV], [e_next], ["e", "V_r", "gains", "T", "dV"], ["e_next"])


def sampled_step_function(law=None, substeps: int = DEFAULT_SUBSTEPS) -> ca.Function:
    """``sampled_error_step(e[3], V_r[2], gains[3], T, dV[2]) -> e_next[3]``.

    One control period of the kinematic loop: V = V_c(e) of the law (eq (21) by default) plus
    a velocity tracking error ``dV``, held constant over ``T`` (zero-order hold); reference
    (v_r, omega_r) constant over the period; the derived error model eq (18) integrated with
    ``substeps`` RK4 steps (``module.zoh_integrator_function``). e_th is wrapped.

    Parameters
    ----------
    law : None, str or callable
        Kinematic law (:func:`vrs_symbolic.verify.inputs.resolve_law`), default eq (21).
    substeps : int
        RK4 substeps per period (>= 1).

    Returns
    -------
    casadi.Function
        Cached per (law, substeps).
    """
    fn, _ = resolve_law(law)
    return _sampled_step(derive._law_key(fn), _positive_int("substeps", substeps))


@functools.lru_cache(maxsize=32)
def _linearised_step(law, substeps: int) -> ca.Function:
    step = _sampled_step(law, substeps)
    e, V_r, k, T, dV = (ca.SX.sym("e", 3), ca.SX.sym("V_r", 2), ca.SX.sym("gains", 3), ca.SX.sym("T"), ca.SX.sym("dV", 2))
    e_next = step(e, V_r, k, T, dV)
    at0 = [ca.vertcat(e, dV), ca.DM.zeros(5)]
    A = ca.substitute(ca.jacobian(e_next, e), *at0)
    B = ca.substitute(ca.jacobian(e_next, dV), *at0)
    return ca.Function("linearised_error_step", [V_r, k, T], [A, B], ["V_r", "gains", "T"], ["A_d", "B_d"])


def linearised_step_function(law=None, substeps: int = DEFAULT_SUBSTEPS) -> ca.Function:
    """``linearised_error_step(V_r[2], gains[3], T) -> (A_d[3x3], B_d[3x2])``.

    Exact Jacobians (``casadi.jacobian``) of :func:`sampled_step_function` at e = 0, dV = 0:
    the discrete error dynamics e+ = A_d e + B_d dV about the reference motion. Its spectral
    radius decides stability at the control rate (``vrs verify``); the tuner constrains the
    Jury conditions of A_d.

    Parameters
    ----------
    law : None, str or callable
        Kinematic law, default eq (21).
    substeps : int
        RK4 substeps per period (>= 1).

    Returns
    -------
    casadi.Function
        Cached per (law, substeps).
    """
    fn, _ = resolve_law(law)
    return _linearised_step(derive._law_key(fn), _positive_int("substeps", substeps))

