"""Closed-loop simulation of a scenario: the VRS path follower, then the modules tracking it.

The VRS does not depend on the modules (the admittance term enters the module references
only), so the VRS is simulated first and its motion at the control instants drives the module
loop. Both loops hold every command over a control period (zero-order hold) and integrate
finer inside it. A run is planned once (:func:`~vrs_symbolic.sim.plan_run`, a frozen :class:`~vrs_symbolic.sim.RunPlan`), then run
(:func:`~vrs_symbolic.sim.run_plan`); :func:`simulate` is the two in one call.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vrs_symbolic.formation import Formation
from vrs_symbolic.params import GainSet
from vrs_symbolic.scenarios import Scenario
from vrs_symbolic.sim.drive import (DriveInputs, drive_inputs, initial_module_states, module_drive, sensor_errors,
                                    stick_slip_resistance, vrs_motion)
from vrs_symbolic.sim.modules import LoopParameters, ModuleTrajectory, check_module_loop, simulate_modules
from vrs_symbolic.sim.plan import (PATH_TIME_CAP_S, PATH_TIME_EXTRA_S, PATH_TIME_MARGIN, GainsOverriddenWarning,
                                   RunPlan, _plan, admittance_active, check_seed, duration_to_path_end, law_options,
                                   links_active, loop_parameters, plan_loop, plan_run, resolve_inputs, run_facts,
                                   with_law)
from vrs_symbolic.sim.vrs import VrsTrajectory

__all__ = ["SimResult", "DriveInputs", "GainsOverriddenWarning", "sensor_errors", "vrs_motion", "module_drive",
           "LoopParameters", "simulate", "plan_loop", "resolve_inputs", "initial_module_states", "drive_inputs", "loop_parameters",
           "law_options", "links_active", "admittance_active", "duration_to_path_end", "prebuild_loop_functions",
           "run_facts", "PATH_TIME_MARGIN", "PATH_TIME_EXTRA_S", "PATH_TIME_CAP_S", "RunPlan", "plan_run", "run_plan",
           "check_seed", "stick_slip_resistance", "with_law"]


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
    seed : int or None
        The noise seed the run used.
    plan : RunPlan or None
        The plan that ran (:func:`~vrs_symbolic.sim.plan_run`): the law options, switches and links the run had.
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
    plan: RunPlan | None = None  # the plan the run ran (None: a result put together by hand)

    def sample(self, name: str) -> np.ndarray:
        """A signal of the run by name (not by position): ``vrs.KEY`` for the VRS log (``vrs.t``,
        ``vrs.x``, ... of ``VrsTrajectory``), else the modules' (``ModuleTrajectory.sample``:
        ``x``, ``q``, ``V``, ``q_r``,
        ``tau``, ``link_force`` ...). An unknown name is a KeyError that lists the known ones."""
        if not isinstance(name, str):
            raise TypeError(f"name: expected a signal name (str), got {type(name).__name__}")
        if name.startswith("vrs."):
            key = name[4:]
            if key not in self.vrs.data:
                raise KeyError(f"name: no VRS signal {key!r}; known: {sorted('vrs.' + k for k in self.vrs.data)}")
            return self.vrs.data[key]
        if self.modules is None:
            raise KeyError(f"name: {name!r} is a module signal, but this run has no modules (VRS only: "
                           f"{sorted('vrs.' + k for k in self.vrs.data)})")
        return self.modules.sample(name)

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


def prebuild_loop_functions(runs, backend: str = "compiled") -> None:
    """Compile, side by side, the loop Functions that :func:`simulate` will run for ``runs``
    (:class:`~vrs_symbolic.sim.RunPlan` objects, scenario names, Scenarios, or (scenario, gains) pairs): the
    compiled VRS follower, the linked formation step or the module period of each plan and the estimator
    step where the sensors have one (:meth:`~vrs_symbolic.sim.RunPlan.run_recipes`). The builds are cached on disk, so worker
    processes started afterwards load them instead of compiling the same code at the same time."""
    from vrs_symbolic.sim.compiled import prepare_recipes

    if backend != "compiled":
        return
    wanted = {}  # recipe -> build: a graph is built only where its recipe's build is not cached
    for run in runs:
        if isinstance(run, RunPlan):
            plan = run
        else:
            scenario, gains = run if isinstance(run, tuple) else (run, None)
            plan = plan_loop(scenario, gains=gains)  # the loop's Function needs no corridor
        # a slot schedule (planned or read; a loop-only plan has not planned it) runs the moving-slot step
        wanted.update(plan.run_recipes())
    prepare_recipes([(recipe, wanted[recipe]) for recipe in sorted(wanted)])


def run_plan(plan: RunPlan, *, drive: DriveInputs | None = None, module_loop: str = "map", backend: str = "compiled",
             module_step=None) -> SimResult:
    """Run a plan (:func:`~vrs_symbolic.sim.plan_run`): the VRS, then the modules, linked or not.

    Parameters
    ----------
    plan : RunPlan
        The resolved run.
    drive : DriveInputs, optional
        The VRS motion, module start and draws (default: ``drive_inputs`` of the plan); a
        campaign passes a shared VRS run with each trial's draws.
    module_loop, backend, module_step
        As for :func:`simulate`.

    Returns
    -------
    SimResult
        The run, with ``plan`` the plan it ran.
    """
    if not isinstance(plan, RunPlan):
        raise TypeError(f"plan: expected a RunPlan (from vrs_symbolic.sim.plan_run), got {type(plan).__name__}")
    t0 = time.perf_counter()
    check_module_loop(module_loop, module_step)
    sc, gs, path_obj, fm = plan.scenario, plan.gains, plan.path, plan.formation
    if drive is None:
        if backend == "compiled" and module_step is None:
            from vrs_symbolic.sim.compiled import build_missing_recipes

            build_missing_recipes(plan.run_recipes())  # a cold cache: the VRS follower and the loop built side by side
        drive = plan.drive()
    if plan.controller_alone and backend == "compiled" and module_step is None:
        from vrs_symbolic.sim.compiled import prepare_recipe

        # the step compiled by itself (built above with the follower), the loop stepped around it on the VM
        moving = plan.moving_schedule is not None or bool(sc.formation_schedule)
        module_step, module_loop = prepare_recipe(*plan.loop_recipe(moving)), "python"
    schedule = plan.moving_schedule
    if fm is not None and plan.corridor is not None:  # the references through a wall: refused before the modules run
        from vrs_symbolic.schedule.run import check_references

        check_references(sc, schedule, drive.vrs, path_obj, plan.corridor, fm)
    result = SimResult(sc, gs, path_obj, drive.vrs, fm, seed=drive.seed, extra=plan.facts, plan=plan)
    if plan.corridor is not None:
        result.extra["corridor"] = plan.corridor
    if schedule is not None:
        result.extra["schedule"] = schedule
    if fm is not None:
        from vrs_symbolic.schedule.run import moving_slots_along

        # a slot schedule: the moving slots (eq (8) in full), linked or not
        slots = moving_slots_along(schedule, drive.vrs, fm) if schedule is not None else fm.slots()
    if plan.linked:
        from vrs_symbolic.sim.linked import simulate_linked_modules
        from vrs_symbolic.sim.step_checks import check_linked_plant_step

        # a plant step past RK4's limit for the stiffest link would blow up and read as a controller failure
        check_linked_plant_step(sc, plan.linked_formation, plan.loop_parameters.plant,
                                np.asarray(drive.X0, float)[:, :3])
        # linked modules share one plant: the formation step is one Function whatever module_loop says
        result.modules = simulate_linked_modules(
            drive.vrs.pose, drive.vrs_velocity, slots, drive.X0, plan.loop_parameters, plan.links,
            dt=sc.dt, substeps=sc.plant_substeps, options=plan.law_options, noise=drive.noise,
            force_noise=drive.force_noise, admittance_on=plan.admittance_on, resistance_scale=drive.resistance,
            divergence_bound_m=sc.divergence_bound_m, latency_periods=sc.sensors.latency_periods, backend=backend,
            module_step=module_step, estimator=sc.sensors.estimator_params)
    elif fm is not None:
        result.modules = simulate_modules(
            drive.vrs.pose, drive.vrs_velocity, slots, drive.X0, plan.loop_parameters, dt=sc.dt,
            substeps=sc.plant_substeps, options=plan.law_options, noise=drive.noise, resistance_scale=drive.resistance,
            divergence_bound_m=sc.divergence_bound_m, latency_periods=sc.sensors.latency_periods,
            module_loop=module_loop, backend=backend, module_step=module_step, estimator=sc.sensors.estimator_params)
    result.wall_time_s = time.perf_counter() - t0
    return result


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
        ``1 / plant_rate_hz`` s, a whole multiple of the control rate. 1000 Hz is the
        reference mode; a scenario below it keeps within its ``plant_tolerance_m`` of it
        (``bench/bench_plant_rate.py`` prints how far each rate moves each scenario).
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

    It is ``run_plan(plan_run(scenario, ...), module_loop=..., backend=..., module_step=...)``:
    :func:`~vrs_symbolic.sim.plan_run` resolves and checks the arguments once, :func:`~vrs_symbolic.sim.run_plan` runs the plan.

    Examples
    --------
    >>> from vrs_symbolic import simulate
    >>> result = simulate("fig6", duration_s=5.0)
    >>> result.diverged
    False
    """
    t0 = time.perf_counter()
    check_module_loop(module_loop, module_step)  # before any work, linked or not
    plan = _plan(scenario, gains=gains, path=path, formation=formation, seed=seed, control_rate_hz=control_rate_hz,
                 duration_s=duration_s, links=links, admittance=admittance, corridor=corridor,
                 plant_rate_hz=plant_rate_hz, law=law)
    result = run_plan(plan, module_loop=module_loop, backend=backend, module_step=module_step)
    result.wall_time_s = time.perf_counter() - t0
    return result
