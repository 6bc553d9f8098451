"""Checks a linked run makes before it starts: eq (9)'s Euler step and the RK4 plant step.

* :func:`admittance_discrete_stability` -- eq (9) stepped once per control period by explicit
  Euler (``frames.admittance_velocity``; its pole ``frames.admittance_euler_pole``) is the recursion
  v_a+ = (1 - dt B_a / M_a) v_a + (dt / M_a) F_ext; it is stable (|pole| < 1) iff
  0 < dt B_a / M_a < 2 and free of sign-alternating ringing iff dt B_a / M_a < 1.
* :func:`check_linked_plant_step` -- the stiffest link mode against RK4's stability bound.

Also exported by :mod:`vrs_symbolic.verify.links` (``vrs verify`` reports them); here so that the
simulator and the campaigns use them without importing the verifier.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from vrs_symbolic.params import AdmittanceParams, ModelParams
from vrs_symbolic.sim.compiled import serialized_recipe
from vrs_symbolic.symbolic.frames import admittance_euler_pole
from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS, LINKED_PLANT_STATE
from vrs_symbolic.symbolic.links import linked_plant_ode_function

__all__ = ["AdmittanceStability", "admittance_discrete_stability", "RK4_STABILITY_LIMIT", "LinkStepCheck",
           "linked_step_check", "check_linked_plant_step"]


@dataclass(frozen=True)
class AdmittanceStability:
    """Poles of eq (9) per control period."""

    ratio: float  # dt B_a / M_a
    euler_pole: float  # 1 - dt B_a / M_a
    exact_pole: float  # exp(-dt B_a / M_a)
    stable: bool  # |euler_pole| < 1
    monotone: bool  # 0 <= euler_pole < 1 (no ringing)


def admittance_discrete_stability(admittance: AdmittanceParams, dt: float) -> AdmittanceStability:
    """Discrete stability of the Euler step of eq (9) at the control period ``dt`` (s)."""
    if not isinstance(admittance, AdmittanceParams):
        raise TypeError(f"admittance: expected an AdmittanceParams, got {type(admittance).__name__}")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a finite number > 0, got {dt!r}")
    ratio = dt * admittance.B_a / admittance.M_a
    pole = admittance_euler_pole(admittance.M_a, admittance.B_a, dt)
    return AdmittanceStability(ratio, pole, math.exp(-ratio), abs(pole) < 1.0, 0.0 <= pole < 1.0)


#: RK4's stability bound on |h lambda| (2.785 on the negative real axis, 2.828 on the imaginary one)
RK4_STABILITY_LIMIT = 2.78


@functools.lru_cache(maxsize=16)
def _linked_plant_jacobian(n_modules: int, pairs) -> ca.Function:
    """d xdot / dx of the linked plant ODE (the simulator's own Function), torques held at zero
    (its graph loaded from the cache where a process saved it: building it is most of the check)."""
    def build() -> ca.Function:
        f = linked_plant_ode_function(n_modules, pairs)
        x = ca.SX.sym("x", f.size1_in(0))
        p = ca.SX.sym("p", f.size1_in(2))
        return ca.Function("linked_plant_jacobian", [x, p], [ca.jacobian(f(x, ca.DM.zeros(f.size1_in(1)), p), x)])

    return serialized_recipe(f"linked_plant_jacobian({n_modules!r}, {tuple(pairs)!r})", build)


@dataclass(frozen=True)
class LinkStepCheck:
    """The stiffest mode of the linked plant against the explicit RK4 plant step."""

    max_rate: float  # largest |lambda| of the linked plant linearised at the start, 1/s
    step_s: float  # the plant's RK4 step h, s
    needed_rate_hz: float  # the smallest plant rate with |lambda| h < RK4_STABILITY_LIMIT

    @property
    def stable(self) -> bool:
        return self.max_rate * self.step_s < RK4_STABILITY_LIMIT


def linked_step_check(formation, plant: ModelParams, poses, step_s: float) -> LinkStepCheck:
    """The largest |eigenvalue| of the linked plant at ``poses`` (N x 3) against the step ``step_s``.

    The Jacobian of :func:`~vrs_symbolic.symbolic.links.linked_plant_ode_function` (the
    Function the simulator integrates) at rest, the modules at ``poses`` shifted by 0.1 mm so
    that a pin's direction is defined; a force limit is treated as absent (at rest the links
    carry no force). Explicit RK4 is stable for the linear modes iff |lambda| h < 2.78.
    """
    if not (isinstance(step_s, (int, float)) and math.isfinite(step_s) and step_s > 0):
        raise ValueError(f"step_s: expected a finite number > 0, got {step_s!r}")
    N = formation.n_modules
    poses = np.asarray(poses, float).reshape(N, 3)
    X = np.zeros((LINKED_PLANT_STATE.size, N))
    X[:3] = poses.T
    X[:2] += 1e-4 * np.random.default_rng(0).standard_normal((2, N))
    links = np.array(formation.link_parameters(), float)
    row = LINK_PARAMETERS.index("f_max")
    links[row] = 1e15  # no clip in the linearisation (an infinite limit has no derivative)
    p = np.concatenate([np.tile(plant.to_vector(), N), links.T.ravel()])
    J = np.array(_linked_plant_jacobian(N, tuple(formation.link_pairs()))(X.T.ravel(), p))
    if not np.all(np.isfinite(J)):
        raise ValueError(f"formation {formation.name!r}: the linked plant's Jacobian at the start is not finite")
    rate = float(np.abs(np.linalg.eigvals(J)).max())
    return LinkStepCheck(rate, float(step_s), rate / RK4_STABILITY_LIMIT)


def check_linked_plant_step(scenario, formation, plant: ModelParams, poses) -> LinkStepCheck:
    """Refuse a linked run whose RK4 plant step cannot integrate the stiffest link mode.

    A step past RK4's limit does not lose accuracy gracefully: the run blows up within seconds
    and reads as a controller failure. Checked before the run.

    Raises
    ------
    ValueError
        |lambda| h >= 2.78; the message names the stiffest link, its stiffness and the plant
        rate (``plant_rate_hz``) needed.
    """
    step = scenario.dt / scenario.plant_substeps
    check = linked_step_check(formation, plant, poses, step)
    if not check.stable:
        # the plant rate is a whole multiple of the control rate (substeps per period)
        needed = math.ceil(check.needed_rate_hz / scenario.control_rate_hz) * scenario.control_rate_hz
        stiff = max(formation.links, key=lambda k: k.stiffness_n_per_m)
        raise ValueError(
            f"plant_rate_hz: the stiffest mode of the links of formation {formation.name!r} ({stiff.label}: "
            f"{stiff.stiffness_n_per_m:.4g} N/m, damping {stiff.damping_ns_per_m:.4g} N s/m) has |lambda| = "
            f"{check.max_rate:.4g} 1/s; the explicit RK4 plant step h = {step * 1e3:.4g} ms gives |lambda| h = "
            f"{check.max_rate * step:.3g} >= {RK4_STABILITY_LIMIT} (unstable). Needs plant_rate_hz >= "
            f"{needed:.6g} Hz (the scenario's is {scenario.plant_rate_hz:g} Hz), or softer links")
    return check
