"""A run's plan: everything a simulation resolves before it steps, built once and frozen.

:func:`~vrs_symbolic.sim.plan_run` resolves the scenario, gain set, path and formation (names, files or objects),
applies the caller's rate, duration and switches, checks every argument (a ParamError,
TypeError or ValueError naming it), merges the gain set's rate-aware and robust switches into the
scenario's law options, scales the link stiffness, and finds the corridor and the slot schedule
through it. :func:`vrs_symbolic.sim.run_plan` then runs the plan, and every other user of a run
(campaign trials, the tuner's cases, the prebuild, software in the loop) reads the same object
instead of re-deriving links, options or switches (after do-mpc's ``setup()`` and acados'
``AcadosOcp``: the problem is stated once, then solved).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from typing import Any


from vrs_symbolic.formation import Formation, load_formation
from vrs_symbolic.params import GainSet, load_gains
from vrs_symbolic.scenarios import Scenario, load_scenario
from vrs_symbolic.sim.drive import check_seed, drive_inputs, vrs_motion  # noqa: F401 (check_seed: re-exported)
from vrs_symbolic.sim.modules import LoopParameters
from vrs_symbolic.symbolic.controllers import LawOptions

__all__ = ["RunPlan", "plan_run", "plan_loop", "resolve_inputs", "GainsOverriddenWarning", "check_seed", "duration_to_path_end",
           "law_options", "law_readings", "with_law", "loop_parameters", "links_active", "admittance_active", "run_facts",
           "PATH_TIME_MARGIN",
           "PATH_TIME_EXTRA_S", "PATH_TIME_CAP_S"]

# A run on a path of one's own lasts long enough to reach its end (open) or close one lap (closed):
# the travel time at the scenario's speed, times a margin (the set-point drops in curves), plus
# the start from rest and the stop, bounded by a cap.
PATH_TIME_MARGIN = 1.5
PATH_TIME_EXTRA_S = 20.0
PATH_TIME_CAP_S = 3600.0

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


def with_law(sc: Scenario, law: str) -> Scenario:
    """``sc`` with the module controller ``law`` (a name of ``CONTROLLERS``; ValueError naming ``law`` otherwise)."""
    from vrs_symbolic.symbolic.controllers import CONTROLLERS

    if not isinstance(law, str) or law not in CONTROLLERS:
        raise ValueError(f"law: expected one of {tuple(CONTROLLERS)}, got {law!r}")
    return sc if sc.controller == law else sc.with_law(controller=law)


def law_options(sc: Scenario, gs: GainSet):
    """The scenario's law options with the gain set's rate-aware and robust switches (all off: the scenario's own)
    and, for the NMPC controller, the gain set's ``[nmpc]`` structure."""
    return sc.law.with_gain_switches(gs.rate_aware_options, gs.robust_options, gs.nmpc_options)


def law_readings(options: LawOptions, speed_cap: bool = False) -> dict:
    """``metrics.json``'s ``config.readings`` of the law ``options``: its variants and module controller,
    with the rate-aware and robust switches on (named, only when one is: a run with all off records
    what it recorded before the switches existed); ``speed_cap``: the VRS speed cap ran (it acts on
    the VRS, not on the module controller)."""
    out = {"lookahead": options.lookahead, "eq5_reading": options.reading, "omega_r": options.omega_r,
           "eq25_resolution": options.resolution, "eq26_mapping": options.mapping, "controller": options.controller.name}
    rate_aware = getattr(options.controller, "rate_aware", None)
    ran = [k for k, on in (rate_aware.to_dict() if rate_aware is not None else {}).items() if on]
    if speed_cap:
        ran = sorted(set(ran) | {"speed_cap"})
    if ran:
        out["rate_aware"] = ran
    robust = getattr(options.controller, "robust", None)
    ran = [k for k, on in (robust.to_dict() if robust is not None else {}).items() if on]
    if ran:
        out["robust"] = ran
    return out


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
                      "eq9_reading": sc.law.admittance if linked else None}}



@dataclass(frozen=True)
class RunPlan:
    """One run, resolved and checked, before it steps (:func:`~vrs_symbolic.sim.plan_run` builds it; frozen).

    Attributes
    ----------
    scenario : Scenario
        The scenario as run (the caller's control rate, plant rate and duration applied).
    gains : GainSet
        The gain set, with the scenario's overrides applied.
    path : vrs_symbolic.paths.Path
        The path the VRS follows.
    formation : Formation or None
        The formation; ``None`` in a VRS-only scenario.
    linked : bool
        The run simulates the formation's links (``links_active``).
    admittance_on : bool
        The eqs (9)-(10) switch (``admittance_active``; acts only linked).
    law_options : LawOptions or None
        The scenario's law options with the gain set's rate-aware and robust switches merged
        (``law_options``): the law that runs; None without a formation.
    loop_parameters : LoopParameters or None
        The numbers of the module loop (``loop_parameters``); None without a formation.
    links : vrs_symbolic.sim.linked.LinkedModules or None
        The formation's links with the scenario's stiffness scale applied; ``None`` unlinked.
    corridor : vrs_symbolic.paths.corridor.Corridor or None
        The free width along the path.
    schedule : vrs_symbolic.schedule.SlotSchedule or None
        The slot schedule through the corridor (None: the fixed formation).
    seed : int or None
        The caller's noise seed (None: the scenario's).
    custom_path, custom_formation : bool
        A path / formation given instead of the scenario's (the VRS and the modules then start
        on the path / in their slots).
    stop_at_s : float or None
        Arc length at which the VRS stops (one lap of a closed custom path).
    duration_source : str
        Where the duration came from: ``"scenario"``, ``"duration_s"`` or ``"path end"``.
    """

    scenario: Scenario
    gains: GainSet
    path: Any
    formation: Formation | None
    linked: bool
    admittance_on: bool
    law_options: LawOptions | None
    loop_parameters: LoopParameters | None
    links: Any = None
    corridor: Any = None
    schedule: Any = None
    seed: int | None = None
    custom_path: bool = False
    custom_formation: bool = False
    stop_at_s: float | None = None
    duration_source: str = "scenario"

    @property
    def inputs(self) -> tuple:
        """``(scenario, gains, path, formation)`` of the run, resolved."""
        return self.scenario, self.gains, self.path, self.formation

    @property
    def dt(self) -> float:
        """float: the control period, s."""
        return self.scenario.dt

    @property
    def substeps(self) -> int:
        """int: RK4 plant substeps per control period."""
        return self.scenario.plant_substeps

    @property
    def run_seed(self) -> int:
        """int: the noise seed the run draws with (the caller's, else the scenario's)."""
        return self.scenario.seed if self.seed is None else self.seed

    @property
    def moving_schedule(self):
        """The slot schedule when it moves the slots (has windows), else None."""
        return self.schedule if self.schedule is not None and self.schedule.windows else None

    @property
    def v_max_at(self):
        """The VRS speed limit along the path that the schedule sets (None without one)."""
        return self.schedule.speed_limit_function(self.gains.pursuit) if self.schedule is not None else None

    @property
    def linked_formation(self) -> Formation | None:
        """The formation with the scenario's link stiffness scale applied (None unlinked)."""
        if not self.linked:
            return None
        return self.formation.with_link_stiffness_scaled(self.scenario.link_stiffness_scale)

    @property
    def facts(self) -> dict:
        """The run facts ``metrics.json``'s ``config`` records (``run_facts``), and whether the
        path and the formation were the caller's."""
        return (run_facts(self.scenario, linked=self.linked, admittance_on=self.admittance_on,
                          duration_source=self.duration_source)
                | {"custom_path": self.custom_path, "custom_formation": self.custom_formation})

    @property
    def readings(self) -> dict:
        """``metrics.json``'s ``config.readings``: the law variants and the module controller of
        the law that runs, with the rate-aware and robust switches that run (named, only when one
        is on: a run with all off records what it recorded before the switches existed)."""
        opts = self.law_options if self.law_options is not None else self.scenario.law
        return law_readings(opts, speed_cap=self.formation is not None and self.gains.rate_aware_options.speed_cap)

    def drive(self, seed: int | None = None):
        """The plan's ``DriveInputs`` (``drive_inputs``): the VRS run, the module start
        and the seeded draws; ``seed``: instead of the plan's."""
        return drive_inputs(self.scenario, self.gains, self.path, self.formation, custom_path=self.custom_path,
                            custom_formation=self.custom_formation, seed=self.seed if seed is None else seed,
                            stop_at_s=self.stop_at_s, v_max_at=self.v_max_at)

    def vrs_recipe(self):
        """``(recipe, build)`` of the compiled VRS follower the run uses, or None (the Python follower)."""
        from vrs_symbolic.sim.drive import vrs_recipe

        return vrs_recipe(self.scenario, self.gains, self.path, self.formation, v_max_at=self.v_max_at)

    def run_recipes(self) -> list:
        """The ``(recipe, build)`` pairs of every compiled Function the run needs: the VRS follower, the loop
        Function (:meth:`loop_recipe`) and the estimator step where the sensors have one."""
        from vrs_symbolic.symbolic.estimator import estimator_step_function

        moving = self.moving_schedule is not None or bool(self.scenario.formation_schedule)
        found = [self.vrs_recipe(), self.loop_recipe(moving)]
        if self.formation is not None and self.scenario.sensors.estimator_params is not None:
            found.append(("estimator_step_function()", estimator_step_function))
        return [r for r in found if r is not None]

    @property
    def controller_alone(self) -> bool:
        """Whether the run compiles the module controller's step by itself and steps the loop around it on the
        VM (a law whose ``compiled_alone`` says so: the NMPC)."""
        return self.formation is not None and self.law_options.controller.compiled_alone

    def loop_recipe(self, moving_slots: bool = False):
        """``(recipe, build)`` of the loop Function the run steps (``vrs_symbolic.sim.compiled.prepare_recipe``):
        the linked formation step, or the module period; the controller's step alone where
        :attr:`controller_alone`; None without a formation."""
        if self.formation is None:
            return None
        if self.controller_alone:
            options = self.law_options
            return f"{options!r}.controller_function()", options.controller_function
        if self.linked:
            from vrs_symbolic.sim.linked import linked_step_recipe

            return linked_step_recipe(self.formation.n_modules, self.links.pairs, self.law_options, self.substeps,
                                      self.links.zero_parameters, moving_slots)
        from vrs_symbolic.sim.modules import module_period_recipe

        return module_period_recipe(self.law_options, self.substeps, moving_slots)


def plan_run(scenario, *, gains=None, path=None, formation=None, seed: int | None = None,
             control_rate_hz: float | None = None, duration_s: float | None = None, links: bool | None = None,
             admittance: bool | None = None, corridor=None, plant_rate_hz: float | None = None,
             law: str | None = None) -> RunPlan:
    """Resolve and check one run (the arguments of :func:`vrs_symbolic.sim.simulate` but the loop's).

    Parameters
    ----------
    scenario, gains, path, formation, seed, control_rate_hz, duration_s, links, admittance, corridor, plant_rate_hz, law
        As for :func:`vrs_symbolic.sim.simulate`.

    Returns
    -------
    RunPlan
        The frozen plan; :func:`vrs_symbolic.sim.run_plan` runs it.

    Raises
    ------
    TypeError, ValueError (ParamError)
        An argument of the wrong kind or out of range, named; ``links`` or ``admittance`` True
        where the run would be unlinked; a formation wider than the corridor without a schedule.
    """
    return _plan(scenario, gains=gains, path=path, formation=formation, seed=seed, control_rate_hz=control_rate_hz,
                 duration_s=duration_s, links=links, admittance=admittance, corridor=corridor,
                 plant_rate_hz=plant_rate_hz, law=law)


def plan_loop(scenario, *, gains=None, path=None, formation=None, seed: int | None = None,
              control_rate_hz: float | None = None, duration_s: float | None = None, links: bool | None = None,
              admittance: bool | None = None, plant_rate_hz: float | None = None, law: str | None = None) -> RunPlan:
    """:func:`plan_run` without the corridor, the slot schedule and the run's warnings: the resolved
    scenario, gains, path, formation, links and law of a run, for those that set one up but do not
    step it through a corridor (the prebuild, the tuners' and the verifier's cases, the planner, the CLI's checks).

    Parameters
    ----------
    scenario, gains, path, formation, seed, control_rate_hz, duration_s, links, admittance, plant_rate_hz, law
        As for :func:`plan_run`.

    Returns
    -------
    RunPlan
        With ``corridor`` and ``schedule`` None.
    """
    return _plan(scenario, gains=gains, path=path, formation=formation, seed=seed, control_rate_hz=control_rate_hz,
                 duration_s=duration_s, links=links, admittance=admittance, plant_rate_hz=plant_rate_hz, law=law,
                 loop_only=True)


def _plan(scenario, *, gains=None, path=None, formation=None, seed=None, control_rate_hz=None, duration_s=None,
          links=None, admittance=None, corridor=None, plant_rate_hz=None, law=None, loop_only: bool = False,
          stacklevel: int = 3) -> RunPlan:
    """:func:`~vrs_symbolic.sim.plan_run`; ``loop_only`` leaves out the corridor, the slot schedule and the warnings
    (the prebuild: the loop Function does not depend on them, and the planner is costly);
    ``stacklevel`` of the warnings, counted from here."""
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
    schedule = None
    if not loop_only:
        # issue 21: a corridor (the scenario's passages, or the caller's) and the slot schedule through it,
        # before the run: a formation wider than the corridor without a schedule is refused here
        if corridor is not None:
            from vrs_symbolic.paths.corridor import Corridor

            if not isinstance(corridor, Corridor):
                raise TypeError(f"corridor: expected a vrs_symbolic.paths.corridor.Corridor or None, got "
                                f"{type(corridor).__name__}: {corridor!r:.60}")
        if corridor is None and path is None:
            corridor = sc.corridor(path_obj)
        if fm is not None:
            from vrs_symbolic.schedule.run import run_schedule

            def vrs_for(sched):  # the VRS as it will run with a schedule's speed limits (it does not depend on the modules)
                return vrs_motion(sc, gs, path_obj, fm, custom_path=path is not None, stop_at_s=stop_at_s,
                                  v_max_at=sched.speed_limit_function(gs.pursuit))[0]

            # linked or not: both loops run moving slots; planned again around the VRS as it runs where needed
            schedule = run_schedule(sc, gs, path_obj, fm, corridor, vrs_for)
    else:
        corridor = None
    if seed is not None:
        seed = check_seed(seed, "seed")
    adm_on = admittance_active(sc, gs, admittance)
    # the law and the loop's numbers of a run with modules (a VRS-only run has neither)
    options = law_options(sc, gs) if fm is not None else None
    params = loop_parameters(sc, gs) if fm is not None else None
    link_set = None
    if linked:
        from vrs_symbolic.sim.linked import LinkedModules
        from vrs_symbolic.sim.step_checks import admittance_discrete_stability

        link_set = LinkedModules.of_formation(fm.with_link_stiffness_scaled(sc.link_stiffness_scale))
        if adm_on and not loop_only:  # eq (9)'s Euler step past its limit runs on and reads as a tracking failure
            stab = admittance_discrete_stability(gs.admittance, sc.dt)
            if not stab.stable:
                warnings.warn(f"admittance: the Euler step of eq (9) at {sc.control_rate_hz:g} Hz is unstable: dt B_a / "
                              f"M_a = {stab.ratio:.4g} >= 2 (M_a = {gs.admittance.M_a:g} kg, B_a = {gs.admittance.B_a:g} "
                              "N s/m); the run will not track (vrs verify fails on it)", stacklevel=stacklevel)
    return RunPlan(sc, gs, path_obj, fm, linked, adm_on, options, params, link_set, corridor,
                   schedule, seed, path is not None, formation is not None, stop_at_s, source)
