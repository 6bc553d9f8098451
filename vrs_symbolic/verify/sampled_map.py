"""The sampled-data one-period error map of the kinematic loop, and its exact linearisation.

Builders of CasADi Functions only (no numbers of a gain set or a scenario): the verifier's
checks at the control rate (``vrs_symbolic.verify.discrete``), the tuner's stability
constraints (:mod:`vrs_symbolic.tune.stability`) and the python-control bridge
(:mod:`vrs_symbolic.control_bridge`) all use these, so the map exists once.

The map: V = V_c(e) of the kinematic law (eq (21) by default) plus a velocity tracking error
dV, evaluated at the sample and held over the period T (zero-order hold); reference
(v_r, omega_r) constant over the period; the derived error model eq (18)
(:func:`vrs_symbolic.symbolic.derivations.error_model_function`) integrated with RK4 substeps.
"""

from __future__ import annotations

import functools

import casadi as ca

from vrs_symbolic.symbolic import derivations
from vrs_symbolic.symbolic._util import wrap_angle
from vrs_symbolic.params import RateAwareGains, RateAwareOptions
from vrs_symbolic.symbolic._util import unpack
from vrs_symbolic.symbolic.backstepping import kinematic_law, rate_aware_kinematic_law
from vrs_symbolic.symbolic.controllers import LawOptions, PaperController
from vrs_symbolic.symbolic.module import zoh_integrator_function
from vrs_symbolic.verify.inputs import _positive_int, resolve_law

__all__ = ["DEFAULT_SUBSTEPS", "INNER_LOOPS", "sampled_step_function", "linearised_step_function",
           "law_step_function", "law_linearised_function"]

DEFAULT_SUBSTEPS = 10  # RK4 substeps per control period for the sampled-data map
#: How the velocity follows the command over a period in :func:`law_step_function`:
#: ``"ideal"`` V = V_c(k) held (the map above); ``"asmc_lag"`` the nominal ASMC of eqs (22)-(27):
#: its equivalent torque feeds forward the backward difference (V_c(k) - V_c(k-1)) / T, so on the
#: nominal model (sliding surface at rest) V ramps from V_c(k-1) to V_c(k) over the period.
INNER_LOOPS = ("ideal", "asmc_lag")


def _wrap_error(e):
    """(e_x, e_y, wrap(e_th))."""
    return ca.vertcat(e[0], e[1], wrap_angle(e[2]))


def _held_error_map(e, V_r, T, substeps: int, command):
    """One period of the error with the velocity held: V = command(wrapped e) at the sample (zero-order hold),
    the derived eq (18) integrated over T with RK4 substeps, e_th of the result wrapped. Returns (e_next, V)."""
    V = command(_wrap_error(e))
    zoh = zoh_integrator_function(derivations.error_model_function(), substeps, "error_zoh")  # ode(e, V, V_r), V held
    return _wrap_error(zoh(e, V, V_r, T)), V


@functools.lru_cache(maxsize=32)
def _sampled_step(law, substeps: int) -> ca.Function:
    e = derivations.named_symbols("e_x", "e_y", "e_th")
    V_r = derivations.named_symbols("v_r", "omega_r")
    k = derivations.named_symbols("K_x", "K_y", "K_th")
    T = ca.SX.sym("T")
    dV = derivations.named_symbols("dv", "domega")
    law = kinematic_law if law is None else law
    # eq (21) at the sample, held over the period (ZOH)
    e_next, _ = _held_error_map(e, V_r, T, substeps, lambda e_w: law(e_w, V_r, k[0], k[1], k[2]) + dV)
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
    return _sampled_step(derivations.law_key(fn), _positive_int("substeps", substeps))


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
    return _linearised_step(derivations.law_key(fn), _positive_int("substeps", substeps))



def _ramp_error_ode() -> ca.Function:
    """Eq (18) with the velocity ramping from V_prev to V_c over a period T; x = (e, tau)."""
    x, u, V_r = ca.SX.sym("x", 4), ca.SX.sym("u", 5), ca.SX.sym("V_r", 2)
    V_prev, V_c, T = u[0:2], u[2:4], u[4]
    V = V_prev + (V_c - V_prev) * x[3] / T
    ode = derivations.error_model_function()  # derived eq (18)
    return ca.Function("ramp_error_ode", [x, u, V_r], [ca.vertcat(ode(x[0:3], V, V_r), 1)])


@functools.lru_cache(maxsize=32)
def _law_step(options: RateAwareOptions, inner_loop: str, substeps: int) -> ca.Function:
    e = derivations.named_symbols("e_x", "e_y", "e_th")
    V_prev = derivations.named_symbols("v_prev", "omega_prev")
    V_r = derivations.named_symbols("v_r", "omega_r")
    k = derivations.named_symbols("K_x", "K_y", "K_th")
    ra = ca.SX.sym("rate_aware", RateAwareGains.size())
    T, dV = ca.SX.sym("T"), derivations.named_symbols("dv", "domega")

    def command(e_wrapped):
        # the law with the rate-aware options (the rate limit needs the previous command: not in the map)
        return rate_aware_kinematic_law(e_wrapped, V_r, k[0], k[1], k[2], unpack(ra, RateAwareGains), T,
                                        RateAwareOptions(schedule=options.schedule, omega_limit=options.omega_limit)) + dV

    if inner_loop == "ideal":
        z = e
        e_next, V_c = _held_error_map(e, V_r, T, substeps, command)
        z_next = e_next
    else:
        V_c = command(_wrap_error(e))
        zoh = zoh_integrator_function(_ramp_error_ode(), substeps, "ramp_error_zoh")
        z = ca.vertcat(e, V_prev)
        z_next = ca.vertcat(_wrap_error(zoh(ca.vertcat(e, 0), ca.vertcat(V_prev, V_c, T), V_r, T)[0:3]), V_c)
    return ca.Function(f"law_step_{inner_loop}", [z, V_r, k, ra, T, dV], [z_next, V_c],
                       ["z", "V_r", "gains", "rate_aware", "T", "dV"], ["z_next", "V_c"])


def _rate_aware_of(options):
    """The rate-aware switches of the law ``options`` names: a RateAwareOptions as given, those of a
    :class:`LawOptions`' paper controller, or of the law a run plan runs (its ``law_options``)."""
    law = getattr(options, "law_options", options)  # a RunPlan: the law that runs (switches merged)
    if not isinstance(law, LawOptions):
        return options
    if not isinstance(law.controller, PaperController):
        raise ValueError(f"options: the sampled map is of eq (21), the paper's kinematic law; the law runs the "
                         f"{law.controller.name} controller")
    return law.controller.rate_aware


def _check_law_options(options, inner_loop) -> RateAwareOptions:
    options = RateAwareOptions() if options is None else _rate_aware_of(options)
    if not isinstance(options, RateAwareOptions):
        raise ValueError(f"options: expected a RateAwareOptions, a LawOptions, a RunPlan or None, got {options!r}")
    if inner_loop not in INNER_LOOPS:
        raise ValueError(f"inner_loop: expected one of {INNER_LOOPS}, got {inner_loop!r}")
    # only the switches that act in the map are part of the key
    return RateAwareOptions(schedule=options.schedule, omega_limit=options.omega_limit)


def law_step_function(options: RateAwareOptions | None = None, inner_loop: str = "ideal",
                      substeps: int = DEFAULT_SUBSTEPS) -> ca.Function:
    """``law_step(z, V_r[2], gains[3], rate_aware[5], T, dV[2]) -> (z_next, V_c[2])``: one period of eq (21).

    The kinematic loop of :func:`sampled_step_function` with the rate-aware options
    (speed-scheduled K_y, K_th and the |omega_c| limit; the rate limit needs the previous
    command and is left out) and a choice of inner loop (:data:`INNER_LOOPS`): ``"ideal"``,
    z = e (the map above); ``"asmc_lag"``, z = (e, V_prev): the velocity ramps from the
    previous command to this one over the period, as the nominal ASMC makes it do.

    Parameters
    ----------
    options : RateAwareOptions, LawOptions, RunPlan or None
        The rate-aware switches (of a law's paper controller, or of the law a run plan runs:
        ``plan.law_options``, the gain set's switches merged); None or all off: eq (21) as printed.
    inner_loop : {"ideal", "asmc_lag"}
    substeps : int
        RK4 substeps per period (>= 1).
    """
    opts = _check_law_options(options, inner_loop)
    return _law_step(opts, inner_loop, _positive_int("substeps", substeps))


@functools.lru_cache(maxsize=32)
def _law_linearised(options: RateAwareOptions, inner_loop: str, substeps: int) -> ca.Function:
    step = _law_step(options, inner_loop, substeps)
    nz = step.size1_in(0)
    z, V_r, k = ca.SX.sym("z", nz), ca.SX.sym("V_r", 2), ca.SX.sym("gains", 3)
    ra, T, dV = ca.SX.sym("rate_aware", RateAwareGains.size()), ca.SX.sym("T"), ca.SX.sym("dV", 2)
    z_next = step(z=z, V_r=V_r, gains=k, rate_aware=ra, T=T, dV=dV)["z_next"]
    # the equilibrium: e = 0 and (asmc_lag) the previous command equal to the command at e = 0
    V_c0 = step(z=ca.DM.zeros(nz), V_r=V_r, gains=k, rate_aware=ra, T=T, dV=ca.DM.zeros(2))["V_c"]
    at = ca.vertcat(ca.DM.zeros(3), V_c0) if nz > 3 else ca.DM.zeros(3)
    sub = [ca.vertcat(z, dV), ca.vertcat(at, ca.DM.zeros(2))]
    A = ca.substitute(ca.jacobian(z_next, z), *sub)
    B = ca.substitute(ca.jacobian(z_next, dV), *sub)
    return ca.Function(f"law_linearised_{inner_loop}", [V_r, k, ra, T], [A, B],
                       ["V_r", "gains", "rate_aware", "T"], ["A_d", "B_d"])


def law_linearised_function(options: RateAwareOptions | None = None, inner_loop: str = "ideal",
                            substeps: int = DEFAULT_SUBSTEPS) -> ca.Function:
    """``law_linearised(V_r[2], gains[3], rate_aware[5], T) -> (A_d, B_d)``: exact Jacobians of
    :func:`law_step_function` at its equilibrium (e = 0; with ``"asmc_lag"`` also V_prev = V_c(0))."""
    opts = _check_law_options(options, inner_loop)
    return _law_linearised(opts, inner_loop, _positive_int("substeps", substeps))
