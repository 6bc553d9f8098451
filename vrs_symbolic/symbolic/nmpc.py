"""Per-module tracking NMPC over the eq (15)-(16) module model (issue 27; not in the paper).

Each module tracks the reference of its slot, ``q_r``, ``V_r`` (the very sample the backstepping
law eq (21) receives), with a receding-horizon optimal control problem over the controller's
nominal model (the ``model`` input, not the plant), solved once per control period:

* multiple shooting over ``N`` intervals of one control period ``dt`` each, the torques held
  over an interval (as the plant receives them), ``substeps`` RK4 steps of eqs (15)-(16) per
  interval;
* the reference over the horizon: ``q_r`` carried along eq (15) with ``V_r`` held (the sample is
  all the module is given);
* the torque limits ``|tau| <= tau_max`` as bounds;
* the cost of :class:`~vrs_symbolic.param_blocks.NmpcGains` (its weights are the ``gains`` input,
  NLP parameters: changing them builds nothing);
* warm start: the controller state carries the last solution and its constraint multipliers,
  shifted by one interval for the next period (the first call starts from the measured state
  held, torques at the steady torque of ``V_r``).

The NLP is solved by casadi's ``sqpmethod`` with the ``qrqp`` QP solver (exact Hessian,
regularised; code-generatable) or by ipopt, embedded in the step Function
(``solver(x0=..., p=...)`` on MX symbols), so the NMPC has the controller step signature of
:mod:`vrs_symbolic.symbolic.controllers` and runs in the same loop Functions as the paper's law.
"""

from __future__ import annotations

import casadi as ca

from vrs_symbolic.param_blocks import ModelParams, NmpcGains, NmpcOptions
from vrs_symbolic.symbolic._util import unpack
from vrs_symbolic.symbolic.backstepping import pose_error
from vrs_symbolic.symbolic.layouts import Layout
from vrs_symbolic.symbolic.module import input_matrix, kinematics, track_soil_resistance, velocity_dynamics

__all__ = ["nmpc_state_layout", "interval_function", "reference_node_function", "steady_torque", "nmpc_problem",
           "gauss_newton_hessian", "nmpc_solver", "warm_start_function", "torque_bounds", "nmpc_step_function",
           "decision_layout", "parameter_layout"]

NX, NU = 5, 2  # module state (x, y, th, v, omega), torques (tau_left, tau_right)


def decision_layout(options: NmpcOptions) -> Layout:
    """The NLP's decision vector: the node states X_0..X_N, then the interval torques U_0..U_{N-1}."""
    N = options.horizon
    xs = [f"X{j}_{c}" for j in range(N + 1) for c in ("x", "y", "th", "v", "omega")]
    us = [f"U{j}_{c}" for j in range(N) for c in ("l", "r")]
    return Layout("w", xs + us, {"X": (xs[0], xs[-1]), "U": (us[0], us[-1])})


def parameter_layout() -> Layout:
    """The NLP's parameter vector: measured state, reference sample, last torque, weights, model, dt."""
    entries = (("x_0", "y_0", "th_0", "v_0", "omega_0", "xr", "yr", "thr", "vr", "omegar", "tau_prev_l", "tau_prev_r")
               + tuple(f"w_{n}" for n in NmpcGains.layout()) + tuple(f"m_{n}" for n in ModelParams.layout()) + ("dt",))
    return Layout("p", entries, {"x0": ("x_0", "omega_0"), "q_r": ("xr", "thr"), "V_r": ("vr", "omegar"),
                                 "tau_prev": ("tau_prev_l", "tau_prev_r"),
                                 "weights": (f"w_{NmpcGains.layout()[0]}", f"w_{NmpcGains.layout()[-1]}"),
                                 "model": (f"m_{ModelParams.layout()[0]}", f"m_{ModelParams.layout()[-1]}")})


def nmpc_state_layout(options: NmpcOptions) -> Layout:
    """The NMPC's controller state: started flag, the applied torque, the last solution and multipliers."""
    w = decision_layout(options).entries
    lam = tuple(f"lam_{n}" for n in w[: (options.horizon + 1) * NX])  # one multiplier per shooting constraint
    return Layout("ctrl_state", ("started", "tau_applied_l", "tau_applied_r") + w + lam,
                  {"tau_applied": ("tau_applied_l", "tau_applied_r"), "w": (w[0], w[-1]), "lam_g": (lam[0], lam[-1])})


def _rk4(f, x, h, substeps: int):
    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def interval_function(substeps: int) -> ca.Function:
    """``nmpc_interval(x[5], u[2], model[13], dt) -> x_next``: eqs (15)-(16), ``u`` held, ``substeps`` RK4 steps."""
    x, u, p, dt = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("model", ModelParams.size()), ca.SX.sym("dt")
    mp = unpack(p, ModelParams)

    def ode(s):  # eqs (15)-(16) of the module model, the torque within its bounds by the NLP's bounds
        return ca.vertcat(kinematics(s[:3], s[3:]), velocity_dynamics(s[3:], u, mp))

    return ca.Function("nmpc_interval", [x, u, p, dt], [_rk4(ode, x, dt / substeps, substeps)],
                       ["x", "u", "model", "dt"], ["x_next"])


def reference_node_function(substeps: int) -> ca.Function:
    """``nmpc_reference(q_r[3], V_r[2], dt) -> q_r_next``: eq (15) with ``V_r`` held over one period (RK4)."""
    q, V, dt = ca.SX.sym("q_r", 3), ca.SX.sym("V_r", 2), ca.SX.sym("dt")
    return ca.Function("nmpc_reference", [q, V, dt], [_rk4(lambda s: kinematics(s, V), q, dt / substeps, substeps)],
                       ["q_r", "V_r", "dt"], ["q_r_next"])


def steady_torque(V_r, mp):
    """The torque that holds ``V_r`` on the model: eq (16) with Vdot = 0, Bbar tau = fbar(V_r)."""
    return ca.solve(input_matrix(mp), track_soil_resistance(V_r, mp))


def nmpc_problem(options: NmpcOptions, kind=ca.SX) -> dict:
    """The OCP as a casadi NLP dict ``{x, p, f, g}`` (SX): decision :func:`decision_layout`,
    parameters :func:`parameter_layout`, ``g`` the (N + 1) * 5 shooting equalities (= 0)."""
    if not isinstance(options, NmpcOptions):
        raise TypeError(f"options: expected an NmpcOptions, got {type(options).__name__}")
    N, wl, pl = options.horizon, decision_layout(options), parameter_layout()
    w, P = wl.sym(kind), pl.sym(kind)
    p = pl.unpack(P)
    X = ca.reshape(w[wl.slice("X")], NX, N + 1)
    U = ca.reshape(w[wl.slice("U")], NU, N)
    mp = unpack(p.model, ModelParams)
    wt = unpack(p.weights, NmpcGains)
    step, ref = interval_function(options.substeps), reference_node_function(options.substeps)
    tau_ss = steady_torque(p.V_r, mp)
    g, r, q_ref, u_prev = [X[:, 0] - p.x0], [], p.q_r, p.tau_prev
    for j in range(N):
        g.append(X[:, j + 1] - step(X[:, j], U[:, j], p.model, p.dt))
        q_ref = ref(q_ref, p.V_r, p.dt)
        xj = X[:, j + 1]
        scale = ca.sqrt(wt.w_terminal) if j == N - 1 else 1
        # residuals: 2 sin(e/2) squared is the 2 (1 - cos e) of the heading term
        r += [scale * ca.sqrt(wt.w_pos) * (xj[:2] - q_ref[:2]), scale * ca.sqrt(wt.w_th) * 2 * ca.sin((xj[2] - q_ref[2]) / 2),
              scale * ca.sqrt(wt.w_v) * (xj[3] - p.V_r[0]), scale * ca.sqrt(wt.w_omega) * (xj[4] - p.V_r[1]),
              ca.sqrt(wt.w_tau) * (U[:, j] - tau_ss) / mp.tau_max, ca.sqrt(wt.w_dtau) * (U[:, j] - u_prev) / mp.tau_max]
        u_prev = U[:, j]
    res = ca.vertcat(*r)
    return {"x": w, "p": P, "f": ca.sumsqr(res), "g": ca.vertcat(*g), "residuals": res}


def gauss_newton_hessian(problem: dict) -> ca.Function:
    """The Gauss-Newton Hessian ``2 lam_f J^T J`` of the least-squares cost (the constraints' curvature
    left out): positive semidefinite, so every QP of the SQP is convex."""
    w, P, res = problem["x"], problem["p"], problem["residuals"]
    kind = type(w)
    lam_f, lam_g = kind.sym("lam_f"), kind.sym("lam_g", problem["g"].numel())
    J = ca.jacobian(res, w)
    H = 2 * lam_f * ca.mtimes(J.T, J)
    return ca.Function("nmpc_gauss_newton", [w, P, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"], ["hess"])


def _solver_options(options: NmpcOptions) -> dict:
    if options.solver == "ipopt":
        return {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": options.max_iter,
                "ipopt.warm_start_init_point": "yes", "error_on_fail": False}
    return {"qpsol": "qrqp", "convexify_strategy": "regularize", "max_iter": options.max_iter,
            "print_header": False, "print_iteration": False, "print_status": False, "print_time": False,
            "error_on_fail": False,
            "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False}}


def nmpc_solver(options: NmpcOptions, kind=ca.SX) -> ca.Function:
    """The OCP's nlpsol (``options.solver``), its standard inputs ``x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0``."""
    problem = nmpc_problem(options, kind)
    opts = _solver_options(options)
    if options.solver == "sqpmethod":
        opts["hess_lag"] = gauss_newton_hessian(problem)
    nlp = {k: problem[k] for k in ("x", "p", "f", "g")}
    return ca.nlpsol(f"nmpc_{options.tag()}", options.solver, nlp, opts)


def warm_start_function(options: NmpcOptions) -> ca.Function:
    """``nmpc_warm_start(ctrl_state, x0[5], V_r[2], model[13]) -> (w0, lam_g0, tau_prev)``: the NLP's start.

    Started (``ctrl_state.started`` = 1): the last solution shifted by one interval (its last node
    and torque repeated, the first node the measured state), its multipliers likewise, and the
    torque applied last. First call: the measured state held over the horizon, the torques at the
    steady torque of ``V_r``, zero multipliers, and that steady torque as the last torque.
    """
    N, wl, cl = options.horizon, decision_layout(options), nmpc_state_layout(options)
    cs, x0 = ca.MX.sym("ctrl_state", cl.size), ca.MX.sym("x0", NX)
    V_r, model = ca.MX.sym("V_r", 2), ca.MX.sym("model", ModelParams.size())
    c, mp = cl.unpack(cs), unpack(model, ModelParams)
    X_prev = ca.reshape(c.w[wl.slice("X")], NX, N + 1)
    U_prev = ca.reshape(c.w[wl.slice("U")], NU, N)
    X_shift = ca.horzcat(x0, X_prev[:, 2:], X_prev[:, N:])
    U_shift = ca.horzcat(U_prev[:, 1:], U_prev[:, N - 1:])
    L_prev = ca.reshape(c.lam_g, NX, N + 1)
    L_shift = ca.horzcat(L_prev[:, 1:], L_prev[:, N:])
    tau_ss = steady_torque(V_r, mp)
    X_cold, U_cold = ca.repmat(x0, 1, N + 1), ca.repmat(tau_ss, 1, N)
    warm = c.started > 0.5
    w0 = ca.if_else(warm, ca.vertcat(ca.vec(X_shift), ca.vec(U_shift)), ca.vertcat(ca.vec(X_cold), ca.vec(U_cold)))
    lam0 = ca.if_else(warm, ca.vec(L_shift), ca.MX.zeros(NX * (N + 1)))
    tau_prev = ca.if_else(warm, c.tau_applied, tau_ss)
    return ca.Function("nmpc_warm_start", [cs, x0, V_r, model], [w0, lam0, tau_prev],
                       ["ctrl_state", "x0", "V_r", "model"], ["w0", "lam_g0", "tau_prev"])


def torque_bounds(options: NmpcOptions, tau_max):
    """``(lbx, ubx)`` of the decision vector: the states free, the torques within ``+-tau_max``."""
    N = options.horizon
    inf = ca.inf * ca.DM.ones(NX * (N + 1))
    return (ca.vertcat(-inf, ca.repmat(-tau_max, NU * N, 1)), ca.vertcat(inf, ca.repmat(tau_max, NU * N, 1)))


def nmpc_step_function(options: NmpcOptions, kind=ca.SX) -> ca.Function:
    """``nmpc_step``: one control period of the NMPC with the controller step signature.

    Inputs ``q[3], V[2]`` (measured), ``q_r[3], V_r[2]`` (the module reference), ``ctrl_state``
    (:func:`nmpc_state_layout`), ``gains`` (:class:`NmpcGains` vector), ``model[13]`` (nominal),
    ``dt``. Outputs ``tau`` (the first interval's torques), ``ctrl_state_next`` (the solution for
    the warm start, :func:`warm_start_function`), ``V_c`` (the velocity the solution predicts at
    the next instant), ``e`` (eq (17), not wrapped, for the log), ``s`` (zeros: no sliding
    surface), ``tau_cmd`` (= tau).

    ``kind``: the NLP's expressions as ``ca.SX`` (the default: every interval inlined, the fastest
    on the host) or ``ca.MX`` (the intervals and their derivatives as calls: the same OCP, about a
    third of the generated C, the form ``vrs codegen --nmpc`` exports).
    """
    wl, cl, pl = decision_layout(options), nmpc_state_layout(options), parameter_layout()
    solver = nmpc_solver(options, kind)
    q, V, q_r, V_r = ca.MX.sym("q", 3), ca.MX.sym("V", 2), ca.MX.sym("q_r", 3), ca.MX.sym("V_r", 2)
    cs, gains = ca.MX.sym("ctrl_state", cl.size), ca.MX.sym("gains", NmpcGains.size())
    model, dt = ca.MX.sym("model", ModelParams.size()), ca.MX.sym("dt")
    mp = unpack(model, ModelParams)
    x0 = ca.vertcat(q, V)
    w0, lam0, tau_prev = warm_start_function(options)(cs, x0, V_r, model)
    P = ca.vertcat(x0, q_r, V_r, tau_prev, gains, model, dt)
    if P.numel() != pl.size:
        raise AssertionError(f"nmpc_step: parameter vector of {P.numel()} entries, the layout has {pl.size}")
    lbx, ubx = torque_bounds(options, mp.tau_max)
    sol = solver(x0=w0, p=P, lbx=lbx, ubx=ubx, lbg=0, ubg=0, lam_g0=lam0)
    w_opt = sol["x"]
    U0 = w_opt[wl.slice("U")][:NU]
    tau = ca.fmin(mp.tau_max, ca.fmax(-mp.tau_max, U0))
    V_c = w_opt[wl.slice("X")][NX + 3:NX + 5]
    cs_next = ca.vertcat(1, tau, w_opt, sol["lam_g"])
    e = pose_error(q, q_r, wrap=False)
    return ca.Function(f"nmpc_step_{options.tag()}", [q, V, q_r, V_r, cs, gains, model, dt],
                       [tau, cs_next, V_c, e, ca.MX.zeros(2), tau],
                       ["q", "V", "q_r", "V_r", "ctrl_state", "gains", "model", "dt"],
                       ["tau", "ctrl_state_next", "V_c", "e", "s", "tau_cmd"])
