"""The coordinated-motion loop of N physically linked modules, stepped numerically.

One control period is :func:`vrs_symbolic.symbolic.loop.linked_formation_step_function`:
connector forces sensed at t_k, each module's reference with the admittance eqs (9)-(10) and
its controller, then one plant of all modules and links over the period. It is compiled once
per (formation size, link structure, :class:`~vrs_symbolic.symbolic.controllers.LawOptions`,
plant substeps) and called once per period.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from vrs_symbolic.sim.compiled import FastFunction, prepare
from vrs_symbolic.sim.modules import (LinkLog, LoopParameters, ModuleTrajectory, _ForeignController, check_latency,
                                      measurement_error, plant_parameters,
                                      position_error)
from vrs_symbolic.symbolic.controllers import LawOptions
from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS, LINKED_PLANT_STATE, MEASUREMENT_NOISE, PLANT_STATE, ADMITTED_REFERENCE_STATE
from vrs_symbolic.symbolic.loop import LOG_FIELDS, linked_formation_step_function

__all__ = ["LinkedModules", "compiled_linked_step", "simulate_linked_modules"]


class LinkedModules:
    """The links of a formation as the linked loop takes them: structure, parameters, labels.

    Parameters
    ----------
    pairs : sequence of (int, int)
        Module indices (a, b) of each link.
    parameters : (8, L) array
        ``LINK_PARAMETERS`` columns (``Formation.link_parameters()``).
    labels : sequence of str
        A name per link (``"a-b"``).
    """

    def __init__(self, pairs, parameters, labels):
        self.pairs = tuple((int(a), int(b)) for a, b in pairs)
        self.parameters = np.asarray(parameters, float).reshape(LINK_PARAMETERS.size, -1)
        self.labels = tuple(str(x) for x in labels)
        if not (len(self.pairs) == self.parameters.shape[1] == len(self.labels)) or not self.pairs:
            raise ValueError(f"links: expected one pair, parameter column and label per link (at least one), got "
                             f"{len(self.pairs)}, {self.parameters.shape[1]}, {len(self.labels)}")

    @classmethod
    def of_formation(cls, formation) -> "LinkedModules":
        """The links of a :class:`~vrs_symbolic.formation.Formation` (which must have some)."""
        return cls(formation.link_pairs(), formation.link_parameters(), [k.label for k in formation.links])


@functools.lru_cache(maxsize=None)
def compiled_linked_step(n_modules: int, pairs, options: LawOptions, substeps: int, backend: str = "compiled") -> ca.Function:
    """The linked formation step on ``backend`` (compiled once per structure and options)."""
    return prepare(linked_formation_step_function(n_modules, pairs, options, substeps), backend)


def simulate_linked_modules(vrs_pose, vrs_velocity, slots, X0, parameters: LoopParameters, links: LinkedModules, *,
                            dt: float, substeps: int, options: LawOptions = LawOptions(), noise=None,
                            force_noise=None, admittance_on: bool = True, resistance_scale=None, th_r0=None,
                            latency_periods: int = 0, divergence_bound_m: float = 50.0, backend: str = "compiled",
                            module_step=None) -> ModuleTrajectory:
    """Simulate N linked modules tracking the VRS motion given at the control instants.

    Parameters are those of :func:`vrs_symbolic.sim.modules.simulate_modules` (``noise`` and
    ``latency_periods``: what the controllers read of X), plus
    ``links`` (:class:`LinkedModules`), ``force_noise`` ((K, N, 2) or None: added to the world
    components of each module's sensed connector force, N) and ``admittance_on`` (the switch
    of eqs (9)-(10)). ``module_step`` (a casadi Function or a callable with the controller
    step's signature, e.g. the generated C) replaces every module's controller in the same
    formation step (then evaluated on the casadi VM). Returns a :class:`ModuleTrajectory` whose
    ``links`` holds the connector forces at the control instants.
    """
    if not isinstance(options, LawOptions):
        raise TypeError(f"options: expected a LawOptions, got {type(options).__name__}")
    if not isinstance(parameters, LoopParameters):
        raise TypeError(f"parameters: expected a LoopParameters, got {type(parameters).__name__}")
    if not isinstance(links, LinkedModules):
        raise TypeError(f"links: expected a LinkedModules, got {type(links).__name__}")
    if not isinstance(admittance_on, (bool, np.bool_)):
        raise TypeError(f"admittance_on: expected a bool, got {admittance_on!r}")
    vrs_pose, vrs_velocity = np.asarray(vrs_pose, float), np.asarray(vrs_velocity, float)
    slots = np.asarray(slots, float)
    K, N, L = len(vrs_pose), slots.shape[1], len(links.pairs)
    X0 = np.asarray(X0, float)
    if X0.shape != (N, PLANT_STATE.size):
        raise ValueError(f"X0: expected shape ({N}, {PLANT_STATE.size}) for {N} modules, got {X0.shape}")
    if max(max(p) for p in links.pairs) >= N:
        raise ValueError(f"links: a link names module index {max(max(p) for p in links.pairs)}, the formation has {N}")
    noise = np.zeros((K, N, MEASUREMENT_NOISE.size)) if noise is None else np.asarray(noise, float)
    force_noise = np.zeros((K, N, 2)) if force_noise is None else np.asarray(force_noise, float)
    for name, arr, width in (("noise", noise, MEASUREMENT_NOISE.size), ("force_noise", force_noise, 2)):
        if arr.shape != (K, N, width):
            raise ValueError(f"{name}: expected shape ({K}, {N}, {width}), got {arr.shape}")
    latency_periods = check_latency(latency_periods)
    state_layout = options.controller.state
    X = np.vstack([X0.T, np.zeros((1, N))])  # (6, N): LINKED_PLANT_STATE, no lateral slip at the start
    C, R = state_layout.zeros(N), ADMITTED_REFERENCE_STATE.zeros(N)
    R[ADMITTED_REFERENCE_STATE.index("th_r_prev")] = vrs_pose[0, 2] if th_r0 is None else np.asarray(th_r0, float)
    X_log = np.full((K, N, PLANT_STATE.size), np.nan)
    C_log = np.full((K, N, state_layout.size), np.nan)
    logs = {k: np.full((K, N, d), np.nan) for k, d in LOG_FIELDS.items()}
    sensed, lateral = np.full((K, N, 2), np.nan), np.full((K, N), np.nan)
    plant_rows = LINKED_PLANT_STATE.slice("plant")
    link_force, link_sep = np.full((K, L, 2), np.nan), np.full((K, L, 2), np.nan)
    plant_steps = None if resistance_scale is None else plant_parameters(parameters.plant, resistance_scale, K, N)

    if module_step is None:
        f = FastFunction(compiled_linked_step(N, links.pairs, options, int(substeps), backend))
    else:
        # a Python callable goes in as a Callback, which casadi holds by a raw pointer: `foreign` keeps it alive
        foreign = module_step if isinstance(module_step, ca.Function) else _ForeignController(module_step, options)
        f = FastFunction(linked_formation_step_function(N, links.pairs, options, int(substeps), controller=foreign))
    fixed = {"slots": slots, "gains": parameters.controller_vector(options), "model": parameters.model.to_vector(),
             "plant": np.tile(parameters.plant.to_vector()[:, None], (1, N)),
             "admittance": parameters.admittance.to_vector(), "admittance_on": float(bool(admittance_on)),
             "links": links.parameters, "dt": dt}
    for name, value in fixed.items():
        f.set(name, value)
    n_log = len(LOG_FIELDS)
    diverged, k_end = False, K
    for k in range(K):
        X_log[k], C_log[k], lateral[k] = X[plant_rows].T, C.T, X[LINKED_PLANT_STATE.index("v_lat")]
        if plant_steps is not None:
            f.set("plant", plant_steps[k].T)
        error = measurement_error(noise[k], X_log, k, X[plant_rows], latency_periods)
        out = f(X, C, R, vrs_pose[k], vrs_velocity[k], force_noise[k].T, error.T)
        X_next = out[0].reshape((-1, N), order="F").copy()
        C = out[1].reshape((-1, N), order="F").copy()
        R = out[2].reshape((-1, N), order="F").copy()
        for name, val in zip(LOG_FIELDS, out[3:3 + n_log]):
            logs[name][k] = val.reshape((-1, N), order="F").T
        sensed[k] = out[3 + n_log].reshape((-1, N), order="F").T
        link_force[k] = out[4 + n_log].reshape((-1, L), order="F").T
        link_sep[k] = out[5 + n_log].reshape((-1, L), order="F").T
        pos_err = position_error(X[plant_rows].T, logs["q_r"][k])
        X = X_next
        if not np.all(np.isfinite(X_next)) or np.max(pos_err) > divergence_bound_m:
            diverged, k_end = True, k + 1
            break
    logs = {k: v[:k_end] for k, v in logs.items()}
    rest = links.parameters[LINK_PARAMETERS.index("L0")]
    link_log = LinkLog(links.labels, link_force[:k_end], link_sep[:k_end], sensed[:k_end], rest, lateral[:k_end])
    return ModuleTrajectory(X_log[:k_end], logs, diverged, k_end, C_log[:k_end], X[plant_rows].T.copy(), link_log)
