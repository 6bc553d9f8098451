"""A small closed loop: one module following a circle, controller CasADi or compiled C.

The plant is the toolkit's own ``plant_step`` (``zoh_integrator_function(module_ode_function(),
substeps)``, the plant model being the nominal one with the gain set's plant mismatch), the
controller any callable with the signature of ``module_step``. Running it once with the CasADi
Function and once with the generated C (:mod:`vrs_symbolic.codegen.native`) and comparing the
trajectories shows that the shipped C reproduces the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrs_symbolic.params import GainSet
from vrs_symbolic.symbolic.module import module_ode_function, zoh_integrator_function
from vrs_symbolic.symbolic.smc import CTRL_STATE_SIZE

__all__ = ["CircleLoop", "circle_closed_loop", "trajectory_deviation"]


@dataclass
class CircleLoop:
    """Trajectory of the loop: states (K+1, 5) x, y, th, v, omega and torques (K, 2)."""

    t: np.ndarray
    states: np.ndarray
    torques: np.ndarray
    references: np.ndarray


def circle_closed_loop(module_step, *, gains: GainSet | None = None, radius: float = 5.0, speed: float = 1.5,
                       dt: float = 0.1, steps: int = 300, substeps: int = 10,
                       start=(4.0, -1.0, 1.2, 0.0, 0.0)) -> CircleLoop:
    """Simulate one module tracking a circle of ``radius`` at ``speed`` under ``module_step``.

    Parameters
    ----------
    module_step : callable
        ``module_step(q, V, q_r, V_r, ctrl_state, gains, model, dt)`` returning at least
        ``(tau, ctrl_state_next, ...)``: the CasADi Function or the compiled C.
    start : initial plant state (x, y, th, v, omega); off the circle, so the loop has a transient.
    """
    gs = gains or GainSet()
    plant_step = zoh_integrator_function(module_ode_function(), substeps, "plant_step")
    gains_vec, model_vec, plant_vec = gs.module.to_vector(), gs.model.to_vector(), gs.plant_model.to_vector()
    omega = speed / radius
    x = np.asarray(start, float)
    ctrl = np.zeros(CTRL_STATE_SIZE)
    states, torques, refs = [x.copy()], [], []
    for k in range(steps):
        t = k * dt
        q_r = np.array([radius * np.cos(omega * t), radius * np.sin(omega * t), omega * t + np.pi / 2])
        V_r = np.array([speed, omega])
        out = module_step(x[:3], x[3:], q_r, V_r, ctrl, gains_vec, model_vec, dt)
        tau = np.asarray(out[0], float).ravel()
        ctrl = np.asarray(out[1], float).ravel()
        x = np.asarray(plant_step(x, tau, plant_vec, dt), float).ravel()
        states.append(x.copy())
        torques.append(tau)
        refs.append(q_r)
    return CircleLoop(np.arange(steps + 1) * dt, np.array(states), np.array(torques), np.array(refs))


def trajectory_deviation(a: CircleLoop, b: CircleLoop) -> float:
    """Largest absolute difference between two trajectories' states (m, rad, m/s, rad/s)."""
    return float(np.max(np.abs(a.states - b.states)))
