"""Planning around the VRS as it runs, not as it would on its path (issue 21).

:func:`~vrs_symbolic.schedule.planner.plan_passage` places the slots for a VRS on its path,
heading along it. Pure pursuit cuts a point corner (eq (5) keeps k_kappa L0 of look-ahead at
rest), by about as much at any speed, and the module references with it: at exp1's 135 degree
corner the VRS runs 0.5-0.6 m inside the path, 40-70 degrees off its heading. The VRS does not
depend on the modules, so its run is known before theirs; :func:`plan_around_vrs` takes it:

1. run the VRS with the schedule planned (its speed limits in the windows);
2. where a reference footprint leaves the corridor (:func:`~vrs_symbolic.schedule.run.reference_clearance`),
   plan again, with windows also around those instants and the corridor constraint of each slot
   at each control instant of the run in a window, for the VRS pose the run has then: the slot's
   world position q_F + R(theta_F) p (p the schedule's spline at the VRS's s, linear in the
   station values), its signed offset from the path linearised in p about the previous plan
   (``lo <= a . p <= hi``, a = R(theta_F)^T n, n the path's left normal at the projection);
3. repeat until the references stay inside, at most ``rounds`` times (the new schedule may slow
   the VRS, which moves its run).

The run the modules then take is checked as before (:func:`~vrs_symbolic.schedule.run.check_references`):
a plan this loop could not mend is still refused, never taken through a wall.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["plan_around_vrs", "violation_spans", "spline_weights", "linearised_offsets", "reference_clearance",
           "reference_clearances", "ROUNDS"]

#: Re-plans at most (each one VRS run and one planner run).
ROUNDS = 3


def _reference_footprints(schedule, vrs, path, corridor, formation):
    """(instants k, VRS xy, VRS heading, clearance (n, N)) of the references near a bounded stretch."""
    from vrs_symbolic.paths.corridor import signed_offsets

    r = formation.footprint_radius_m
    s_vrs = np.asarray(vrs["s"], float)
    reach = float(np.max(np.hypot(*formation.slot_positions().T))) + r + 1.0
    near = np.zeros(len(s_vrs), bool)
    for a, b in corridor.bounded_spans():
        near |= (s_vrs >= a - reach) & (s_vrs <= b + reach)
    ks = np.flatnonzero(near)
    xy = np.stack([np.asarray(vrs["x"], float)[ks], np.asarray(vrs["y"], float)[ks]], axis=1)
    th = np.asarray(vrs["th"], float)[ks]
    if not len(ks):
        return ks, xy, th, np.zeros((0, formation.n_modules))
    slots = np.stack([formation.slot_positions() if schedule is None else schedule.positions_at(float(s_vrs[k]))
                      for k in ks])  # (n, N, 2), VRS frame
    c, sn = np.cos(th)[:, None], np.sin(th)[:, None]
    ref = xy[:, None, :] + np.stack([c * slots[..., 0] - sn * slots[..., 1], sn * slots[..., 0] + c * slots[..., 1]],
                                    axis=2)
    guess = s_vrs[ks, None] + slots[..., 0]
    s_i, d_i = signed_offsets(path, ref.reshape(-1, 2), guess.ravel())
    return ks, xy, th, corridor.clearance(s_i, d_i, r).reshape(len(ks), -1)


def reference_clearances(schedule, vrs, path, corridor, formation) -> tuple[np.ndarray, np.ndarray]:
    """(VRS arc length (n,), clearance (n, N)) of every module reference's footprint at the control
    instants near a bounded stretch (see :func:`reference_clearance`; ``inf`` where unbounded)."""
    if corridor is None or not corridor.bounded:
        return np.zeros(0), np.zeros((0, formation.n_modules))
    ks, _, _, clear = _reference_footprints(schedule, vrs, path, corridor, formation)
    return np.asarray(vrs["s"], float)[ks], clear


def reference_clearance(schedule, vrs, path, corridor, formation) -> dict | None:
    """The smallest clearance of the module references' footprints to the walls along a VRS run.

    The reference of module i at control instant k is the VRS position plus its slot (the
    schedule's at the VRS arc length s_k, or the formation's) turned by the VRS heading: where
    the controllers steer the modules. Only instants with the VRS within the formation's reach
    (plus 1 m) of a bounded stretch count.

    Returns
    -------
    dict or None
        ``clearance_m`` (negative: a reference footprint outside), the instant ``k``, ``t_s``,
        the VRS arc length ``s_m``, the VRS's signed offset from the path ``vrs_offset_m`` and its
        heading's difference from the path's ``vrs_heading_error_rad`` there, and the ``module``;
        None when the corridor bounds nothing near the run.
    """
    from vrs_symbolic.paths.corridor import signed_offsets

    if corridor is None or not corridor.bounded:
        return None
    ks, xy, th, clear = _reference_footprints(schedule, vrs, path, corridor, formation)
    if not len(ks) or not np.isfinite(clear).any():
        return None
    s_vrs = np.asarray(vrs["s"], float)
    j, i = np.unravel_index(int(np.argmin(np.where(np.isfinite(clear), clear, np.inf))), clear.shape)
    k = int(ks[j])
    _, d_vrs = signed_offsets(path, xy[j:j + 1], s_vrs[k:k + 1])
    heading_error = math.remainder(float(th[j]) - path.heading_at(float(s_vrs[k])), 2 * math.pi)
    return {"clearance_m": float(clear[j, i]), "k": k, "s_m": float(s_vrs[k]), "vrs_offset_m": float(d_vrs[0]),
            "vrs_heading_error_rad": heading_error, "module": formation.names[i]}


def spline_weights(stations, s) -> np.ndarray:
    """(n, K) W with p(s) = W p_stations: the schedule's clamped cubic splines
    (:class:`~vrs_symbolic.schedule.schedule.ScheduleWindow`) are linear in the station values."""
    from scipy.interpolate import CubicSpline

    s = np.asarray(s, float).ravel()
    return CubicSpline(np.asarray(stations, float), np.eye(len(stations)), bc_type="clamped")(s).reshape(len(s), -1)


def linearised_offsets(path, pose, p0, s_guess) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The signed offset from ``path`` (left > 0) of slots at VRS poses, linear in the slot about ``p0``.

    Parameters
    ----------
    path : Path
    pose : (n, 3) array
        The VRS pose (x, y, theta) at n instants.
    p0 : (n, N, 2) array
        The slots (VRS frame) to linearise about.
    s_guess : (n,) array
        The VRS arc length at the instants (where to look for the projections).

    Returns
    -------
    (A, base, s_proj)
        offset(p) ~ base + A . p, A (n, N, 2) = R(theta)^T n (n the path's left normal at the
        projection of q_F + R(theta) p0), base (n, N); s_proj (n, N) the projections' arc lengths.
    """
    from vrs_symbolic.paths.corridor import signed_offsets

    pose, p0 = np.asarray(pose, float), np.asarray(p0, float)
    n, N = p0.shape[:2]
    c, sn = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    world = pose[:, None, :2] + np.stack([c * p0[..., 0] - sn * p0[..., 1], sn * p0[..., 0] + c * p0[..., 1]], axis=2)
    s_i, d_i = signed_offsets(path, world.reshape(-1, 2), (np.asarray(s_guess, float)[:, None] + p0[..., 0]).ravel())
    psi = np.array([path.heading_at(float(v)) for v in s_i]).reshape(n, N)
    nx, ny = -np.sin(psi), np.cos(psi)
    A = np.stack([c * nx + sn * ny, -sn * nx + c * ny], axis=2)  # R(theta)^T n: d(offset)/dp in the VRS frame
    return A, d_i.reshape(n, N) - np.sum(A * p0, axis=2), s_i.reshape(n, N)


def _track(vrs, path, corridor, formation, margin_m: float, previous):
    """The ``vrs_track`` callable of :func:`~vrs_symbolic.schedule.planner.plan_passage` for this VRS run:
    a row per control instant in the window and module, linearised about ``previous``'s slots (a
    SlotSchedule, or None: the planner's initial guess)."""
    r = formation.footprint_radius_m
    s_run = np.asarray(vrs["s"], float)
    pose_run = np.stack([np.asarray(vrs[k], float) for k in ("x", "y", "th")], axis=1)

    def track(stations, x0, y0):
        N = formation.n_modules
        ks = np.flatnonzero((s_run >= stations[0]) & (s_run <= stations[-1]))
        s = s_run[ks]
        W = spline_weights(stations, s)
        if previous is not None:
            p0 = np.stack([previous.positions_at(float(v)) for v in s]).reshape(len(ks), N, 2)
        else:
            p0 = np.stack([(W @ np.asarray(x0, float).T), (W @ np.asarray(y0, float).T)], axis=2)
        A, base, s_i = linearised_offsets(path, pose_run[ks], p0, s)
        # the narrowest walls within a footprint of the projection (the projection moves with p)
        walls = np.array([corridor.narrowest(v - r, v + r) for v in s_i.ravel()]).reshape(len(ks), N, 2)
        hi = walls[..., 0] - r - margin_m - base
        lo = -(walls[..., 1] - r - margin_m) - base
        return W, A, np.where(np.isfinite(lo), lo, -np.inf), np.where(np.isfinite(hi), hi, np.inf)

    return track


def violation_spans(schedule, vrs, path, corridor, formation, margin_m: float) -> list[tuple[float, float]]:
    """VRS arc-length spans (s_a, s_b) over which a module reference footprint comes nearer a wall
    than ``margin_m`` (half of it counts: the plan keeps ``margin_m``), merged."""
    s, clear = reference_clearances(schedule, vrs, path, corridor, formation)
    bad = s[np.nanmin(np.where(np.isfinite(clear), clear, np.inf), axis=1) < 0.5 * margin_m] if len(s) else s
    spans: list[list[float]] = []
    for v in np.sort(bad):
        if spans and v - spans[-1][1] <= 1.0:
            spans[-1][1] = float(v)
        else:
            spans.append([float(v), float(v)])
    return [(a, b) for a, b in spans]


def plan_around_vrs(first, *, formation, path, corridor, v_vrs: float, v_module_max: float, settings, vrs_for,
                    rounds: int = ROUNDS):
    """Re-plan ``first`` (a feasible PlanResult) until the VRS as it runs keeps every reference inside.

    Parameters
    ----------
    first : PlanResult
        The plan for a VRS on its path.
    formation, path, corridor, v_vrs, v_module_max, settings
        As :func:`~vrs_symbolic.schedule.planner.plan_passage`.
    vrs_for : callable
        ``vrs_for(schedule) -> VrsTrajectory``: the VRS run with that schedule's speed limits.
    rounds : int
        Re-plans at most.

    Returns
    -------
    (PlanResult, VrsTrajectory, dict or None)
        The plan kept (``first`` when nothing needed mending, or when no re-plan was feasible), the
        VRS run with it, and its :func:`reference_clearance`. The kept schedule's ``meta`` records
        ``replanned_around_vrs``: the rounds taken, or (text) why a re-plan was not kept.
    """
    from vrs_symbolic.schedule.planner import plan_passage

    result = first
    vrs = vrs_for(result.schedule)
    found = reference_clearance(result.schedule if result.schedule.windows else None, vrs, path, corridor, formation)
    spans: list[tuple[float, float]] = []
    for n in range(1, rounds + 1):
        if found is None or found["clearance_m"] >= 0.0:
            break
        schedule = result.schedule if result.schedule.windows else None
        spans = sorted(set(spans) | set(violation_spans(schedule, vrs, path, corridor, formation, settings.margin_m)))
        track = _track(vrs, path, corridor, formation, settings.margin_m, schedule)
        again = plan_passage(formation, path, corridor, v_vrs=v_vrs, v_module_max=v_module_max, settings=settings,
                             vrs_track=track, extra_spans=spans)
        if not again.feasible:
            result.schedule.meta["replanned_around_vrs"] = f"found no schedule: {again.message}"
            break
        vrs_next = vrs_for(again.schedule)
        found_next = reference_clearance(again.schedule if again.schedule.windows else None, vrs_next, path, corridor,
                                         formation)
        if found_next is not None and found is not None and found_next["clearance_m"] < found["clearance_m"]:
            # no better: keep the one before (the check then refuses it, naming its figures)
            result.schedule.meta["replanned_around_vrs"] = (f"no better: a reference {-found_next['clearance_m']:.3f} m "
                                                            f"past a wall at s = {found_next['s_m']:.2f} m")
            break
        again.windows.append({"replanned_around_vrs": n, "vrs_reference_clearance": found_next})
        again.message += f"; re-planned {n} time(s) around the VRS as it runs (it cuts the path near s = " \
                         f"{found['s_m']:.2f} m by {abs(found['vrs_offset_m']):.3f} m)"
        again.schedule.meta["replanned_around_vrs"] = n
        again.solve_time_s += result.solve_time_s  # the planner's time is that of every plan the run took
        again.schedule.meta["solve_time_s"] = again.solve_time_s
        result, vrs, found = again, vrs_next, found_next
    if found is not None and not math.isfinite(found["clearance_m"]):
        found = None
    return result, vrs, found
