"""The deformation planner run for a scenario as ``vrs plan`` runs it: the scenario's path,
formation, gains and corridor resolved as the simulator resolves them, then
:func:`~vrs_symbolic.schedule.planner.plan_passage`.

In the simulator's package, above the planner: the planner (``vrs_symbolic.schedule``) imports
nothing of the simulator, which runs it for a scenario's ``[formation_schedule]``; here the
scenario is resolved as the simulator resolves it, and its VRS run to plan again around it.
"""

from __future__ import annotations

from typing import Any

from vrs_symbolic.params import ParamError
from vrs_symbolic.schedule.planner import PlannerSettings, PlanResult, certified_module_speed, plan_passage  # noqa: F401

__all__ = ["plan_scenario", "schedule_for"]


def plan_scenario(scenario, *, gains=None, path=None, formation=None, corridor=None,
                  settings: PlannerSettings = PlannerSettings()) -> tuple[PlanResult, Any]:
    """Plan the slot schedule of a scenario's formation through its corridor.

    Parameters
    ----------
    scenario : Scenario or str
        With ``[[passage]]`` tables, or a ``csv`` path whose file has width columns.
    gains, path, formation : optional
        As :func:`vrs_symbolic.sim.simulate` (names, files or objects).
    corridor : Corridor, optional
        Instead of the scenario's (needed with ``path``: e.g. the widths of its CSV file).
    settings : PlannerSettings

    Returns
    -------
    (PlanResult, Corridor)

    Raises
    ------
    ParamError
        No formation, or no corridor (the scenario names no passage and its path no widths).
    """
    from vrs_symbolic.sim import plan_loop

    run = plan_loop(scenario, gains=gains, path=path, formation=formation)  # the corridor is the planner's
    sc, gs, path_obj, fm = run.scenario, run.gains, run.path, run.formation
    table = sc.formation_schedule
    if settings == PlannerSettings():  # the defaults: the scenario's [formation_schedule] settings, where it has some
        settings = PlannerSettings(**{k: table[k] for k in ("margin_m", "transition_m", "station_ds_m") if k in table})
    if fm is None:
        raise ParamError(f"scenario {sc.name!r}: no formation to plan for (a VRS-only scenario)")
    if corridor is None and path is None:
        corridor = sc.corridor(path_obj)
    if corridor is None:
        raise ParamError(f"scenario {sc.name!r}: no corridor: expected [[passage]] tables or a csv path with a width_m "
                         "column or the pair w_tr_right_m, w_tr_left_m")
    result = plan_passage(fm, path_obj, corridor, v_vrs=gs.pursuit.v_max,
                          v_module_max=certified_module_speed(gs, sc.control_rate_hz), settings=settings)
    if result.schedule is not None and path is None:
        # the schedule is planned for a VRS on its path: the scenario's VRS as it runs (pure pursuit cuts
        # point corners) may take the references through a wall; vrs simulate refuses that run, say so now
        from vrs_symbolic.schedule.run import reference_clearance
        from vrs_symbolic.sim import vrs_motion

        from vrs_symbolic.schedule.vrs_aware import plan_around_vrs

        def vrs_for(schedule):
            return vrs_motion(sc, gs, path_obj, fm, v_max_at=schedule.speed_limit_function(gs.pursuit))[0]

        if corridor.bounded:  # planned again around the VRS as it runs, where it takes a reference past a wall
            result, vrs, found = plan_around_vrs(result, formation=fm, path=path_obj, corridor=corridor,
                                                 v_vrs=gs.pursuit.v_max, settings=settings, vrs_for=vrs_for,
                                                 v_module_max=certified_module_speed(gs, sc.control_rate_hz))
        else:
            vrs = vrs_for(result.schedule)
            found = reference_clearance(result.schedule if result.schedule.windows else None, vrs, path_obj, corridor, fm)
        if found is not None:
            result.windows.append({"vrs_reference_clearance": found})
            if found["clearance_m"] < 0:
                result.warning = (f"the scenario's VRS, cutting the path by {abs(found['vrs_offset_m']):.3f} m at s = "
                                  f"{found['s_m']:.2f} m, takes the reference of module {found['module']!r} "
                                  f"{-found['clearance_m']:.3f} m past a wall: vrs simulate refuses this run (the "
                                  "schedule is for a VRS on the path)")
    if result.schedule is not None:
        result.schedule.meta.update({"scenario": sc.name, "gains": sc.gains if gains is None else str(gains)})
    return result, corridor


def schedule_for(source, *, where: str = "schedule"):
    """The slot schedule ``source`` names: a schedule file (``vrs plan --out``), or a scenario's.

    Parameters
    ----------
    source : str or path-like
        A ``.toml`` written by ``vrs plan`` (it has ``modules``), or a scenario (name or file)
        with a ``[formation_schedule]``: its ``file``, or planned as ``vrs plan`` plans it
        (``plan = true``).
    where : str
        Names the argument in messages.

    Returns
    -------
    SlotSchedule

    Raises
    ------
    ParamError
        A scenario without ``[formation_schedule]``; a plan the planner finds infeasible (its
        answer); a schedule with no window (nothing moves: nothing to interpolate).
    """
    import os
    from pathlib import Path

    from vrs_symbolic.params import read_toml
    from vrs_symbolic.scenarios import load_scenario
    from vrs_symbolic.schedule.schedule import SlotSchedule, load_schedule

    if not isinstance(source, (str, os.PathLike)):
        raise TypeError(f"{where}: expected a schedule file or a scenario name, got {type(source).__name__}")
    file = Path(source)
    if file.suffix == ".toml" and file.is_file():
        data = read_toml(file, "slot schedule or scenario")
        if "modules" in data:
            schedule = SlotSchedule.from_dict(data, source=str(file))
            if not schedule.windows:
                raise ParamError(f"{where} {str(source)!r}: the schedule has no window (the fixed formation: nothing "
                                 "to interpolate)")
            return schedule
    try:
        sc = load_scenario(source)
    except (ParamError, ValueError) as exc:  # named after the argument, with the loader's answer
        raise ParamError(f"{where}: {str(source)!r} is neither a schedule file (vrs plan --out) nor a scenario: "
                         f"{exc}") from None
    table = dict(sc.formation_schedule)
    if "file" in table:
        schedule = load_schedule(table["file"])
    elif table.get("plan"):
        result, _ = plan_scenario(sc)
        if not result.feasible:
            raise ParamError(f"{where} {str(source)!r}: formation_schedule.plan: {result.message}")
        schedule = result.schedule
    else:
        raise ParamError(f"{where} {str(source)!r}: expected a slot schedule file (vrs plan --out) or a scenario with "
                         "a [formation_schedule] (file = ... or plan = true); scenario "
                         f"{sc.name!r} has none")
    if not schedule.windows:
        raise ParamError(f"{where} {str(source)!r}: the schedule has no window (the corridor bounds nothing the "
                         "formation does not fit: nothing to interpolate)")
    return schedule
