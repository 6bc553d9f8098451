"""A small closed loop: one module following a circle, controller CasADi or compiled C.

It is the toolkit's own closed loop (:func:`vrs_symbolic.sim.modules.simulate_modules`, the
module period of :mod:`vrs_symbolic.symbolic.loop`, module by module) with the controller
replaced by any callable of the controller step's signature. The circle is not typed here:
it is the reference ``module_reference`` gives for a slot at distance ``radius`` from a VRS
that turns on the spot at ``speed / radius`` (eqs (1)-(14): p^d = radius (cos wt, sin wt),
th_r = wt + pi/2, v_r = speed, omega_r = w). The plant is the gain set's (nominal model with
the plant mismatch). Running it once with the CasADi Function and once with the generated C
(:mod:`vrs_symbolic.codegen.native`) and comparing the trajectories shows that the shipped C
reproduces the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrs_symbolic.params import GainSet

__all__ = ["CircleLoop", "circle_closed_loop", "trajectory_deviation"]


@dataclass
class CircleLoop:
    """Trajectory of the loop: states (K+1, 5) x, y, th, v, omega, torques (K, 2), references (K, 3)."""

    t: np.ndarray
    states: np.ndarray
    torques: np.ndarray
    references: np.ndarray


def circle_closed_loop(module_step, *, gains: GainSet | None = None, radius: float = 5.0, speed: float = 1.5,
                       dt: float = 0.1, steps: int = 300, substeps: int = 10,
                       start=(4.0, -1.0, 1.2, 0.0, 0.0), options=None) -> CircleLoop:
    """Simulate one module tracking a circle of ``radius`` at ``speed`` under ``module_step``.

    Parameters
    ----------
    module_step : callable
        ``module_step(q, V, q_r, V_r, ctrl_state, gains, model, dt)`` returning
        ``(tau, ctrl_state_next, V_c, e, s, tau_cmd)``: the CasADi Function or the compiled C.
    start : initial plant state (x, y, th, v, omega); off the circle, so the loop has a transient.
    options : LawOptions, optional
        The law ``module_step`` implements (default: the paper's, with the gain set's
        rate-aware switches).
    """
    from vrs_symbolic.sim.modules import LoopParameters, simulate_modules

    for name, value in (("radius", radius), ("speed", speed), ("dt", dt)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name}: expected a positive number, got {value!r}")
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps: expected a positive integer, got {steps!r}")
    from vrs_symbolic.symbolic.controllers import LawOptions

    gs = gains or GainSet()
    if options is None:  # the merge of the run plan (vrs_symbolic.sim.law_options), on the paper's law
        options = LawOptions().with_gain_switches(gs.rate_aware_options, gs.robust_options, gs.nmpc_options)
    omega = speed / radius
    t = np.arange(int(steps)) * dt
    vrs_pose = np.column_stack([np.zeros_like(t), np.zeros_like(t), omega * t])  # turning on the spot
    vrs_velocity = np.tile([0.0, omega], (len(t), 1))
    slot = np.array([[radius], [0.0]])
    run = simulate_modules(vrs_pose, vrs_velocity, slot, np.asarray(start, float)[None, :],
                           LoopParameters.from_gain_set(gs), dt=dt, substeps=substeps, th_r0=[np.pi / 2],
                           divergence_bound_m=np.inf, module_loop="python", module_step=module_step,
                           options=options)
    states = np.vstack([run.X[:, 0], run.X_end])
    return CircleLoop(np.arange(run.k_end + 1) * dt, states, run.logs["tau"][:, 0], run.logs["q_r"][:, 0])


def trajectory_deviation(a: CircleLoop, b: CircleLoop) -> float:
    """Largest absolute difference between two trajectories' states (m, rad, m/s, rad/s)."""
    if a.states.shape != b.states.shape:
        raise ValueError(f"trajectories: shapes differ, {a.states.shape} and {b.states.shape}")
    return float(np.max(np.abs(a.states - b.states)))
