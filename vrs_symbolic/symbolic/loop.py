"""The closed loop, defined once: one control period of a module, of the formation, of the VRS.

Everything that runs the coordinated-motion loop -- the simulator (mapped and module by module),
the tuner (unrolled with ``mapaccum``, plus sensitivities), the C export's closed-loop parity --
builds it from the Functions here, so the loop is wired in one place:

* :func:`vrs_step_function` -- the VRS follower over one period: ``ppc_pid_step`` (eqs (3)-(6)
  and the speed PID) then ``vrs_ode`` integrated with the commands held (zero-order hold);
* :func:`tracking_period_function` -- one module's controller (the strategy of
  :class:`~vrs_symbolic.symbolic.controllers.LawOptions`) then its plant ``module_ode``
  (eqs (15)-(16)) over the period, torques held, RK4 at the plant rate as a loop;
* :func:`module_period_function` -- ``module_reference`` (eqs (1)-(14), the admittance eqs
  (9)-(10) included) followed by the tracking period: one period of one module, all state
  explicit. It does not depend on the number of modules, so one compiled copy serves every
  formation;
* :func:`formation_step_function` -- the module period mapped over N modules (independent
  modules: no links);
* :func:`linked_formation_step_function` -- N physically linked modules over one period: the
  connector forces sensed at t_k (:mod:`vrs_symbolic.symbolic.links`), the module reference
  with the admittance eqs (9)-(10) and the controller mapped over the modules
  (:func:`controller_period_function`), then ONE plant of all modules and links over the
  period (the links couple the plants, so the plant substeps are formation-wide);
* :func:`linked_trials_step_function` -- the linked formation step mapped over T independent
  formations (a campaign's trials): one call steps trials x modules;
* :func:`reference_trajectory_function` -- the module references accumulated over K periods
  (the tuner's data: they do not depend on the module gains);
* the cost integrands of the tuner (:func:`guarded_loss`, :func:`stage_cost_terms`,
  :func:`gauss_newton_residuals`, :func:`stage_cost_function`) as expressions beside the loop.

Vectors are laid out by :mod:`vrs_symbolic.symbolic.layouts` and the parameter dataclasses.
"""

from __future__ import annotations

import functools
import hashlib

import casadi as ca

from vrs_symbolic._expr import integer
from vrs_symbolic.param_blocks import AdmittanceParams, ModelParams, PursuitGains
from vrs_symbolic.symbolic import pursuit
from vrs_symbolic.symbolic.controllers import LawOptions
from vrs_symbolic.symbolic.frames import (MOVING_SLOT_ROWS, admitted_reference_function, module_reference_function,
                                          net_force_reading)
from vrs_symbolic.symbolic.layouts import (ADMITTED_REFERENCE_STATE, FORCE, LINK_PARAMETERS, LINKED_PLANT_STATE, MEASUREMENT_NOISE, PLANT_STATE,
                                           REFERENCE_STATE, SPEED_PID_STATE, TORQUES, VRS_STATE)
from vrs_symbolic.symbolic.links import check_pairs, check_zero_parameters, link_forces_function, linked_plant_ode_function
from vrs_symbolic.symbolic.module import module_ode_function, zoh_integrator_function

__all__ = [
    "V_HOLD",
    "LOG_FIELDS",
    "MODULE_PERIOD_INPUTS",
    "MODULE_PERIOD_OUTPUTS",
    "SHARED_INPUTS",
    "LOSSES",
    "ABS_SMOOTHING_M",
    "plant_step_function",
    "vrs_step_function",
    "tracking_period_function",
    "module_period_function",
    "formation_step_function",
    "LINKED_STEP_INPUTS",
    "LINKED_STEP_OUTPUTS",
    "controller_period_function",
    "linked_plant_step_function",
    "linked_formation_step_function",
    "linked_trials_step_function",
    "reference_trajectory_function",
    "position_error_squared",
    "guarded_loss",
    "stage_cost_terms",
    "gauss_newton_residuals",
    "stage_cost_function",
]

V_HOLD = 1e-3  # below this reference speed th_r is held (atan2(0, 0) undefined), m/s
#: The per-period log of the module loop: name -> rows per module.
LOG_FIELDS = {"q_r": 3, "V_r": 2, "e": 3, "V_c": 2, "s": 2, "tau": 2, "tau_cmd": 2}
MODULE_PERIOD_INPUTS = ("X", "C", "R", "q_F", "V_F", "force", "noise", "slots", "gains", "model", "plant",
                        "admittance", "dt")
MODULE_PERIOD_OUTPUTS = ("X_next", "C_next", "R_next", *LOG_FIELDS)
LOSSES = ("squared", "abs")
ABS_SMOOTHING_M = 1e-3  # d of the smooth |e| of the "abs" loss, m


@functools.lru_cache(maxsize=None)
def plant_step_function(substeps: int) -> ca.Function:
    """``plant_step(x[5], u[2], p[13], dt) -> x_next[5]``: eqs (15)-(16) over one period, torques held."""
    return zoh_integrator_function(module_ode_function(), int(substeps), "plant_step")


@functools.lru_cache(maxsize=None)
def vrs_step_function(substeps: int, speed_cap: bool = False) -> ca.Function:
    """``vrs_closed_step``: ``ppc_pid_step`` followed by the VRS ODE over one period (ZOH).

    Inputs ``x[4]`` (VRS state), ``target[2]``, ``s_remaining``, ``pid_state[2]``,
    ``pursuit[n]``, ``dt`` (and ``speed_cap[2 + 2 N_PREVIEW]`` with ``speed_cap``, the
    formation-aware cap of eq (6), see ``ppc_pid_step``); outputs ``x_next``, ``pid_state_next``, ``accel``,
    ``delta``, ``omega_F``, ``v_set``.
    """
    ppc = pursuit.ppc_pid_step_function(speed_cap)
    zoh = zoh_integrator_function(pursuit.vrs_ode_function(), int(substeps), "vrs_zoh")
    x, target, s_rem = VRS_STATE.sym(ca.MX), ca.MX.sym("target", 2), ca.MX.sym("s_remaining")
    pid, p, dt = SPEED_PID_STATE.sym(ca.MX), ca.MX.sym("pursuit", PursuitGains.size()), ca.MX.sym("dt")
    xs = VRS_STATE.unpack(x)
    inputs, names = [x, target, s_rem, pid, p, dt], ["x", "target", "s_remaining", "pid_state", "pursuit", "dt"]
    cap = [ca.MX.sym("speed_cap", 2 + 2 * pursuit.N_PREVIEW)] if speed_cap else []
    o = ppc(q_F=xs.q, v_F=xs.v, target=target, s_remaining=s_rem, pid_state=pid, pursuit=p, dt=dt,
            **({"speed_cap": cap[0]} if speed_cap else {}))
    x_next = zoh(x=x, u=ca.vertcat(o["accel"], o["delta"]), dt=dt)["x_next"]
    return ca.Function(
        "vrs_closed_step_capped" if speed_cap else "vrs_closed_step", inputs + cap,
        [x_next, o["pid_state_next"], o["accel"], o["delta"], o["omega_F"], o["v_set"]],
        names + (["speed_cap"] if speed_cap else []),
        ["x_next", "pid_state_next", "accel", "delta", "omega_F", "v_set"],
    )


def _check_substeps(substeps) -> int:
    return integer(substeps, where="substeps", minimum=1)


def _check_options(options) -> LawOptions:
    if not isinstance(options, LawOptions):
        raise TypeError(f"options: expected a LawOptions, got {type(options).__name__}")
    return options


def tracking_period_function(options: LawOptions = LawOptions(), substeps: int = 100,
                             controller: ca.Function | None = None) -> ca.Function:
    """``tracking_period``: one module's controller and plant over one control period.

    Inputs: ``X[5]`` plant state (:data:`PLANT_STATE`), ``C[n_c]`` controller state (the
    strategy's ``state`` layout), ``q_r[3]``, ``V_r[2]`` (the module reference of this period),
    ``noise[5]`` (the measurement error of (x, y, th, v, omega): what the controller reads is X + noise), ``gains[n_p]`` (the strategy's parameter
    vector), ``model[13]`` (nominal, the controller's), ``plant[13]`` (the plant's), ``dt``.
    Outputs: ``X_next``, ``C_next``, ``V_c``, ``e``, ``s``, ``tau``, ``tau_cmd``.

    ``controller`` replaces the strategy's step Function by another of the same signature
    (e.g. the generated C wrapped as a ``casadi.Callback``).
    """
    options, substeps = _check_options(options), _check_substeps(substeps)
    if controller is None:
        return _tracking_period(options, substeps)
    return _build_tracking_period(options, substeps, controller)


@functools.lru_cache(maxsize=None)
def _tracking_period(options: LawOptions, substeps: int) -> ca.Function:
    return _build_tracking_period(options, substeps, options.controller_function())


def _build_tracking_period(options: LawOptions, substeps: int, ctrl: ca.Function) -> ca.Function:
    plant = plant_step_function(substeps)
    ctl = options.controller
    X, C = PLANT_STATE.sym(ca.MX), ctl.state.sym(ca.MX)
    q_r, V_r, noise = ca.MX.sym("q_r", 3), ca.MX.sym("V_r", 2), MEASUREMENT_NOISE.sym(ca.MX)
    gains, model = ctl.parameters.sym(ca.MX), ca.MX.sym("model", ModelParams.size())
    plant_p, dt = ca.MX.sym("plant", ModelParams.size()), ca.MX.sym("dt")
    x, n = PLANT_STATE.unpack(X), MEASUREMENT_NOISE.unpack(noise)
    q_meas, V_meas = x.q + n.q, x.V + n.V  # what the controller measures: the state plus its error
    tau, C_next, V_c, e, s, tau_cmd = ctrl(q_meas, V_meas, q_r, V_r, C, gains, model, dt)
    X_next = plant(X, tau, plant_p, dt)
    return ca.Function(
        f"tracking_period_{options.tag()}_s{substeps}",
        [X, C, q_r, V_r, noise, gains, model, plant_p, dt],
        [X_next, C_next, V_c, e, s, tau, tau_cmd],
        ["X", "C", "q_r", "V_r", "noise", "gains", "model", "plant", "dt"],
        ["X_next", "C_next", "V_c", "e", "s", "tau", "tau_cmd"],
    )


def module_period_function(options: LawOptions = LawOptions(), substeps: int = 100,
                           controller: ca.Function | None = None, moving_slots: bool = False) -> ca.Function:
    """``module_period``: one control period of one module, all state explicit.

    Inputs (:data:`MODULE_PERIOD_INPUTS`): ``X[5]``, ``C[n_c]``, ``R[2]`` (reference state: held
    th_r, admittance v_a), ``q_F[3]``, ``V_F[2]`` (VRS pose and (v_F, omega_F)), ``force[2]``
    (F_ext, phi), ``noise[5]`` (measurement error of X), ``slots[2]`` (l_i, th_iF), ``gains[n_p]``, ``model[13]``,
    ``plant[13]``, ``admittance[2]``, ``dt``.
    Outputs (:data:`MODULE_PERIOD_OUTPUTS`): ``X_next``, ``C_next``, ``R_next`` and the log of
    this period ``q_r``, ``V_r``, ``e``, ``V_c``, ``s``, ``tau``, ``tau_cmd``.
    ``controller``: as for :func:`tracking_period_function`.
    The ``force`` input goes through eq (9) in the ``"compensation"`` reading of
    ``module_reference``, whatever ``options.admittance`` says (that option is the linked
    loop's, :func:`controller_period_function`; the simulator feeds the unlinked loop F_ext = 0).
    ``moving_slots``: ``slots`` has the six rows of ``frames.MOVING_SLOT_ROWS`` (slot and its
    time derivatives: the full eq (8) and the moving slot's eq (12),
    ``module_reference_function(omega_r, moving_slots=True)``), the unlinked loop's slot
    schedule; off (default): the fixed-slot period, unchanged (a separate Function).
    """
    options, substeps = _check_options(options), _check_substeps(substeps)
    if not isinstance(moving_slots, bool):
        raise TypeError(f"moving_slots: expected True or False, got {moving_slots!r}")
    if controller is None:
        if moving_slots:
            return _module_period_moving(options, substeps)
        return _module_period(options, substeps)
    return _build_module_period(options, substeps, tracking_period_function(options, substeps, controller), moving_slots)


@functools.lru_cache(maxsize=None)
def _module_period(options: LawOptions, substeps: int) -> ca.Function:
    return _build_module_period(options, substeps, tracking_period_function(options, substeps))


@functools.lru_cache(maxsize=None)
def _module_period_moving(options: LawOptions, substeps: int) -> ca.Function:
    return _build_module_period(options, substeps, tracking_period_function(options, substeps), True)


def _build_module_period(options: LawOptions, substeps: int, tracking: ca.Function,
                         moving_slots: bool = False) -> ca.Function:
    ref = module_reference_function(options.omega_r, moving_slots)
    n_slot = len(MOVING_SLOT_ROWS) if moving_slots else 2
    ctl = options.controller
    X, C, R = PLANT_STATE.sym(ca.MX), ctl.state.sym(ca.MX), REFERENCE_STATE.sym(ca.MX)
    q_F, V_F = ca.MX.sym("q_F", 3), ca.MX.sym("V_F", 2)
    force, noise, slot = FORCE.sym(ca.MX), MEASUREMENT_NOISE.sym(ca.MX), ca.MX.sym("slots", n_slot)
    gains, model = ctl.parameters.sym(ca.MX), ca.MX.sym("model", ModelParams.size())
    plant_p, adm, dt = ca.MX.sym("plant", ModelParams.size()), ca.MX.sym("admittance", AdmittanceParams.size()), ca.MX.sym("dt")
    r = ref(q_F=q_F, V_F=V_F, slot=slot, force=force, ref_state=R, admittance=adm, dt=dt, v_hold=V_HOLD)
    q_r, V_r, R_next = r["q_r"], r["V_r"], r["ref_state_next"]
    t = tracking(X=X, C=C, q_r=q_r, V_r=V_r, noise=noise, gains=gains, model=model, plant=plant_p, dt=dt)
    X_next, C_next, V_c, e, s, tau, tau_cmd = (t[k] for k in ("X_next", "C_next", "V_c", "e", "s", "tau", "tau_cmd"))
    return ca.Function(
        f"module_period_{options.tag()}" + ("_moving" if moving_slots else "") + f"_s{substeps}",
        [X, C, R, q_F, V_F, force, noise, slot, gains, model, plant_p, adm, dt],
        [X_next, C_next, R_next, q_r, V_r, e, V_c, s, tau, tau_cmd],
        list(MODULE_PERIOD_INPUTS), list(MODULE_PERIOD_OUTPUTS),
    )


#: Inputs of the module period that every module of a formation shares (one column).
SHARED_INPUTS = ("q_F", "V_F", "gains", "model", "admittance", "dt")


def formation_step_function(n_modules: int, options: LawOptions = LawOptions(), substeps: int = 100,
                            period: ca.Function | None = None, moving_slots: bool = False) -> ca.Function:
    """``formation_step``: :func:`module_period_function` mapped over ``n_modules`` modules.

    The inputs of :data:`SHARED_INPUTS` (``q_F``, ``V_F``, ``gains``, ``model``,
    ``admittance``, ``dt``) are one column shared by the modules; every other input and every
    output has one column per module (``X[5xN]``, ``C[n_c x N]``, ``plant[13xN]`` ...).
    ``period`` replaces the symbolic module period, e.g. by its compiled copy, so that one
    compiled Function serves every formation size. ``moving_slots``: the moving-slot period
    (``slots[6xN]``, see :func:`module_period_function`) when ``period`` is not given.
    """
    N = integer(n_modules, where="n_modules", minimum=1)
    period = module_period_function(options, substeps, moving_slots=moving_slots) if period is None else period
    mapped = period.map(f"{period.name()}_map{N}", "serial", N, [], [])
    ins = [ca.MX.sym(name, period.size1_in(i), 1 if name in SHARED_INPUTS else N)
           for i, name in enumerate(MODULE_PERIOD_INPUTS)]
    return ca.Function(f"formation_step_n{N}", ins, mapped(*ins), list(MODULE_PERIOD_INPUTS),
                       list(MODULE_PERIOD_OUTPUTS))


#: Inputs of the linked formation step (one column per module unless in LINKED_SHARED_INPUTS).
LINKED_STEP_INPUTS = ("X", "C", "R", "q_F", "V_F", "force_noise", "noise", "slots", "gains", "model", "plant",
                      "admittance", "admittance_on", "links", "dt")
LINKED_SHARED_INPUTS = ("q_F", "V_F", "gains", "model", "admittance", "admittance_on", "dt")
#: Outputs: the module period's, then the sensed (F_ext, phi) per module and, per link, the
#: connector force on module a (world) and the separation d of its attachment points, at t_k.
LINKED_STEP_OUTPUTS = ("X_next", "C_next", "R_next", *LOG_FIELDS, "force", "link_force", "link_separation")
CONTROLLER_PERIOD_INPUTS = ("X", "C", "R", "q_F", "V_F", "force", "noise", "slots", "gains", "model", "admittance", "dt")
CONTROLLER_PERIOD_OUTPUTS = ("C_next", "R_next", *LOG_FIELDS)


def controller_period_function(options: LawOptions = LawOptions(), controller: ca.Function | None = None,
                               moving_slots: bool = False) -> ca.Function:
    """``controller_period``: one module's reference (eqs (1)-(14) with the admittance eqs (9)-(10)) and controller.

    The module period without the plant: inputs :data:`CONTROLLER_PERIOD_INPUTS` (``R[4]``:
    :data:`ADMITTED_REFERENCE_STATE`; ``force`` is
    the measured (F_ext, phi) of this module, phi in the world frame), outputs ``C_next``,
    ``R_next`` and the log of :data:`LOG_FIELDS` (its ``tau`` is held over the period). The eq (9)
    reading is ``options.admittance``. ``controller``: as for :func:`tracking_period_function`.
    ``moving_slots``: ``slots`` has the six rows of ``frames.MOVING_SLOT_ROWS`` (slot and its
    time derivatives, the full eq (8)); off (default): the fixed-slot period, unchanged.
    """
    options = _check_options(options)
    if not isinstance(moving_slots, bool):
        raise TypeError(f"moving_slots: expected True or False, got {moving_slots!r}")
    if controller is None:
        return _controller_period(options, moving_slots)
    return _build_controller_period(options, controller, moving_slots)


@functools.lru_cache(maxsize=None)
def _controller_period(options: LawOptions, moving_slots: bool = False) -> ca.Function:
    return _build_controller_period(options, options.controller_function(), moving_slots)


def _build_controller_period(options: LawOptions, ctrl: ca.Function, moving_slots: bool = False) -> ca.Function:
    ref = admitted_reference_function(options.omega_r, options.admittance, moving_slots)
    n_slot = len(MOVING_SLOT_ROWS) if moving_slots else 2
    ctl = options.controller
    X, C, R = PLANT_STATE.sym(ca.MX), ctl.state.sym(ca.MX), ADMITTED_REFERENCE_STATE.sym(ca.MX)
    q_F, V_F = ca.MX.sym("q_F", 3), ca.MX.sym("V_F", 2)
    force, noise, slot = FORCE.sym(ca.MX), MEASUREMENT_NOISE.sym(ca.MX), ca.MX.sym("slots", n_slot)
    gains, model = ctl.parameters.sym(ca.MX), ca.MX.sym("model", ModelParams.size())
    adm, dt = ca.MX.sym("admittance", AdmittanceParams.size()), ca.MX.sym("dt")
    x, n = PLANT_STATE.unpack(X), MEASUREMENT_NOISE.unpack(noise)
    q_meas, V_meas = x.q + n.q, x.V + n.V  # what the controller measures: the state plus its error
    th_meas = q_meas[PLANT_STATE.index("th")]
    v_world = ca.vertcat(V_meas[0] * ca.cos(th_meas), V_meas[0] * ca.sin(th_meas))
    r = ref(q_F=q_F, V_F=V_F, slot=slot, force=force, ref_state=R, V_module=v_world, admittance=adm, dt=dt, v_hold=V_HOLD)
    q_r, V_r, R_next = r["q_r"], r["V_r"], r["ref_state_next"]
    tau, C_next, V_c, e, s, tau_cmd = ctrl(q_meas, V_meas, q_r, V_r, C, gains, model, dt)
    return ca.Function(
        f"controller_period_{options.tag()}_{options.admittance}" + ("_moving" if moving_slots else ""),
        [X, C, R, q_F, V_F, force, noise, slot, gains, model, adm, dt],
        [C_next, R_next, q_r, V_r, e, V_c, s, tau, tau_cmd],
        list(CONTROLLER_PERIOD_INPUTS), list(CONTROLLER_PERIOD_OUTPUTS),
    )


@functools.lru_cache(maxsize=None)
def linked_plant_step_function(n_modules: int, pairs, substeps: int, zero_parameters=()) -> ca.Function:
    """``linked_plant_step(x[6N], tau[2N], p[13N+9L], dt) -> x_next[6N]``: the linked plant over one period.

    :func:`~vrs_symbolic.symbolic.links.linked_plant_ode_function` integrated with the torques
    held, ``substeps`` RK4 steps (explicit: at the shipped stiffness the fastest link mode is
    far inside RK4's stability region at 1 kHz, see :mod:`vrs_symbolic.symbolic.links`).
    ``zero_parameters``: link parameters folded in as zero (structure, see
    :func:`~vrs_symbolic.symbolic.links.check_zero_parameters`).
    """
    pairs = check_pairs(n_modules, pairs)
    zero_parameters = check_zero_parameters(len(pairs), zero_parameters)
    return zoh_integrator_function(linked_plant_ode_function(int(n_modules), pairs, zero_parameters),
                                   _check_substeps(substeps), f"linked_plant_step_n{int(n_modules)}_l{len(pairs)}")


def linked_formation_step_function(n_modules: int, pairs, options: LawOptions = LawOptions(),
                                   substeps: int = 100, controller: ca.Function | None = None,
                                   zero_parameters=(), moving_slots: bool = False) -> ca.Function:
    """``linked_formation_step``: one control period of N linked modules, all state explicit.

    1. Sensing at t_k: each module measures the sum of its connector forces (world frame,
       ``link_forces``) plus ``force_noise[2xN]`` (N, world components): F_ext = |.|,
       phi = its direction. The admittance sees ``admittance_on * F_ext`` (the on/off switch:
       0 gives exactly the unlinked reference).
    2. Each module's :func:`controller_period_function` (mapped over the modules).
    3. The linked plant of all modules and links over the period (:func:`linked_plant_step_function`).

    Inputs :data:`LINKED_STEP_INPUTS` (``X[6xN]``: :data:`LINKED_PLANT_STATE`, the plant state
    with the lateral slip velocity; ``R[4xN]``: :data:`ADMITTED_REFERENCE_STATE`; ``links[9xL]``: ``LINK_PARAMETERS`` columns; the rest as
    :func:`formation_step_function`); outputs :data:`LINKED_STEP_OUTPUTS`. ``pairs`` (the
    (a, b) module indices of each link) is structure, baked into the graph like ``n_modules``.
    ``controller``: replaces the strategy's step Function in every module (as for
    :func:`tracking_period_function`, e.g. the generated C). ``zero_parameters``: link
    parameters folded into the plant as zero (structure like ``pairs``, see
    :func:`~vrs_symbolic.symbolic.links.check_zero_parameters`; the sensing reads them all).
    ``moving_slots``: ``slots[6xN]``, the moving slots of ``frames.MOVING_SLOT_ROWS`` (see
    :func:`controller_period_function`); off (default): ``slots[2xN]``, the graph of fixed slots.
    """
    pairs = check_pairs(n_modules, pairs)
    zero_parameters = check_zero_parameters(len(pairs), zero_parameters)
    options, substeps = _check_options(options), _check_substeps(substeps)
    if not isinstance(moving_slots, bool):
        raise TypeError(f"moving_slots: expected True or False, got {moving_slots!r}")
    if controller is None:
        if moving_slots:
            return _linked_formation_step_moving(int(n_modules), pairs, options, substeps, zero_parameters)
        return _linked_formation_step(int(n_modules), pairs, options, substeps, zero_parameters)
    return _build_linked_formation_step(int(n_modules), pairs, options, substeps,
                                        controller_period_function(options, controller, moving_slots), zero_parameters)


@functools.lru_cache(maxsize=None)
def _linked_formation_step(N: int, pairs, options: LawOptions, substeps: int, zero_parameters) -> ca.Function:
    return _build_linked_formation_step(N, pairs, options, substeps, controller_period_function(options),
                                        zero_parameters)


@functools.lru_cache(maxsize=None)
def _linked_formation_step_moving(N: int, pairs, options: LawOptions, substeps: int, zero_parameters) -> ca.Function:
    return _build_linked_formation_step(N, pairs, options, substeps, controller_period_function(options, None, True),
                                        zero_parameters)


def _build_linked_formation_step(N: int, pairs, options: LawOptions, substeps: int, period: ca.Function,
                                 zero_parameters) -> ca.Function:
    L = len(pairs)
    ctl = options.controller
    mapped = period.map(f"{period.name()}_map{N}", "serial", N, [], [])
    sensed = link_forces_function(N, pairs)
    plant = linked_plant_step_function(N, pairs, substeps, zero_parameters)
    X, C, R = LINKED_PLANT_STATE.sym(ca.MX, N), ctl.state.sym(ca.MX, N), ADMITTED_REFERENCE_STATE.sym(ca.MX, N)
    q_F, V_F = ca.MX.sym("q_F", 3), ca.MX.sym("V_F", 2)
    n_slot = period.size1_in(CONTROLLER_PERIOD_INPUTS.index("slots"))  # 2, or 6 with moving slots
    force_noise, noise, slots = ca.MX.sym("force_noise", 2, N), MEASUREMENT_NOISE.sym(ca.MX, N), ca.MX.sym("slots", n_slot, N)
    gains, model = ctl.parameters.sym(ca.MX), ca.MX.sym("model", ModelParams.size())
    plant_p, adm = ca.MX.sym("plant", ModelParams.size(), N), ca.MX.sym("admittance", AdmittanceParams.size())
    adm_on, links, dt = ca.MX.sym("admittance_on"), LINK_PARAMETERS.sym(ca.MX, L), ca.MX.sym("dt")
    sensed_links = sensed(X=X, links=links)
    link_force, link_sep, net = sensed_links["force"], sensed_links["separation"], sensed_links["net"]
    measured = net + force_noise
    F_ext, phi = net_force_reading(measured)
    period_out = mapped.call(dict(zip(CONTROLLER_PERIOD_INPUTS, (
        X[LINKED_PLANT_STATE.slice("plant"), :], C, R, q_F, V_F, ca.vertcat(adm_on * F_ext, phi), noise, slots, gains,
        model, adm, dt))))
    C_next, R_next = period_out["C_next"], period_out["R_next"]
    log = [period_out[name] for name in LOG_FIELDS]
    tau = period_out["tau"]
    x_next = plant(ca.vec(X), ca.vec(tau), ca.vertcat(ca.vec(plant_p), ca.vec(links)), dt)
    X_next = ca.reshape(x_next, LINKED_PLANT_STATE.size, N)
    ins = [X, C, R, q_F, V_F, force_noise, noise, slots, gains, model, plant_p, adm, adm_on, links, dt]
    outs = [X_next, C_next, R_next, *log, ca.vertcat(F_ext, phi), link_force, link_sep]
    # the link structure, short and file-name safe
    structure = hashlib.sha256(repr((pairs, zero_parameters) if zero_parameters else pairs).encode()).hexdigest()[:8]
    moving = "_moving" if n_slot != 2 else ""
    return ca.Function(f"linked_step_{options.tag()}_{options.admittance}{moving}_n{N}_l{L}_{structure}_s{substeps}", ins, outs,
                       list(LINKED_STEP_INPUTS), list(LINKED_STEP_OUTPUTS))


def linked_trials_step_function(step: ca.Function, n_trials: int) -> ca.Function:
    """``step`` (a :func:`linked_formation_step_function`, or its compiled copy) mapped over
    ``n_trials`` independent formations side by side.

    The inputs of :data:`LINKED_SHARED_INPUTS` (the VRS motion, gains, nominal model,
    admittance, its switch, dt) stay one column shared by every trial; every other input and
    every output is the trials' own blocks side by side, trial-major (``X[6 x N T]``: columns
    t N .. t N + N - 1 are trial t's modules; ``links[9 x L T]``; ``plant[13 x N T]``). Each
    trial is the same ``step`` on its own columns, so a trial's numbers are its single run's.
    """
    T = integer(n_trials, where="n_trials", minimum=1)
    if [step.name_in(i) for i in range(step.n_in())] != list(LINKED_STEP_INPUTS):
        raise ValueError(f"step: expected a linked formation step with inputs {LINKED_STEP_INPUTS}, got {step.name()!r}")
    if T == 1:
        return step
    shared = [LINKED_STEP_INPUTS.index(name) for name in LINKED_SHARED_INPUTS]
    return step.map(f"{step.name()}_trials{T}", "serial", T, shared, [])


@functools.lru_cache(maxsize=None)
def reference_trajectory_function(omega_r: str, n_modules: int, n_steps: int) -> ca.Function:
    """``(R0[2N], q_F[3xK], V_F[2xK], slots[2xN], admittance, dt) -> (q_r[3NxK], V_r[2NxK])``.

    ``module_reference`` (eqs (7)-(14)) mapped over the modules and accumulated over the
    steps, with no coupling force: the module references of a run, exactly as the module
    period computes them (they do not depend on the module gains).
    """
    N = int(n_modules)
    refN = module_reference_function(omega_r).map(N)
    R = ca.MX.sym("R", REFERENCE_STATE.size * N)
    q_F, V_F, slots = ca.MX.sym("q_F", 3), ca.MX.sym("V_F", 2), ca.MX.sym("slots", 2, N)
    adm, dt = ca.MX.sym("admittance", AdmittanceParams.size()), ca.MX.sym("dt")
    no_force = ca.MX.zeros(FORCE.size, N)
    q_r, V_r, R_next = refN(q_F, V_F, slots, no_force, ca.reshape(R, REFERENCE_STATE.size, N), adm, dt, V_HOLD)
    step = ca.Function("reference_step", [R, q_F, V_F, slots, adm, dt], [ca.vec(R_next), ca.vec(q_r), ca.vec(V_r)])
    acc = step.mapaccum("reference_trajectory", int(n_steps))
    R0, qF, VF = ca.MX.sym("R0", REFERENCE_STATE.size * N), ca.MX.sym("q_F", 3, n_steps), ca.MX.sym("V_F", 2, n_steps)
    _, qr, Vr = acc(R0, qF, VF, slots, adm, dt)
    return ca.Function("reference_trajectory", [R0, qF, VF, slots, adm, dt], [qr, Vr],
                       ["R0", "q_F", "V_F", "slots", "admittance", "dt"], ["q_r", "V_r"])


# --------------------------------------------------------------------------------------------
# cost integrands (the tuner's objective; module doc of vrs_symbolic.tune.objective)
# --------------------------------------------------------------------------------------------


def position_error_squared(X, q_r):
    """(1 x N) |p_i - p_i^d|^2 at t_k from the plant states and the references (columns)."""
    d = X[PLANT_STATE.slice("p"), :] - q_r[0:2, :]
    return ca.sum1(d**2), d


def guarded_loss(err2, error_cap, loss: str):
    """rho(e) of the tuner and d rho / d(e^2), from e^2 (elementwise).

    ``"squared"``: rho = c^2 log(1 + e^2/c^2); ``"abs"``: rho = c log(1 + |e|_d / c) with the
    smooth |e|_d = sqrt(e^2 + d^2) - d, d = :data:`ABS_SMOOTHING_M`.
    """
    c = error_cap
    if loss == "squared":
        return c**2 * ca.log1p(err2 / c**2), 1 / (1 + err2 / c**2)
    if loss == "abs":
        root = ca.sqrt(err2 + ABS_SMOOTHING_M**2)
        return c * ca.log1p((root - ABS_SMOOTHING_M) / c), 1 / (1 + (root - ABS_SMOOTHING_M) / c) / (2 * root)
    raise ValueError(f"loss: expected one of {LOSSES}, got {loss!r}")


def stage_cost_terms(rho, tau, tau_prev, w, w_rate, loss_par, tau_max, dt, n_modules: int):
    """(3x1) the tracking, effort and rate terms of one control step (``loss_par = (c, w_effort, w_rate)``).

    tracking = w mean_i rho_i; effort = w w_effort mean_i |tau_i|^2 / (2 tau_max^2);
    rate = w_rate w_rate' mean_i |tau_i - tau_prev_i|^2 / (2 (tau_max dt)^2).
    """
    N = n_modules
    w_eff, w_rt = loss_par[1], loss_par[2]
    dtau = tau - tau_prev
    return ca.vertcat(w * ca.sum2(rho) / N,
                      w * w_eff * ca.sum2(ca.sum1(tau**2)) / (2 * tau_max**2 * N),
                      w_rate * w_rt * ca.sum2(ca.sum1(dtau**2)) / (2 * (tau_max * dt) ** 2 * N))


def gauss_newton_residuals(d, drho, tau, tau_prev, w, w_rate, loss_par, tau_max, dt, n_modules: int):
    """Residuals r = (p - p^d, tau, tau - tau_prev) (6N) and weights W with dJ = r^T W dr."""
    N = n_modules
    w_eff, w_rt = loss_par[1], loss_par[2]
    residual = ca.vec(ca.vertcat(d, tau, tau - tau_prev))
    weight = ca.vec(ca.vertcat(ca.repmat(2 * w * drho / N, 2, 1),
                               ca.repmat(w * w_eff / (tau_max**2 * N), 2, N),
                               ca.repmat(w_rate * w_rt / ((tau_max * dt) ** 2 * N), 2, N)))
    return residual, weight


@functools.lru_cache(maxsize=None)
def stage_cost_function(n_modules: int, loss: str) -> ca.Function:
    """``stage_cost(X[5xN], q_r[3xN], tau[2xN], tau_prev[2xN], w, w_rate, loss_par[3], tau_max, dt) -> terms[3]``.

    The cost integrand of one step as a Function, for evaluating the objective on a simulated
    run (``vrs_symbolic.tune.objective.exact_case_cost``): the same expressions as the unrolled loop.
    """
    N = int(n_modules)
    X, q_r = ca.SX.sym("X", PLANT_STATE.size, N), ca.SX.sym("q_r", 3, N)
    tau, tau_prev = ca.SX.sym("tau", TORQUES.size, N), ca.SX.sym("tau_prev", TORQUES.size, N)
    w, w_rate, loss_par, tau_max, dt = (ca.SX.sym("w"), ca.SX.sym("w_rate"), ca.SX.sym("loss_par", 3),
                                        ca.SX.sym("tau_max"), ca.SX.sym("dt"))
    err2, _ = position_error_squared(X, q_r)
    rho, _ = guarded_loss(err2, loss_par[0], loss)
    terms = stage_cost_terms(rho, tau, tau_prev, w, w_rate, loss_par, tau_max, dt, N)
    return ca.Function(f"stage_cost_n{N}_{loss}", [X, q_r, tau, tau_prev, w, w_rate, loss_par, tau_max, dt], [terms],
                       ["X", "q_r", "tau", "tau_prev", "w", "w_rate", "loss_par", "tau_max", "dt"], ["terms"])
