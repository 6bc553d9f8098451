"""Closed-loop simulation of a scenario: the VRS path follower, then the modules tracking it.

The VRS does not depend on the modules (the admittance term enters the module references
only), so the VRS is simulated first and its motion at the control instants drives the module
loop. Both loops hold every command over a control period (zero-order hold) and integrate
finer inside it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vrs_symbolic.formation import Formation, load_formation
from vrs_symbolic.params import GainSet, load_gains
from vrs_symbolic.scenarios import Scenario, load_scenario
from vrs_symbolic.sim.modules import LoopParameters, ModuleTrajectory, simulate_modules
from vrs_symbolic.sim.vrs import VrsTrajectory, simulate_vrs
from vrs_symbolic.symbolic.layouts import MEASUREMENT_NOISE

__all__ = ["SimResult", "DriveInputs", "LoopParameters", "simulate", "resolve_inputs", "initial_module_states",
           "drive_inputs", "vrs_motion", "module_drive", "loop_parameters"]


@dataclass
class SimResult:
    scenario: Scenario
    gains: GainSet
    path: Any
    vrs: VrsTrajectory
    formation: Formation | None = None
    modules: ModuleTrajectory | None = None
    wall_time_s: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def diverged(self) -> bool:
        return bool(self.vrs.diverged or (self.modules is not None and self.modules.diverged))

    @property
    def t(self) -> np.ndarray:
        return self.vrs["t"][: self.n_steps]

    @property
    def n_steps(self) -> int:
        return self.modules.k_end if self.modules is not None else len(self.vrs)


def resolve_inputs(scenario, *, gains=None, path=None, formation=None):
    """Scenario, gain set, path and formation from names, files or objects."""
    from vrs_symbolic.paths import Path

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    gs = gains if isinstance(gains, GainSet) else load_gains(gains or sc.gains)
    gs = gs.with_overrides(sc.overrides)
    if path is None:
        spec = dict(sc.path)
        base = spec.pop("_base_dir", None)
        path_obj = Path.from_spec(spec, base_dir=base)
    else:
        path_obj = path
    fm = None
    if formation is not None:
        fm = formation if isinstance(formation, Formation) else load_formation(formation)
    elif sc.formation is not None:
        fm = load_formation(sc.formation)
    return sc, gs, path_obj, fm


def initial_module_states(sc: Scenario, fm: Formation, q_F0, *, use_listed: bool = True) -> np.ndarray:
    """(N, 5) module start: the scenario's listed poses, else in the slots; at rest."""
    if use_listed and sc.module_initial_poses is not None:
        poses = np.asarray(sc.module_initial_poses, float)
        if poses.shape != (fm.n_modules, 3):
            raise ValueError(
                f"scenario {sc.name!r}: modules.initial_poses has {len(poses)} poses for {fm.n_modules} modules of formation {fm.name!r}"
            )
    else:
        poses = fm.poses_in_slots(q_F0)
    return np.column_stack([poses, np.zeros((fm.n_modules, 2))])


@dataclass
class DriveInputs:
    """What drives the module loop of a run: the VRS motion, the module start, the random draws."""

    vrs: VrsTrajectory
    X0: np.ndarray  # (N, 5)
    noise: np.ndarray  # (K, N, 2), added to the measured (v, omega)
    resistance: np.ndarray | None  # (K, N) ground resistance factors, or None
    seed: int

    @property
    def vrs_velocity(self) -> np.ndarray:
        return np.column_stack([self.vrs["v"], self.vrs["omega"]])


def stick_slip_resistance(sc: Scenario, rng, K: int, N: int) -> np.ndarray | None:
    """Piecewise-constant random ground resistance factors in [1, 1 + amplitude], per module."""
    if sc.stick_slip_amplitude <= 0:
        return None
    hold = max(1, int(round(sc.stick_slip_hold_s / sc.dt)))
    draws = rng.uniform(1.0, 1.0 + sc.stick_slip_amplitude, size=(K // hold + 1, N))
    return np.repeat(draws, hold, axis=0)[:K]


def vrs_motion(sc: Scenario, gs: GainSet, path_obj, *, custom_path: bool = False) -> tuple[VrsTrajectory, np.ndarray]:
    """The VRS run of a scenario and its start pose q_F0 (the VRS does not depend on the modules).

    ``custom_path``: the VRS starts on the path's first point heading along it, at rest.
    """
    if custom_path:
        q_F0 = np.array([*path_obj.point_at(0.0), path_obj.heading_at(0.0)])
        v0 = 0.0
    else:
        q_F0, v0 = np.asarray(sc.initial_pose, float), sc.initial_speed
    vrs = simulate_vrs(path_obj, gs.pursuit, initial_pose=q_F0, initial_speed=v0, dt=sc.dt, duration=sc.duration_s,
                       substeps=sc.vrs_substeps, lookahead=sc.lookahead, reading=sc.reading)
    return vrs, q_F0


def module_drive(sc: Scenario, fm: Formation, vrs: VrsTrajectory, q_F0, *, use_listed: bool = True,
                 seed: int | None = None) -> DriveInputs:
    """The module start and the seeded draws (speed noise, stick-slip ground) of a run on ``vrs``."""
    seed = sc.seed if seed is None else int(seed)
    X0 = initial_module_states(sc, fm, q_F0, use_listed=use_listed)
    K, N = len(vrs), fm.n_modules
    rng = np.random.default_rng(seed)
    noise = np.zeros((K, N, 2))
    if sc.speed_noise_mps > 0:
        noise[:, :, MEASUREMENT_NOISE.index("v")] = rng.uniform(-sc.speed_noise_mps, sc.speed_noise_mps, size=(K, N))
    return DriveInputs(vrs, X0, noise, stick_slip_resistance(sc, rng, K, N), seed)


def drive_inputs(sc: Scenario, gs: GainSet, path_obj, fm: Formation | None, *, custom_path: bool = False,
                 custom_formation: bool = False, seed: int | None = None) -> DriveInputs:
    """The VRS run and, with a formation, the module start and the seeded draws of a scenario.

    ``custom_path``: the VRS starts on the path's first point heading along it, at rest, and the
    modules in their slots; ``custom_formation``: the modules start in their slots.
    """
    vrs, q_F0 = vrs_motion(sc, gs, path_obj, custom_path=custom_path)
    if fm is None:
        seed = sc.seed if seed is None else int(seed)
        return DriveInputs(vrs, np.zeros((0, 5)), np.zeros((len(vrs), 0, 2)), None, seed)
    return module_drive(sc, fm, vrs, q_F0, use_listed=not (custom_path or custom_formation), seed=seed)


def loop_parameters(sc: Scenario, gs: GainSet) -> LoopParameters:
    """The numbers of a scenario's module loop: the gain set and, for the baseline, its PID gains."""
    return LoopParameters.from_gain_set(gs, sc.controller_pid)


def simulate(scenario, *, gains=None, path=None, formation=None, seed: int | None = None,
             module_loop: str = "map", backend: str = "compiled", module_step=None,
             control_rate_hz: float | None = None, duration_s: float | None = None) -> SimResult:
    """Simulate a scenario (name, TOML path or :class:`Scenario`).

    ``path`` (a :class:`vrs_symbolic.paths.Path`) replaces the scenario's path: the VRS then
    starts on the path's first point heading along it, at rest, and the modules in their slots.
    ``gains`` (a name, TOML path or GainSet) replaces the scenario's gain set;
    ``formation`` its formation; ``seed`` its noise seed. The module controller is the
    scenario's ``controller`` ("vrs_asmc", the paper's, or "individual_pid", the Fig. 11
    baseline of ref. [4], reconstructed).
    """
    t0 = time.perf_counter()
    sc, gs, path_obj, fm = resolve_inputs(scenario, gains=gains, path=path, formation=formation)
    if control_rate_hz is not None:
        sc = sc.replace(control_rate_hz=float(control_rate_hz))
    if duration_s is not None:
        sc = sc.replace(duration_s=float(duration_s))
    drive = drive_inputs(sc, gs, path_obj, fm, custom_path=path is not None, custom_formation=formation is not None,
                         seed=seed)
    result = SimResult(sc, gs, path_obj, drive.vrs, fm)
    if fm is not None:
        result.modules = simulate_modules(
            drive.vrs.pose, drive.vrs_velocity, fm.slots(), drive.X0, loop_parameters(sc, gs), dt=sc.dt,
            substeps=sc.plant_substeps, options=sc.law_options, noise=drive.noise, resistance_scale=drive.resistance,
            divergence_bound_m=sc.divergence_bound_m, module_loop=module_loop, backend=backend, module_step=module_step)
    result.wall_time_s = time.perf_counter() - t0
    return result
