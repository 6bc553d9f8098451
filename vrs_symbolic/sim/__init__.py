"""Closed-loop simulation of a scenario: the VRS path follower, then the modules tracking it.

The VRS does not depend on the modules (the admittance term enters the module references
only), so the VRS is simulated first and its motion at the control instants drives the module
loop. Both loops hold every command over a control period (zero-order hold) and integrate
finer inside it.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vrs_symbolic.formation import Formation, load_formation
from vrs_symbolic.params import GainSet, ParamError, load_gains
from vrs_symbolic.scenarios import Scenario, load_scenario
from vrs_symbolic.sim.modules import LoopParameters, ModuleTrajectory, check_module_loop, simulate_modules
from vrs_symbolic.sim.vrs import VrsTrajectory, simulate_vrs
from vrs_symbolic.symbolic.layouts import MEASUREMENT_NOISE

__all__ = ["SimResult", "DriveInputs", "GainsOverriddenWarning", "sensor_errors", "vrs_motion", "module_drive", "LoopParameters", "simulate", "resolve_inputs", "initial_module_states",
           "drive_inputs", "vrs_motion", "module_drive", "loop_parameters", "law_options", "with_law", "links_active", "admittance_active", "duration_to_path_end", "prebuild_loop_functions", "run_facts", "PATH_TIME_MARGIN", "PATH_TIME_EXTRA_S",
           "PATH_TIME_CAP_S"]

# A run on a path of one's own lasts long enough to reach its end (open) or close one lap (closed):
# the travel time at the scenario's speed, times a margin (the set-point drops in curves), plus
# the start from rest and the stop, bounded by a cap.
PATH_TIME_MARGIN = 1.5
PATH_TIME_EXTRA_S = 20.0
PATH_TIME_CAP_S = 3600.0


@dataclass
class SimResult:
    """One simulated run: its inputs, the VRS log and, with a formation, the module log.

    Attributes
    ----------
    scenario : Scenario
        The scenario as run (with any rate or duration replaced).
    gains : GainSet
        The gain set, with the scenario's overrides applied.
    path : vrs_symbolic.paths.Path
        The path the VRS followed.
    vrs : VrsTrajectory
        The VRS at the control instants.
    formation : Formation or None
        The formation; ``None`` in a VRS-only scenario.
    modules : ModuleTrajectory or None
        The module states, references, errors and torques; ``None`` without a formation.
    wall_time_s : float
        Wall time of the run, s.
    extra : dict
        Run facts for ``metrics.json``'s ``config`` (``duration_source``, ``duration_bound_s``).
    """

    scenario: Scenario
    gains: GainSet
    path: Any
    vrs: VrsTrajectory
    formation: Formation | None = None
    modules: ModuleTrajectory | None = None
    wall_time_s: float = 0.0
    extra: dict = field(default_factory=dict)
    seed: int | None = None  # the noise seed the run used (the scenario's, or the one given)

    @property
    def diverged(self) -> bool:
        """The run diverged: the VRS lost its path (:func:`vrs_symbolic.sim.vrs.lost_path`) or
        blew up, or a module left the divergence bound."""
        return bool(self.vrs.diverged or self.vrs.lost_path or (self.modules is not None and self.modules.diverged))

    @property
    def t(self) -> np.ndarray:
        """ndarray: the control instants of the run, s."""
        return self.vrs["t"][: self.n_steps]

    @property
    def n_steps(self) -> int:
        """int: number of control instants logged."""
        return self.modules.k_end if self.modules is not None else len(self.vrs)


def resolve_inputs(scenario, *, gains=None, path=None, formation=None):
    """Scenario, gain set, path and formation from names, files or objects."""
    from vrs_symbolic.paths import Path

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if gains is not None and not isinstance(gains, (GainSet, str, os.PathLike)):
        raise TypeError(f"gains: expected a GainSet, a gain-set name or a .toml path, got {type(gains).__name__}: "
                        f"{gains!r:.60}")
    if formation is not None and not isinstance(formation, (Formation, str, os.PathLike)):
        raise TypeError(f"formation: expected a Formation, a formation name or a .toml path, got "
                        f"{type(formation).__name__}: {formation!r:.60}")
    if path is not None and not isinstance(path, Path):
        hint = f" (read a waypoint file with Path.from_csv({path!r:.60}))" if isinstance(path, (str, os.PathLike)) else ""
        raise TypeError(f"path: expected a vrs_symbolic.paths.Path, got {type(path).__name__}{hint}")
    gs = gains if isinstance(gains, GainSet) else load_gains(gains if gains is not None else sc.gains)
    if gains is not None:
        _warn_overridden(sc, gs)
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


class GainsOverriddenWarning(UserWarning):
    """A scenario's ``overrides`` replace values of a gain set the caller chose."""


def _warn_overridden(sc: Scenario, gs: GainSet) -> None:
    """Say which values of a gain set the user chose are replaced by the scenario's overrides."""
    changed = [f"{table}.{key} = {value:g} (the gain set has {getattr(getattr(gs, table), key):g})"
               for table, values in sc.overrides.items() for key, value in values.items()
               if table in GainSet._blocks and key in getattr(gs, table).layout()
               and float(value) != getattr(getattr(gs, table), key)]
    if changed:
        warnings.warn(f"gains: scenario {sc.name!r} sets {', '.join(changed)}; its overrides apply to every gain set "
                      "(recorded as config.gains_overrides)", GainsOverriddenWarning, stacklevel=3)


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


def check_seed(value, name: str = "seed") -> int:
    """``value`` as a seed of numpy's generator (an integer >= 0), else a ParamError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ParamError(f"{name}: expected an integer >= 0, got {value!r} ({type(value).__name__})")
    if value < 0:
        raise ParamError(f"{name}: expected an integer >= 0, got {value!r}")
    return int(value)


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


def duration_to_path_end(path, pursuit) -> float:
    """Simulated-time bound for a run to the end of ``path`` (open) or one lap of it (closed).

    Parameters
    ----------
    path : vrs_symbolic.paths.Path
        The path; its ``length`` is one lap of a closed path.
    pursuit : PursuitGains
        The VRS follower's gains; ``v_max`` is the scenario's straight-line speed.

    Returns
    -------
    float
        ``min(PATH_TIME_CAP_S, PATH_TIME_MARGIN * length / v_max + PATH_TIME_EXTRA_S)``, s.
    """
    travel = path.length / pursuit.v_max
    return float(min(PATH_TIME_CAP_S, PATH_TIME_MARGIN * travel + PATH_TIME_EXTRA_S))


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
                       substeps=sc.vrs_substeps, lookahead=sc.lookahead, reading=sc.reading, stop_at_s=stop_at_s,
                       speed_cap=speed_cap, v_max_at=v_max_at)
    return vrs, q_F0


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


def with_law(sc: Scenario, law: str) -> Scenario:
    """``sc`` with the module controller ``law`` (a name of ``CONTROLLERS``; ValueError naming ``law`` otherwise)."""
    from vrs_symbolic.symbolic.controllers import CONTROLLERS

    if not isinstance(law, str) or law not in CONTROLLERS:
        raise ValueError(f"law: expected one of {tuple(CONTROLLERS)}, got {law!r}")
    return sc if sc.controller == law else sc.replace(controller=law)


def law_options(sc: Scenario, gs: GainSet):
    """The scenario's law options with the gain set's rate-aware and robust switches (all off: the scenario's own)
    and, for the NMPC controller, the gain set's ``[nmpc]`` structure."""
    options = sc.law_options
    if gs.rate_aware_options.kinematic:
        options = options.with_rate_aware(gs.rate_aware_options)
    return options.with_robust(gs.robust_options).with_nmpc(gs.nmpc_options)


def loop_parameters(sc: Scenario, gs: GainSet) -> LoopParameters:
    """The numbers of a scenario's module loop: the gain set and, for the baseline, its PID gains."""
    return LoopParameters.from_gain_set(gs, sc.controller_pid)


def _as_float(name: str, value) -> float:
    """``float(value)``, with TypeError / ValueError naming ``name`` (never an OverflowError)."""
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name}: expected a finite number, got an integer of {len(str(value))} digits") from None
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a number, got {type(value).__name__}: {value!r:.60}") from None


def links_active(sc: Scenario, fm: Formation | None, links: bool | None = None) -> bool:
    """Whether a run simulates its formation's links: ``links`` (None: the scenario's
    ``[links] enabled``) and the formation has some."""
    if links is not None and not isinstance(links, bool):
        raise TypeError(f"links: expected True, False or None, got {links!r}")
    wanted = sc.links_enabled if links is None else links
    return bool(wanted and fm is not None and fm.n_links > 0)


def admittance_active(sc: Scenario, gs: GainSet, admittance: bool | None = None) -> bool:
    """The admittance switch of a run: ``admittance``, else the scenario's, else the gain set's."""
    if admittance is not None and not isinstance(admittance, bool):
        raise TypeError(f"admittance: expected True, False or None, got {admittance!r}")
    if admittance is not None:
        return admittance
    return gs.admittance_on if sc.admittance is None else sc.admittance


def run_facts(sc: Scenario, *, linked: bool, admittance_on: bool, duration_source: str = "scenario") -> dict:
    """The facts of a run that ``metrics.json``'s ``config`` records beside the scenario: where its
    duration came from, its bound, and whether it ran linked (with the eq (9) switch and reading)."""
    return {"duration_source": duration_source, "duration_bound_s": sc.duration_s,
            "links": {"enabled": bool(linked), "admittance": bool(admittance_on) if linked else None,
                      "eq9_reading": sc.admittance_reading if linked else None}}


def prebuild_loop_functions(runs, backend: str = "compiled") -> None:
    """Compile, side by side, the loop Functions that :func:`simulate` will run for ``runs``
    (scenario names, Scenarios, or (scenario, gains) pairs): the linked formation step or the
    module period of each, with the gain set's law options, and the estimator step where the
    sensors have one. The builds are cached on disk, so worker processes started afterwards
    load them instead of compiling the same code at the same time."""
    from vrs_symbolic.sim.compiled import prepare_recipes
    from vrs_symbolic.sim.linked import LinkedModules, linked_step_recipe
    from vrs_symbolic.sim.modules import module_period_recipe
    from vrs_symbolic.symbolic.estimator import estimator_step_function

    if backend != "compiled":
        return
    wanted = {}  # recipe -> build: a graph is built only where its recipe's build is not cached
    for run in runs:
        scenario, gains = run if isinstance(run, tuple) else (run, None)
        sc, gs, _, fm = resolve_inputs(scenario, gains=gains)
        if fm is None:
            continue
        options = law_options(sc, gs)
        if links_active(sc, fm):
            links = LinkedModules.of_formation(fm.with_link_stiffness_scaled(sc.link_stiffness_scale))
            recipe, build = linked_step_recipe(fm.n_modules, links.pairs, options, sc.plant_substeps,
                                               links.zero_parameters)
        else:
            recipe, build = module_period_recipe(options, sc.plant_substeps)
        wanted[recipe] = build
        if sc.sensors.estimator_params is not None:
            wanted["estimator_step_function()"] = estimator_step_function
    prepare_recipes([(recipe, wanted[recipe]) for recipe in sorted(wanted)])


def simulate(scenario, *, gains=None, path=None, formation=None, seed: int | None = None,
             module_loop: str = "map", backend: str = "compiled", module_step=None,
             control_rate_hz: float | None = None, duration_s: float | None = None,
             links: bool | None = None, admittance: bool | None = None, corridor=None,
             plant_rate_hz: float | None = None, law: str | None = None) -> SimResult:
    """Simulate a scenario: the VRS follows its path, the modules track their slots.

    Parameters
    ----------
    scenario : str, path-like or Scenario
        A shipped scenario name (``vrs list scenario``), a scenario TOML file or a
        :class:`~vrs_symbolic.scenarios.Scenario`.
    gains : str, path-like or GainSet, optional
        Gain set instead of the scenario's: a name in ``gains/``, a TOML file or a
        :class:`~vrs_symbolic.params.GainSet`. The scenario's overrides still apply.
    path : vrs_symbolic.paths.Path, optional
        Path instead of the scenario's. The VRS then starts on its first point, heading along
        it, at rest, with the modules in their slots; unless ``duration_s`` is given the run
        lasts until the end of an open path or one lap of a closed one
        (:func:`duration_to_path_end` bounds it).
    formation : str, path-like or Formation, optional
        Formation instead of the scenario's (the modules then start in their slots).
    seed : int, optional
        Noise seed instead of the scenario's.
    module_loop : {"map", "python"}, default "map"
        Step the modules with the module period mapped (one call per period), or module by
        module from a Python loop.
    backend : {"compiled", "vm"}, default "compiled"
        Evaluate the loop Functions compiled to native code (falling back to the CasADi
        virtual machine without a C compiler), or on the virtual machine.
    module_step : callable, optional
        Replaces the CasADi controller step inside the module period (only with
        ``module_loop="python"``), for example the generated C.
    control_rate_hz : float, optional
        Control rate instead of the scenario's, Hz.
    duration_s : float, optional
        Bound on the simulated time instead of the scenario's (or the path's), s.
    links : bool, optional
        Simulate the formation's physical links (None: the scenario's ``[links] enabled``, on
        by default; a formation without links runs unlinked either way). Linked modules share
        one plant (:func:`vrs_symbolic.sim.linked.simulate_linked_modules`): the formation step
        is one Function whatever ``module_loop`` says.
    admittance : bool, optional
        The eqs (9)-(10) switch (None: the scenario's, else the gain set's).
    corridor : vrs_symbolic.paths.corridor.Corridor, optional
        The free width along the path (default: the scenario's ``[[passage]]`` tables, or its
        csv path's width columns; none with ``path``). A formation wider than the corridor runs
        the scenario's ``[formation_schedule]`` (moving slots) or is refused (ParamError).
    plant_rate_hz : float, optional
        Plant integration rate instead of the scenario's ``plant_rate_hz``, Hz: RK4 substeps of
        ``1 / plant_rate_hz`` s, a whole multiple of the control rate. Every shipped scenario
        declares 1000 Hz, the reference mode; ``bench/bench_plant_rate.py`` prints how far a
        coarser plant moves each scenario's metrics from it.
    law : str, optional
        The module controller instead of the scenario's ``controller`` (a name of
        ``vrs_symbolic.symbolic.controllers.CONTROLLERS``: ``"vrs_asmc"``, ``"individual_pid"``,
        ``"nmpc"``); the NMPC takes its weights and structure from the gain set's ``[nmpc]``.

    Returns
    -------
    SimResult
        The run; :func:`vrs_symbolic.runner.write_outputs` writes it to a folder.

    Notes
    -----
    The module controller is the scenario's ``controller`` (or ``law``): ``"vrs_asmc"`` (the paper's),
    ``"individual_pid"`` (the Fig. 11 baseline of ref. [4], reconstructed) or ``"nmpc"`` (a per-module
    tracking NMPC, ``vrs_symbolic.symbolic.nmpc``).

    Examples
    --------
    >>> from vrs_symbolic import simulate
    >>> result = simulate("fig6", duration_s=5.0)
    >>> result.diverged
    False
    """
    t0 = time.perf_counter()
    check_module_loop(module_loop, module_step)  # before any work, linked or not
    sc, gs, path_obj, fm = resolve_inputs(scenario, gains=gains, path=path, formation=formation)
    rates = {k: _as_float(k, v) for k, v in (("control_rate_hz", control_rate_hz), ("plant_rate_hz", plant_rate_hz))
             if v is not None}
    if rates:  # both at once: the plant rate is checked against the new control rate
        sc = sc.replace(**rates)
    if law is not None:
        sc = with_law(sc, law)
    stop_at_s, source = None, "scenario"
    if duration_s is not None:
        sc, source = sc.replace(duration_s=_as_float("duration_s", duration_s)), "duration_s"
    elif path is not None:
        sc, source = sc.replace(duration_s=duration_to_path_end(path_obj, gs.pursuit)), "path end"
        stop_at_s = path_obj.length if path_obj.closed else None
    linked = links_active(sc, fm, links)
    if not linked and (links is True or admittance is True):  # they would do nothing: say so (as the CLI does)
        where = ("the scenario has no formation" if fm is None else f"formation {fm.name!r} has no links"
                 if fm.n_links == 0 else "links=False" if links is False else "the scenario's [links] are off")
        name = "links" if links is True else "admittance"
        raise ValueError(f"{name}: True, but {where}; the run would be unlinked all the same"
                         + ("" if name == "links" else " (the admittance acts on the sensed link forces)"))
    # issue 21: a corridor (the scenario's passages, or the caller's) and the slot schedule through it,
    # before the run: a formation wider than the corridor without a schedule is refused here
    if corridor is None and path is None:
        corridor = sc.corridor(path_obj)
    schedule = None
    if fm is not None:
        from vrs_symbolic.schedule.run import run_schedule

        schedule = run_schedule(sc, gs, path_obj, fm, corridor)  # linked or not: both loops run moving slots
    v_max_at = schedule.speed_limit_function(gs.pursuit) if schedule is not None else None
    drive = drive_inputs(sc, gs, path_obj, fm, custom_path=path is not None, custom_formation=formation is not None,
                         seed=seed, stop_at_s=stop_at_s, v_max_at=v_max_at)
    if fm is not None and corridor is not None:  # the references through a wall: refused before the modules run
        from vrs_symbolic.schedule.run import check_references

        check_references(sc, schedule if schedule is not None and schedule.windows else None, drive.vrs, path_obj,
                         corridor, fm)
    adm_on = admittance_active(sc, gs, admittance)
    result = SimResult(sc, gs, path_obj, drive.vrs, fm, seed=drive.seed,
                       extra=run_facts(sc, linked=linked, admittance_on=adm_on, duration_source=source)
                       | {"custom_path": path is not None, "custom_formation": formation is not None})
    if corridor is not None:
        result.extra["corridor"] = corridor
    if schedule is not None and schedule.windows:
        from vrs_symbolic.schedule.run import moving_slots_along

        result.extra["schedule"] = schedule
    if linked:
        from vrs_symbolic.sim.linked import LinkedModules, simulate_linked_modules
        from vrs_symbolic.sim.step_checks import check_linked_plant_step

        if adm_on:  # eq (9)'s Euler step past its limit runs on and reads as a tracking failure
            from vrs_symbolic.sim.step_checks import admittance_discrete_stability

            stab = admittance_discrete_stability(gs.admittance, sc.dt)
            if not stab.stable:
                warnings.warn(f"admittance: the Euler step of eq (9) at {sc.control_rate_hz:g} Hz is unstable: dt B_a / "
                              f"M_a = {stab.ratio:.4g} >= 2 (M_a = {gs.admittance.M_a:g} kg, B_a = {gs.admittance.B_a:g} "
                              "N s/m); the run will not track (vrs verify fails on it)", stacklevel=2)
        # a plant step past RK4's limit for the stiffest link would blow up and read as a controller failure
        check_linked_plant_step(sc, fm.with_link_stiffness_scaled(sc.link_stiffness_scale), loop_parameters(sc, gs).plant,
                                np.asarray(drive.X0, float)[:, :3])
        # linked modules share one plant: the formation step is one Function whatever module_loop says
        slots = moving_slots_along(schedule, drive.vrs, fm) if "schedule" in result.extra else fm.slots()
        result.modules = simulate_linked_modules(
            drive.vrs.pose, drive.vrs_velocity, slots, drive.X0, loop_parameters(sc, gs), LinkedModules.of_formation(fm.with_link_stiffness_scaled(sc.link_stiffness_scale)),
            dt=sc.dt, substeps=sc.plant_substeps, options=law_options(sc, gs), noise=drive.noise,
            force_noise=drive.force_noise, admittance_on=adm_on, resistance_scale=drive.resistance,
            divergence_bound_m=sc.divergence_bound_m, latency_periods=sc.sensors.latency_periods, backend=backend,
            module_step=module_step, estimator=sc.sensors.estimator_params)
    elif fm is not None:
        # a slot schedule: the moving-slot module period (eq (8) in full), fed the slots the linked run takes
        slots = moving_slots_along(schedule, drive.vrs, fm) if "schedule" in result.extra else fm.slots()
        result.modules = simulate_modules(
            drive.vrs.pose, drive.vrs_velocity, slots, drive.X0, loop_parameters(sc, gs), dt=sc.dt,
            substeps=sc.plant_substeps, options=law_options(sc, gs), noise=drive.noise, resistance_scale=drive.resistance,
            divergence_bound_m=sc.divergence_bound_m, latency_periods=sc.sensors.latency_periods,
            module_loop=module_loop, backend=backend, module_step=module_step, estimator=sc.sensors.estimator_params)
    result.wall_time_s = time.perf_counter() - t0
    return result
