"""Module models: kinematics eq (15) and tracked differential-drive dynamics eq (16).

State of one module: ``x = (x, y, th, v, omega)``; input ``tau = (tau_left, tau_right)``, the
sprocket torques of the left and right tracks. Sign convention: positive torques drive a
track forward; the right track ahead of the left turns the module counter-clockwise
(omega > 0), so ``Bbar = (1/r) [[1, 1], [-b, b]]``.

The same expressions serve the nominal model of the controller and the simulated plant; they
differ only in the :class:`~vrs_symbolic.params.ModelParams` vector they are given.
"""

from __future__ import annotations

import casadi as ca

from vrs_symbolic._expr import integer
from vrs_symbolic.param_blocks import ModelParams
from vrs_symbolic.symbolic._util import sym, unpack


def kinematics(q, V):
    # eq (15): qdot = S(q) V, S = [[cos th, 0], [sin th, 0], [0, 1]]
    return ca.vertcat(V[0] * ca.cos(q[2]), V[0] * ca.sin(q[2]), V[1])


def inertia_matrix(mp):
    """Mbar of eq (16): diag(m, I) (centre of mass at the track centre)."""
    return ca.diag(ca.vertcat(mp.m, mp.I))


def coriolis_matrix(mp, V):
    """Cbar of eq (16): zero when the centre of mass lies on the track axis."""
    return ca.SX.zeros(2, 2)


def input_matrix(mp):
    """Bbar of eq (16) for tau = (tau_left, tau_right): (1/r) [[1, 1], [-b, b]]."""
    return ca.vertcat(ca.horzcat(1, 1), ca.horzcat(-mp.b, mp.b)) / mp.r


def track_soil_resistance(V, mp):
    """fbar of eq (16): smoothed Coulomb plus viscous rolling force and turning moment."""
    rolling = mp.mu_roll * mp.m * mp.g * ca.tanh(V[0] / mp.v_smooth) + mp.c_v * V[0]
    turning_moment = mp.mu_turn * mp.m * mp.g * mp.L_track / 4
    turning = turning_moment * ca.tanh(V[1] / mp.w_smooth) + mp.c_w * V[1]
    return ca.vertcat(rolling, turning)


def velocity_dynamics(V, tau, mp, wrench=None):
    # eq (16): Mbar Vdot + Cbar V + fbar = Bbar tau (+ the external wrench of the links), solved for Vdot
    rhs = ca.mtimes(input_matrix(mp), tau) - ca.mtimes(coriolis_matrix(mp, V), V) - track_soil_resistance(V, mp)
    if wrench is not None:  # (F_long, M_z) in the body frame (symbolic/links.py); None: the unlinked model as it was
        rhs = rhs + wrench
    return ca.solve(inertia_matrix(mp), rhs)


def saturate_torque(tau, tau_max):
    return ca.fmin(tau_max, ca.fmax(-tau_max, tau))


def module_ode_function() -> ca.Function:
    """``module_ode(x[5], tau[2], model) -> xdot[5]``: eqs (15)-(16), torques saturated."""
    x, tau, p = sym("x", 5), sym("tau", 2), sym("model", ModelParams.size())
    mp = unpack(p, ModelParams)
    tau_applied = saturate_torque(tau, mp.tau_max)
    xdot = ca.vertcat(kinematics(x[:3], x[3:]), velocity_dynamics(x[3:], tau_applied, mp))
    return ca.Function("module_ode", [x, tau, p], [xdot], ["x", "tau", "model"], ["xdot"])


def kinematics_function() -> ca.Function:
    """``module_kinematics(q[3], V[2]) -> qdot[3]``: eq (15) alone."""
    q, V = sym("q", 3), sym("V", 2)
    return ca.Function("module_kinematics", [q, V], [kinematics(q, V)], ["q", "V"], ["qdot"])


def velocity_hold_step_function(substeps: int = 20) -> ca.Function:
    """``velocity_hold_step(x=q[3], u=V[2], dt) -> x_next``: eq (15) over one period with V held.

    The module of an ideal torque layer, whose velocity equals the commanded V_c of eq (21) at
    every control instant (:func:`vrs_symbolic.sim.ideal.ideal_velocity_tracking`).
    ``substeps`` RK4 steps: 20 put it within 1e-12 m of the exact arc at 0.1 s and 1 rad/s.
    """
    return zoh_integrator_function(kinematics_function(), substeps, "velocity_hold_step")


def rk4_step_function(ode: ca.Function, name: str) -> ca.Function:
    """One classical Runge-Kutta step ``(x, u, p, h) -> x_next`` of ``ode(x, u, p)``.

    Over MX symbols: the four stages call ``ode``, whose code the generated C then holds once
    instead of four times (fig10's linked step: 94 KB of C instead of 163 KB, gcc -O1 in 0.57 s
    instead of 1.06 s, the same run time and bit-identical states; ``bench/bench_speed.py``).
    Called with SX arguments (the verifier's Jacobians) it expands as before.
    """
    x = ca.MX.sym("x", ode.size1_in(0))
    u = ca.MX.sym("u", ode.size1_in(1))
    p = ca.MX.sym("p", ode.size1_in(2)) if ode.n_in() > 2 else None
    h = ca.MX.sym("h")
    args = (lambda xx: [xx, u, p]) if p is not None else (lambda xx: [xx, u])
    k1 = ode(*args(x))
    k2 = ode(*args(x + h / 2 * k1))
    k3 = ode(*args(x + h / 2 * k2))
    k4 = ode(*args(x + h * k3))
    x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    ins = [x, u] + ([p] if p is not None else []) + [h]
    names = ["x", "u"] + (["p"] if p is not None else []) + ["h"]
    return ca.Function(name, ins, [x_next], names, ["x_next"])


def zoh_integrator_function(ode: ca.Function, substeps: int, name: str) -> ca.Function:
    """Integrate ``ode`` over one control period ``dt`` with the input held (zero-order hold).

    ``substeps`` RK4 steps of ``dt/substeps`` each, as a ``mapaccum`` over MX symbols: a loop
    in the graph and in generated C, not an unrolled expression (an SX Function would inline
    every step: 100 plant steps made a 267 KB formation step). Evaluated with SX arguments
    (the verifier's Jacobians) it unrolls there, where that is wanted. Signature
    ``(x, u[, p], dt) -> x_next``.
    """
    substeps = integer(substeps, where="substeps", minimum=1)
    step = rk4_step_function(ode, name + "_rk4")
    has_p = ode.n_in() > 2
    x = ca.MX.sym("x", ode.size1_in(0))
    u = ca.MX.sym("u", ode.size1_in(1))
    p = ca.MX.sym("p", ode.size1_in(2)) if has_p else None
    dt = ca.MX.sym("dt")
    h = dt / substeps
    acc = step.mapaccum(name + "_acc", int(substeps))
    ins_const = [u] + ([p] if has_p else []) + [h]
    x_all = acc(x, *ins_const)
    x_next = x_all[:, -1]
    ins = [x, u] + ([p] if has_p else []) + [dt]
    names = ["x", "u"] + (["p"] if has_p else []) + ["dt"]
    return ca.Function(name, ins, [x_next], names, ["x_next"])
