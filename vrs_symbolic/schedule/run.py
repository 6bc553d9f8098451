"""A slot schedule in a simulation: which schedule a run takes, its moving slots, its passage figures.

* :func:`nominal_fit` -- does the fixed formation fit the corridor (no schedule needed)?
* :func:`run_schedule` -- the schedule of a run: the scenario's ``[formation_schedule]`` file,
  or planned (``plan = true``); a corridor the fixed formation does not fit without a schedule
  is refused (a ParamError naming the station), never run through a wall;
* :func:`moving_slots_along` -- the (K, 6, N) moving slots of a VRS run;
* :func:`check_references` -- before the modules run: the module references (the VRS as it
  actually moves, the slots of the schedule) inside the corridor, or a ParamError naming the
  instant, the arc length and how far the VRS is off its path (the planner plans the slots for a
  VRS on the path; a VRS that cuts a sharp corner takes its references through a wall);
* :func:`passage_metrics` -- ``corridor_min_clearance_m``, ``corridor_violation_s`` and the
  transition figures of ``metrics.json`` (null without a corridor).
"""

from __future__ import annotations

import math

import numpy as np

from vrs_symbolic.params import ParamError

from vrs_symbolic.schedule.vrs_aware import reference_clearance, reference_clearances  # noqa: F401 (re-exported)

__all__ = ["nominal_fit", "run_schedule", "moving_slots_along", "passage_metrics", "refuse_passages",
           "reference_clearance", "reference_clearances", "check_references", "PASSAGE_METRIC_KEYS"]

PASSAGE_METRIC_KEYS = ("corridor_min_clearance_m", "corridor_violation_s", "transition_s",
                       "transition_mean_pos_err_m", "transition_max_pos_err_m", "transition_link_stretch_max_m")


def nominal_fit(formation, corridor) -> tuple[bool, float | None, float | None]:
    """``(fits, station, shortfall)``: whether the fixed formation's footprints stay inside ``corridor``.

    Conservative as the planner (:func:`~vrs_symbolic.schedule.planner.tight_spans`, no margin):
    ``station`` is where the first stretch it does not fit starts and ``shortfall`` (m) how far a
    footprint reaches past a wall there.
    """
    from vrs_symbolic.schedule.planner import tight_spans

    spans = tight_spans(formation, corridor)
    if not spans:
        return True, None, None
    return False, spans[0][0], spans[0][2]


def run_schedule(sc, gs, path, formation, corridor, vrs_for=None):
    """The slot schedule a run of ``sc`` takes (None: the fixed formation).

    ``vrs_for(schedule) -> VrsTrajectory`` (optional): the VRS run with a schedule's speed limits;
    given, a planned schedule is planned again around the VRS as it runs where the VRS takes a
    reference past a wall (:func:`~vrs_symbolic.schedule.vrs_aware.plan_around_vrs`).

    Raises
    ------
    ParamError
        The corridor is narrower than the fixed formation and the scenario gives no
        ``[formation_schedule]``; the planner finds none (its answer); a schedule file made for
        another formation.
    """
    from vrs_symbolic.schedule.planner import PlannerSettings, certified_module_speed, plan_passage
    from vrs_symbolic.schedule.schedule import load_schedule

    table = dict(getattr(sc, "formation_schedule", {}) or {})
    if "file" in table:
        schedule = load_schedule(table["file"])
        schedule.check_formation(formation, where=f"formation_schedule.file {table['file']!r}")
        return schedule
    if corridor is None or formation is None:
        return None
    if table.get("plan"):
        settings = PlannerSettings(**{k: table[k] for k in ("margin_m", "transition_m", "station_ds_m") if k in table})
        result = plan_passage(formation, path, corridor, v_vrs=gs.pursuit.v_max,
                              v_module_max=certified_module_speed(gs, sc.control_rate_hz), settings=settings)
        if not result.feasible:
            raise ParamError(f"scenario {sc.name!r} formation_schedule.plan: {result.message}")
        if vrs_for is not None and corridor.bounded:
            from vrs_symbolic.schedule.vrs_aware import plan_around_vrs

            result, _, _ = plan_around_vrs(result, formation=formation, path=path, corridor=corridor,
                                           v_vrs=gs.pursuit.v_max, v_module_max=certified_module_speed(gs, sc.control_rate_hz),
                                           settings=settings, vrs_for=vrs_for)
        return result.schedule
    fits, station, short = nominal_fit(formation, corridor)
    if not fits:
        raise ParamError(f"scenario {sc.name!r}: formation {formation.name!r} does not fit the corridor: at s = "
                         f"{station:.2f} m a footprint reaches {short:.3f} m past a wall; give the scenario "
                         "[formation_schedule] plan = true, or file = \"slots.toml\" from vrs plan")
    return None


def moving_slots_along(schedule, vrs, formation) -> np.ndarray:
    """(K, 6, N) the moving slots of a VRS run: the schedule at the VRS's arc length s_k.

    s-dot is the VRS speed and s-ddot its acceleration command (the VRS heads along the path).
    """
    s, v, a = vrs["s"], vrs["v"], vrs["accel"]
    return np.stack([schedule.slots_at(float(s[k]), float(v[k]), float(a[k])) for k in range(len(s))])


def check_references(sc, schedule, vrs, path, corridor, formation) -> dict | None:
    """ParamError when a module reference's footprint leaves the corridor (:func:`reference_clearance`).

    The planner places the slots for a VRS on its path, heading along it; the VRS's path
    follower (pure pursuit; eq (5)'s look-ahead keeps k_kappa L0 at rest) cuts a sharp corner,
    and its references with it, by about as much at any speed (exp1's 135 deg corner: about
    0.6 m at 1, 0.5 and 0.3 m/s). Such a run is
    refused before the modules run (it would take them through a wall); returns the figures
    otherwise (None without a corridor).
    """
    found = reference_clearance(schedule, vrs, path, corridor, formation)
    if found is None or found["clearance_m"] >= 0.0:
        return found
    note = None if schedule is None else schedule.meta.get("replanned_around_vrs")
    replanned = f"; planned again around the VRS as it runs, it {note}" if isinstance(note, str) else ""
    raise ParamError(
        f"scenario {sc.name!r}: the references of formation {formation.name!r} leave the corridor: at t = "
        f"{found['k'] * sc.dt:.1f} s (VRS at s = {found['s_m']:.2f} m) module {found['module']!r} (its footprint) reaches "
        f"{-found['clearance_m']:.3f} m past a wall, with the VRS {abs(found['vrs_offset_m']):.3f} m off its path and "
        f"{math.degrees(abs(found['vrs_heading_error_rad'])):.0f} deg off its heading there (the slots are planned for "
        "a VRS on the path: the path follower cuts this corner, by about as much at any speed: eq (5) keeps L0 at "
        f"rest{replanned}); give the corner a radius the VRS can follow, or widen the passage")


def passage_metrics(result) -> dict:
    """The passage keys of ``metrics.json`` (:data:`PASSAGE_METRIC_KEYS`); all null without a corridor.

    ``corridor_min_clearance_m``: the smallest distance from a module footprint to a wall
    (negative: outside), over the control instants at which a module is beside a bounded
    stretch; ``corridor_violation_s``: time with some footprint outside. The transition is
    where the schedule moves the slots (its windows); its figures: duration, mean and max
    module position error, the largest connector stretch.
    """
    from vrs_symbolic.paths.corridor import signed_offsets

    out = {k: None for k in PASSAGE_METRIC_KEYS}
    corridor, mods = result.extra.get("corridor"), result.modules
    if corridor is None or mods is None:
        return out
    n = mods.k_end
    vrs, path, fm = result.vrs, result.path, result.formation
    dt = result.scenario.dt
    r = fm.footprint_radius_m
    pos = mods.X[:n, :, :2]
    s_vrs = vrs["s"][:n]
    heading = vrs["th"][:n]
    tangent = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    vrs_xy = np.stack([vrs["x"][:n], vrs["y"][:n]], axis=1)
    clearance = np.full((n, fm.n_modules), np.inf)
    spans = corridor.bounded_spans()
    reach = float(np.max(np.hypot(*fm.slot_positions().T))) + r + 1.0
    near = np.zeros(n, bool)
    for a, b in spans:
        near |= (s_vrs >= a - reach) & (s_vrs <= b + reach)
    ks = np.flatnonzero(near)
    for chunk in np.array_split(ks, max(len(ks) // 2000, 1)):  # bounded memory on long runs
        if not len(chunk):
            continue
        guess = s_vrs[chunk, None] + np.einsum("knd,kd->kn", pos[chunk] - vrs_xy[chunk, None, :], tangent[chunk])
        s_i, d_i = signed_offsets(path, pos[chunk].reshape(-1, 2), guess.ravel())
        clearance[chunk] = corridor.clearance(s_i, d_i, r).reshape(len(chunk), -1)
    finite = np.isfinite(clearance)
    if finite.any():
        out["corridor_min_clearance_m"] = float(np.min(clearance[finite]))
    out["corridor_violation_s"] = float(dt * np.count_nonzero((clearance < 0).any(axis=1)))
    schedule = result.extra.get("schedule")
    if schedule is not None:
        moving = np.array([schedule.window_at(float(s)) is not None for s in s_vrs])
        if moving.any():
            err = mods.position_error[:n][moving]
            out["transition_s"] = float(dt * np.count_nonzero(moving))
            out["transition_mean_pos_err_m"] = float(np.mean(err))
            out["transition_max_pos_err_m"] = float(np.max(err))
            if mods.links is not None and len(mods.links.labels):
                out["transition_link_stretch_max_m"] = float(np.max(np.abs(mods.links.stretch[:n][moving])))
    for k, v in out.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
    return out


def refuse_passages(sc, what: str) -> None:
    """ParamError when scenario ``sc`` has a corridor or a slot schedule: ``what`` (a campaign, the
    tuner) runs the fixed formation only, and would take it through the walls unnoticed."""
    if getattr(sc, "passages", ()) or getattr(sc, "formation_schedule", {}):
        raise ParamError(f"scenario {sc.name!r}: {what} runs the fixed formation only; this scenario has "
                         "[[passage]] tables or a [formation_schedule] (simulate it with vrs simulate)")
