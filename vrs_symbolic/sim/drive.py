"""What drives a run's module loop: the VRS motion, the module start and the seeded random draws.

The VRS does not depend on the modules, so it is simulated first (:func:`vrs_motion`); the module
start poses and the draws of the measurement errors, stick-slip ground and link-force noise
follow (:func:`module_drive`), in an order that keeps every run's draws as they were before a
later model was added.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrs_symbolic.formation import Formation
from vrs_symbolic.params import GainSet, ParamError
from vrs_symbolic.scenarios import Scenario
from vrs_symbolic.sim.vrs import VrsTrajectory, simulate_vrs
from vrs_symbolic.symbolic.layouts import MEASUREMENT_NOISE


__all__ = ["DriveInputs", "initial_module_states", "stick_slip_resistance", "drive_inputs", "vrs_motion",
           "module_drive", "sensor_errors", "check_seed"]


def check_seed(value, name: str = "seed") -> int:
    """``value`` as a seed of numpy's generator (an integer >= 0), else a ParamError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ParamError(f"{name}: expected an integer >= 0, got {value!r} ({type(value).__name__})")
    if value < 0:
        raise ParamError(f"{name}: expected an integer >= 0, got {value!r}")
    return int(value)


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
    noise: np.ndarray  # (K, N, 5) errors of what the controllers read of X (MEASUREMENT_NOISE)
    resistance: np.ndarray | None  # (K, N) ground resistance factors, or None
    seed: int
    force_noise: np.ndarray | None = None  # (K, N, 2) added to the sensed connector forces (linked runs), or None

    @property
    def vrs_velocity(self) -> np.ndarray:
        return np.column_stack([self.vrs["v"], self.vrs["omega"]])


def stick_slip_resistance(sc: Scenario, rng, K: int, N: int) -> np.ndarray | None:
    """Piecewise-constant random ground resistance factors per module, as ``[ground] model`` declares.

    Each module's factor (multiplying the plant's resistance force and moment) is drawn
    independently and held ``stick_slip_hold_s``, uniform on

    - ``"zero_mean"`` (the default): [mean - a, mean + a], a = ``stick_slip_amplitude``: patches
      of ground lighter and heavier than the declared ``mean`` with zero-mean variation (the
      scenario checks a < mean, so every factor is > 0);
    - ``"biased"``: [mean, mean + a], never lighter than the mean (the draw of the toolkit
      before the ground model was declared, exactly: the same stream and the same numbers).

    Both draw the same count of numbers from ``rng``, so the draws after them (link-force and
    sensor noise) are the same whichever model runs. Returns (K, N), or None without variation.
    """
    if sc.stick_slip_amplitude <= 0:
        return None
    hold = max(1, int(round(sc.stick_slip_hold_s / sc.dt)))
    a, mean = sc.stick_slip_amplitude, sc.ground_mean
    low, high = (mean, mean + a) if sc.ground_model == "biased" else (mean - a, mean + a)
    draws = rng.uniform(low, high, size=(K // hold + 1, N))
    return np.repeat(draws, hold, axis=0)[:K]


def drive_inputs(sc: Scenario, gs: GainSet, path_obj, fm: Formation | None, *, custom_path: bool = False,
                 custom_formation: bool = False, seed: int | None = None,
                 stop_at_s: float | None = None, v_max_at=None) -> DriveInputs:
    """The VRS run and, with a formation, the module start and the seeded draws of a scenario.

    Parameters
    ----------
    sc : Scenario
        The scenario (its duration bounds the run).
    gs : GainSet
        The gain set, overrides applied.
    path_obj : vrs_symbolic.paths.Path
        The path the VRS follows.
    fm : Formation or None
        The formation; ``None`` for a VRS-only run.
    custom_path : bool, default False
        The VRS starts on the path's first point heading along it, at rest, and the modules in
        their slots.
    custom_formation : bool, default False
        The modules start in their slots.
    seed : int, optional
        Noise seed instead of the scenario's.
    stop_at_s : float, optional
        Arc length at which the VRS run stops (one lap of a closed path: its length).
    v_max_at : callable, optional
        A lower VRS speed limit along the path (:func:`vrs_symbolic.sim.vrs.simulate_vrs`).

    Returns
    -------
    DriveInputs
        The VRS run, the module start and the random draws.
    """
    vrs, q_F0 = vrs_motion(sc, gs, path_obj, fm, custom_path=custom_path, stop_at_s=stop_at_s, v_max_at=v_max_at)
    seed = sc.seed if seed is None else check_seed(seed, "seed")
    if fm is None:
        return DriveInputs(vrs, np.zeros((0, 5)), np.zeros((len(vrs), 0, MEASUREMENT_NOISE.size)), None, seed)
    return module_drive(sc, fm, vrs, q_F0, use_listed=not (custom_path or custom_formation), seed=seed)


def vrs_motion(sc: Scenario, gs: GainSet, path_obj, fm: Formation | None, *, custom_path: bool = False,
               stop_at_s: float | None = None, v_max_at=None) -> tuple[VrsTrajectory, np.ndarray]:
    """The VRS run of a scenario and its start pose q_F0 (see :func:`drive_inputs`).

    The VRS does not depend on the modules, so runs that differ only in their modules (a
    campaign's trials) share it; ``fm`` only sets the speed cap of a rate-aware gain set.
    """
    if custom_path:
        q_F0 = np.array([*path_obj.point_at(0.0), path_obj.heading_at(0.0)])
        v0 = 0.0
    else:
        q_F0, v0 = np.asarray(sc.initial_pose, float), sc.initial_speed
    speed_cap = None
    if gs.rate_aware_options.speed_cap and fm is not None:
        # eq (6) capped so that v_F + l_i |omega_F| <= v_module_max for the outermost slot
        speed_cap = (gs.rate_aware.v_module_max, float(np.max(np.abs(fm.slots()[0]))))
    vrs = simulate_vrs(path_obj, gs.pursuit, initial_pose=q_F0, initial_speed=v0, dt=sc.dt, duration=sc.duration_s,
                       substeps=sc.vrs_substeps, lookahead=sc.law.lookahead, reading=sc.law.reading, stop_at_s=stop_at_s,
                       speed_cap=speed_cap, v_max_at=v_max_at)
    return vrs, q_F0


def vrs_recipe(sc: Scenario, gs: GainSet, path_obj, fm: Formation | None, *, v_max_at=None):
    """``(recipe, build)`` of the compiled VRS follower that :func:`vrs_motion` runs for these inputs, or None
    where it runs the Python follower (a speed cap, a speed limit along the path, a path without a table)."""
    from vrs_symbolic.sim.follower import path_follower_recipe

    if (gs.rate_aware_options.speed_cap and fm is not None) or v_max_at is not None:
        return None
    return path_follower_recipe(path_obj, gs.pursuit, sc.vrs_substeps, sc.law.lookahead, sc.law.reading)


def module_drive(sc: Scenario, fm: Formation, vrs: VrsTrajectory, q_F0, *, use_listed: bool = True,
                 seed: int | None = None) -> DriveInputs:
    """The module start and the seeded draws (speed noise, stick-slip ground, link-force noise)
    of a run of ``fm`` on the VRS motion ``vrs`` (see :func:`drive_inputs`)."""
    seed = sc.seed if seed is None else check_seed(seed, "seed")
    X0 = initial_module_states(sc, fm, q_F0, use_listed=use_listed)
    K, N = len(vrs), fm.n_modules
    rng = np.random.default_rng(seed)
    noise = np.zeros((K, N, MEASUREMENT_NOISE.size))
    if sc.speed_noise_mps > 0:
        noise[:, :, MEASUREMENT_NOISE.index("v")] = rng.uniform(-sc.speed_noise_mps, sc.speed_noise_mps, size=(K, N))
    resistance = stick_slip_resistance(sc, rng, K, N)
    # drawn after the others, so that the draws of runs without it are unchanged
    force_noise = (rng.uniform(-sc.link_force_noise_n, sc.link_force_noise_n, size=(K, N, 2))
                   if sc.link_force_noise_n > 0 else None)
    if sc.sensors.noisy:  # last again: runs without a sensor model draw exactly what they drew before
        noise += sensor_errors(sc.sensors, rng, K, N)
    return DriveInputs(vrs, X0, noise, resistance, seed, force_noise)


def sensor_errors(sensors, rng: np.random.Generator, K: int, N: int) -> np.ndarray:
    """(K, N, 5) errors of what the controllers read of X under ``sensors``
    (:class:`vrs_symbolic.scenarios.SensorModel`): Gaussian position errors, replaced by the wider
    outlier ones with the outlier probability; Gaussian heading, speed and yaw-rate errors."""
    err = np.zeros((K, N, MEASUREMENT_NOISE.size))
    ix, iy = MEASUREMENT_NOISE.index("x"), MEASUREMENT_NOISE.index("y")
    position = rng.normal(0.0, 1.0, size=(K, N, 2))
    outlier = rng.random(size=(K, N)) < sensors.outlier_probability
    scale = np.where(outlier, sensors.outlier_sigma_m, sensors.position_sigma_m)
    err[:, :, ix], err[:, :, iy] = position[:, :, 0] * scale, position[:, :, 1] * scale
    for name, sigma in (("th", sensors.heading_sigma_rad), ("v", sensors.speed_sigma_mps),
                        ("omega", sensors.yaw_rate_sigma_radps)):
        err[:, :, MEASUREMENT_NOISE.index(name)] = rng.normal(0.0, 1.0, size=(K, N)) * sigma
    return err

