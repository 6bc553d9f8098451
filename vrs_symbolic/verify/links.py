"""Checks of the linked modules: discrete stability of eq (9) at the control rate, passivity of the links.

* :func:`admittance_discrete_stability` -- eq (9) stepped once per control period by explicit
  Euler (``frames.admittance_velocity``; its pole ``frames.admittance_euler_pole``) is the recursion
  v_a+ = (1 - dt B_a / M_a) v_a + (dt / M_a) F_ext; it is stable (|pole| < 1) iff
  0 < dt B_a / M_a < 2 and free of sign-alternating ringing iff dt B_a / M_a < 1. The exact
  discretisation of M_a dv_a/dt + B_a v_a = F_ext (F_ext held) has the pole exp(-dt B_a / M_a);
  the toolkit keeps the Euler step (the paper's "Delta t" form) and reports both poles.
* :func:`linked_plant_passivity` -- with no torques and no ground resistance the energy of
  :func:`~vrs_symbolic.symbolic.links.linked_energy_function` must satisfy
  dE/dt = -sum c (d|d|/dt)^2 <= 0 along the linked plant ODE: dE/dt is formed from the
  energy's exact gradient (CasADi) times the ODE's right-hand side at random states.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from vrs_symbolic.params import ModelParams
from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS, LINKED_PLANT_STATE
from vrs_symbolic.symbolic.links import check_pairs, linked_energy_function, linked_plant_ode_function

# the numeric checks a run makes before it starts live with the simulator (sim/ must not import
# verify/); they are part of this module's interface too
from vrs_symbolic.sim.step_checks import (RK4_STABILITY_LIMIT, AdmittanceStability, LinkStepCheck,  # noqa: E402
                                          admittance_discrete_stability, check_linked_plant_step,
                                          linked_step_check)

__all__ = ["AdmittanceStability", "admittance_discrete_stability", "PassivityResult", "linked_plant_passivity",
           "LinkStepCheck", "linked_step_check", "check_linked_plant_step", "RK4_STABILITY_LIMIT"]


@dataclass(frozen=True)
class PassivityResult:
    """dE/dt + damper power at random states (should vanish) and the largest dE/dt."""

    n_samples: int
    max_residual: float  # max |dE/dt + sum c (d|d|/dt)^2|, W
    max_energy_rate: float  # max dE/dt, W (<= 0 up to the residual: passive)
    scale: float  # max damper power, W (for a relative reading of the residual)

    @property
    def passive(self) -> bool:
        return self.max_energy_rate <= 1e-9 * max(1.0, self.scale)


def linked_plant_passivity(n_modules: int, pairs, links: np.ndarray, *, plant: ModelParams | None = None,
                           n_samples: int = 1000, seed: int = 0) -> PassivityResult:
    """dE/dt of the linked plant without torques and ground resistance, at random states.

    ``links`` (9 x L) are the link parameters (``Formation.link_parameters()``; force limits
    are ignored: a clipped force is not a spring). ``plant`` defaults to the nominal model; its
    resistance coefficients are set to zero.
    """
    pairs = check_pairs(n_modules, pairs)
    N, L = int(n_modules), len(pairs)
    links = np.array(links, float).reshape(LINK_PARAMETERS.size, L)
    links[LINK_PARAMETERS.index("f_max")] = np.inf
    plant = (plant or ModelParams()).replace(mu_roll=0.0, mu_turn=0.0, c_v=0.0, c_w=0.0)
    n_x = LINKED_PLANT_STATE.size * N
    x, p = ca.SX.sym("x", n_x), ca.SX.sym("p", ModelParams.size() * N + LINK_PARAMETERS.size * L)
    E, power = linked_energy_function(N, pairs)(x, p)
    xdot = linked_plant_ode_function(N, pairs)(x, ca.DM.zeros(2 * N), p)
    rate = ca.Function("energy_rate", [x, p], [ca.jtimes(E, x, xdot), power]).map(int(n_samples))
    rng = np.random.default_rng(seed)
    X = np.zeros((LINKED_PLANT_STATE.size, N, n_samples))
    X[0:2] = rng.uniform(-3, 3, size=(2, N, n_samples))
    X[2] = rng.uniform(-np.pi, np.pi, size=(N, n_samples))
    X[3:6] = rng.normal(size=(3, N, n_samples))
    pvec = np.concatenate([np.tile(plant.to_vector()[:, None], (1, N)).ravel(order="F"), links.ravel(order="F")])
    dE, P = (np.asarray(o).ravel() for o in rate(X.reshape(n_x, n_samples, order="F"), np.tile(pvec[:, None], (1, n_samples))))
    return PassivityResult(int(n_samples), float(np.max(np.abs(dE + P))), float(np.max(dE)), float(np.max(P)))
