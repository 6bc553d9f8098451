"""The closed loop unrolled over K control periods, built from the period Functions of loop.py.

The tuner minimises a cost of the trajectory of the loop that runs: :func:`unrolled_function`
takes the formation's period Function that the simulator steps --
:func:`~vrs_symbolic.symbolic.loop.linked_formation_step_function` (the connector forces
sensed at t_k, the admittance eqs (9)-(10), the controllers, one plant of all modules and
links) when the formation has links, :func:`~vrs_symbolic.symbolic.loop.formation_step_function`
(independent modules, no coupling force) otherwise -- and accumulates it over K periods with
``mapaccum`` (single shooting). The module references are computed inside the loop, from the
VRS motion, as the period computes them; the tuned controller parameters are symbolic inputs,
so the same loop carries the forward sensitivities of the tuned entries (the exact gradient
and a Gauss-Newton Hessian in one pass). Nothing numeric is baked in: ``options`` (with its
``sign_width``, the tuner's smooth surrogate of sgn) and ``substeps`` are structure, like the
number of modules and the link pairs.

The state carried from period to period, per module (one column each), is the period's own
``X`` (plant state; linked: :data:`~vrs_symbolic.symbolic.layouts.LINKED_PLANT_STATE`),
``C`` (the controller's state, ``options.controller.state``), ``R`` (the reference state;
linked: :data:`~vrs_symbolic.symbolic.layouts.ADMITTED_REFERENCE_STATE`) and the previous
applied torque (for the torque-rate term, zero before the first period).

The cost integrand of period k is :func:`~vrs_symbolic.symbolic.loop.stage_cost_terms` of the
plant position at t_k against the reference of period k, the applied torque of period k and
the previous one (the expressions that ``stage_cost_function`` evaluates on a simulated run).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from vrs_symbolic.param_blocks import AdmittanceParams, ModelParams
from vrs_symbolic.symbolic.controllers import LawOptions
from vrs_symbolic.symbolic.layouts import (ADMITTED_REFERENCE_STATE, FORCE, LINK_PARAMETERS, LINKED_PLANT_STATE,
                                           MEASUREMENT_NOISE, PLANT_STATE, REFERENCE_STATE, TORQUES)
from vrs_symbolic.symbolic.links import check_pairs, check_zero_parameters
from vrs_symbolic.symbolic.loop import (LOSSES, formation_step_function, gauss_newton_residuals, guarded_loss,
                                        linked_formation_step_function, position_error_squared, stage_cost_terms)

__all__ = ["UNROLLED_INPUTS", "LINKED_UNROLLED_INPUTS", "UNROLLED_COST_OUTPUTS", "UNROLLED_GN_OUTPUTS",
           "unrolled_state_layouts", "unrolled_function"]

#: Inputs of both unrolled Functions (unlinked): the tuned entries ``g``, the whole controller
#: parameter vector ``gains`` (its tuned entries are replaced by ``g``), the start ``X0, C0, R0``,
#: the data of each period (K columns), then the constants.
UNROLLED_INPUTS = ("g", "gains", "X0", "C0", "R0", "q_F", "V_F", "noise", "plant", "w", "w_rate",
                   "slots", "model", "admittance", "dt", "loss_par")
#: Linked: also the sensed-force noise of each period, the admittance switch and the links.
LINKED_UNROLLED_INPUTS = ("g", "gains", "X0", "C0", "R0", "q_F", "V_F", "noise", "plant", "force_noise", "w",
                          "w_rate", "slots", "model", "admittance", "admittance_on", "links", "dt", "loss_par")
#: Outputs of the cost Function: J, its (tracking, effort, rate) terms, the plant states at the
#: control instants t_0 .. t_K-1 (5N x K, module-major) and the applied torques (2N x K).
UNROLLED_COST_OUTPUTS = ("J", "terms", "X", "tau")
#: Outputs of the sensitivity Function (one more input, ``keep[1xK]``).
UNROLLED_GN_OUTPUTS = ("J", "grad", "H")

_PER_PERIOD = ("q_F", "V_F", "noise", "plant", "force_noise", "w", "w_rate")


def unrolled_state_layouts(options: LawOptions, linked: bool):
    """(plant, controller, reference) layouts of one module's state in the unrolled loop."""
    return ((LINKED_PLANT_STATE if linked else PLANT_STATE), options.controller.state,
            (ADMITTED_REFERENCE_STATE if linked else REFERENCE_STATE))


def _check(n_modules, n_steps, tuned, options, substeps, loss):
    for name, value in (("n_modules", n_modules), ("n_steps", n_steps), ("substeps", substeps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name}: expected a whole number >= 1, got {value!r}")
    if not isinstance(options, LawOptions):
        raise TypeError(f"options: expected a LawOptions, got {type(options).__name__}")
    n_p = options.controller.parameters.size
    if (not isinstance(tuned, tuple) or not tuned or len(set(tuned)) != len(tuned)
            or not all(isinstance(i, (int, np.integer)) and 0 <= i < n_p for i in tuned)):
        raise ValueError(f"tuned: expected a non-empty tuple of distinct positions in the controller's parameter "
                         f"vector (0..{n_p - 1}: {list(options.controller.parameters.entries)}), got {tuned!r}")
    if loss not in LOSSES:
        raise ValueError(f"loss: expected one of {LOSSES}, got {loss!r}")


@functools.lru_cache(maxsize=None)
def unrolled_function(n_modules: int, n_steps: int, tuned: tuple, options: LawOptions = LawOptions(),
                      substeps: int = 100, loss: str = "squared", pairs=None,
                      zero_parameters=()) -> tuple[ca.Function, ca.Function]:
    """The closed loop of N modules unrolled over K periods, as two Functions of the tuned gains.

    Parameters
    ----------
    n_modules, n_steps : int
        N modules, K control periods.
    tuned : tuple of int
        Positions of the tuned entries in the controller's parameter vector
        (``options.controller.parameters``).
    options : LawOptions
        The loop's law options, as the simulator runs them (rate-aware switches merged; a
        ``sign_width`` for the smooth sgn of the gradients, None for the exact law).
    substeps : int
        Plant RK4 substeps per control period.
    loss : {"squared", "abs"}
        The tracking loss (:func:`~vrs_symbolic.symbolic.loop.guarded_loss`).
    pairs : tuple of (int, int) or None
        The (a, b) module indices of each link: the linked formation step; None: the
        independent modules.
    zero_parameters : tuple
        Link parameters folded in as zero (as for ``linked_formation_step_function``).

    Returns
    -------
    cost : casadi.Function
        Inputs :data:`UNROLLED_INPUTS` (linked: :data:`LINKED_UNROLLED_INPUTS`): ``g[n]``,
        ``gains[n_p]``, ``X0``, ``C0``, ``R0`` (one column per module, the layouts of
        :func:`unrolled_state_layouts`), per period ``q_F[3xK]``, ``V_F[2xK]``,
        ``noise[5NxK]``, ``plant[13NxK]`` (``force_noise[2NxK]``), ``w[1xK]``, ``w_rate[1xK]``,
        then ``slots[2xN]``, ``model[13]``, ``admittance[2]`` (``admittance_on``,
        ``links[9xL]``), ``dt``, ``loss_par[3] = (error_cap_m, w_effort, w_rate)``. Outputs
        :data:`UNROLLED_COST_OUTPUTS`.
    gauss_newton : casadi.Function
        The same inputs and ``keep[1xK]`` (the factor of the sensitivities after each period:
        all ones is the exact gradient, a zero ends a window); outputs ``J``, ``grad[n]``
        (dJ/dg) and ``H[nxn]``, the Gauss-Newton Hessian of the residuals (position error,
        torque, torque change), from one forward sensitivity sweep with n directions fused into
        the loop.
    """
    _check(n_modules, n_steps, tuned, options, substeps, loss)
    N, K, n = int(n_modules), int(n_steps), len(tuned)
    linked = pairs is not None
    if linked:
        pairs = check_pairs(N, pairs)
        zero_parameters = check_zero_parameters(len(pairs), zero_parameters)
        period = linked_formation_step_function(N, pairs, options, int(substeps), zero_parameters=zero_parameters)
    else:
        period = formation_step_function(N, options, int(substeps))
    x_layout, c_layout, r_layout = unrolled_state_layouts(options, linked)
    blocks = (x_layout.size, c_layout.size, r_layout.size, TORQUES.size)
    ns = sum(blocks) * N
    n_p = options.controller.parameters.size
    L = len(pairs) if linked else 0

    # ---- one period: the formation's period Function and the cost integrand of t_k ----------
    x = ca.MX.sym("x", ns)
    X, C, R, tau_prev = (ca.reshape(part, rows, N) for part, rows in
                         zip(ca.vertsplit(x, [int(o) for o in np.cumsum((0,) + tuple(b * N for b in blocks))]), blocks, strict=True))
    data = {"q_F": ca.MX.sym("q_F", 3), "V_F": ca.MX.sym("V_F", 2),
            "noise": ca.MX.sym("noise", MEASUREMENT_NOISE.size * N), "plant": ca.MX.sym("plant", ModelParams.size() * N),
            "w": ca.MX.sym("w"), "w_rate": ca.MX.sym("w_rate")}
    consts = {"gains": ca.MX.sym("gains", n_p), "slots": ca.MX.sym("slots", 2, N),
              "model": ca.MX.sym("model", ModelParams.size()), "admittance": ca.MX.sym("admittance", AdmittanceParams.size()),
              "dt": ca.MX.sym("dt"), "loss_par": ca.MX.sym("loss_par", 3)}
    if linked:
        data["force_noise"] = ca.MX.sym("force_noise", 2 * N)
        consts["admittance_on"] = ca.MX.sym("admittance_on")
        consts["links"] = LINK_PARAMETERS.sym(ca.MX, L)
    data_names = [k for k in _PER_PERIOD if k in data]
    const_names = [k for k in ("gains", "slots", "model", "admittance", "admittance_on", "links", "dt", "loss_par")
                   if k in consts]
    model, dt, loss_par = consts["model"], consts["dt"], consts["loss_par"]
    tau_max = model[ModelParams.layout().index("tau_max")]
    X_plant = X[x_layout.slice("plant"), :] if linked else X

    def run_period(gains):
        """The period with these controller parameters: next state, applied torque, reference at t_k."""
        args = {"X": X, "C": C, "R": R, "q_F": data["q_F"], "V_F": data["V_F"],
                "noise": ca.reshape(data["noise"], MEASUREMENT_NOISE.size, N), "slots": consts["slots"],
                "gains": gains, "model": model, "plant": ca.reshape(data["plant"], ModelParams.size(), N),
                "admittance": consts["admittance"], "dt": dt}
        if linked:
            args.update(force_noise=ca.reshape(data["force_noise"], 2, N), admittance_on=consts["admittance_on"],
                        links=consts["links"])
        else:
            args["force"] = ca.MX.zeros(FORCE.size, N)  # independent modules sense no coupling force (as simulated)
        out = period.call(args)
        x_next = ca.vertcat(ca.vec(out["X_next"]), ca.vec(out["C_next"]), ca.vec(out["R_next"]), ca.vec(out["tau"]))
        return x_next, out["tau"], out["q_r"]

    def merged(tuned_values, all_values):
        """The controller parameter vector with the tuned entries replaced."""
        parts = [all_values[i] for i in range(n_p)]
        for j, i in enumerate(tuned):
            parts[int(i)] = tuned_values[j]
        return ca.vertcat(*parts)

    x_next, tau, q_r = run_period(consts["gains"])
    err2, d = position_error_squared(X_plant, q_r)  # p_i(t_k) - p_i^d(t_k), as ModuleTrajectory.position_error
    rho, drho = guarded_loss(err2, loss_par[0], loss)
    w, w_rate = data["w"], data["w_rate"]
    terms = stage_cost_terms(rho, tau, tau_prev, w, w_rate, loss_par, tau_max, dt, N)
    step_ins = [x] + [data[k] for k in data_names] + [consts[k] for k in const_names]
    step = ca.Function("unrolled_step", step_ins, [x_next, terms, ca.vec(X_plant), ca.vec(tau)])
    unrolled = step.mapaccum("unrolled_loop", K)

    # ---- the K periods: the start, the data of each period, the tuned entries ---------------
    g_t = ca.MX.sym("g", n)
    start = {"X0": ca.MX.sym("X0", x_layout.size, N), "C0": ca.MX.sym("C0", c_layout.size, N),
             "R0": ca.MX.sym("R0", r_layout.size, N)}
    x0 = ca.vertcat(ca.vec(start["X0"]), ca.vec(start["C0"]), ca.vec(start["R0"]), ca.MX.zeros(TORQUES.size * N))
    series = {k: ca.MX.sym(k, data[k].size1(), K) for k in data_names}
    fixed = {k: ca.MX.sym(k, consts[k].size1(), consts[k].size2()) for k in const_names}
    full_gains = merged(g_t, fixed["gains"])
    call_consts = [full_gains if k == "gains" else fixed[k] for k in const_names]
    _, terms_all, X_all, tau_all = unrolled(x0, *[series[k] for k in data_names], *call_consts)
    terms_sum = ca.sum2(terms_all)
    names = list(LINKED_UNROLLED_INPUTS if linked else UNROLLED_INPUTS)
    symbols = {"g": g_t, **start, **series, **fixed}
    args = [symbols[k] for k in names]
    # the linked step's name carries its options, links and substeps; the mapped module period's only N
    loop_tag = period.name() if linked else f"{options.tag()}_n{N}_s{int(substeps)}"
    tag = f"{loop_tag}_k{K}_{loss}_p{'x'.join(str(int(i)) for i in tuned)}"
    cost = ca.Function(f"unrolled_cost_{tag}", args, [ca.sum1(terms_sum), terms_sum, X_all, tau_all],
                       names, list(UNROLLED_COST_OUTPUTS))

    # ---- forward sensitivities fused into the same loop --------------------------------------
    # The state carries S = dx/dg (ns x n), propagated by the period's forward derivative along
    # [S; I] (one pass, n directions), and the accumulators (J, grad, H). Residuals r_k with
    # weights W_k give dJ = sum r^T W dr exactly and the Gauss-Newton H = sum dr^T W dr.
    # (casadi's own forward mode of the mapaccum does the same in about twice the time.)
    g_step = ca.MX.sym("g", n)
    S = ca.MX.sym("S", ns, n)
    acc = ca.MX.sym("acc", 1 + n + n * n)
    x_next_s, tau_s, q_r_s = run_period(merged(g_step, consts["gains"]))
    err2_s, d_s = position_error_squared(X_plant, q_r_s)
    rho_s, drho_s = guarded_loss(err2_s, loss_par[0], loss)
    residual, weight = gauss_newton_residuals(d_s, drho_s, tau_s, tau_prev, w, w_rate, loss_par, tau_max, dt, N)
    terms_s = stage_cost_terms(rho_s, tau_s, tau_prev, w, w_rate, loss_par, tau_max, dt, N)
    seeds = ca.vertcat(S, ca.DM.eye(n))
    wrt = ca.vertcat(x, g_step)
    S_next = ca.jtimes(x_next_s, wrt, seeds, False)
    dr = ca.jtimes(residual, wrt, seeds, False)  # 6N x n
    acc_next = acc + ca.vertcat(ca.sum1(terms_s), ca.mtimes(dr.T, weight * residual),
                                ca.vec(ca.mtimes(dr.T, dr * ca.repmat(weight, 1, n))))
    z = ca.vertcat(x, ca.vec(S), acc)
    keep = ca.MX.sym("keep")  # 0 ends a sensitivity window (truncated sensitivities), 1 carries S on
    sens_step = ca.Function("unrolled_sensitivity_step",
                            [z] + [data[k] for k in data_names] + [keep, g_step] + [consts[k] for k in const_names],
                            [ca.vertcat(x_next_s, keep * ca.vec(S_next), acc_next)])
    sens_unrolled = sens_step.mapaccum("unrolled_sensitivity_loop", K)
    z0 = ca.vertcat(x0, ca.MX.zeros(ns * n), ca.MX.zeros(1 + n + n * n))  # the start does not depend on the gains
    keep_all = ca.MX.sym("keep", 1, K)
    z_all = sens_unrolled(z0, *[series[k] for k in data_names], keep_all, g_t,
                          *[fixed[k] for k in const_names])
    a = z_all[ns + ns * n:, -1]
    gn = ca.Function(f"unrolled_gn_{tag}", args + [keep_all], [a[0], a[1:1 + n], ca.reshape(a[1 + n:], n, n)],
                     names + ["keep"], list(UNROLLED_GN_OUTPUTS))
    return cost, gn
