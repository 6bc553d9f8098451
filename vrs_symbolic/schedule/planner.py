"""The deformation planner (issue 21): a slot schedule through a corridor, one NLP per passage.

For each bounded span of the corridor (merged when their windows overlap) the planner solves,
with ``casadi.Opti`` and ipopt, for the slot positions p_iF(s_k) = (x, y) (VRS frame) of every
module at stations s_k spaced ``station_ds_m`` through a window that opens ``transition_m``
before the first station at which a module could reach the passage and closes as far after it:

* every module's footprint (a disc of the formation's ``footprint_radius_m``) at least
  ``margin_m`` inside the corridor: lateral offset from the path (second order in the path's
  curvature, :func:`~vrs_symbolic.symbolic.deformation.lateral_offset`) within the narrowest
  bounds over the formation's length around s_k (conservative: the shape is narrow while any
  part of the formation may be in the passage);
* every ``[[link]]``'s connector at its rest length (equality; the modules head as the VRS),
  and within its ``joint_limit_rad`` of the nominal direction where the link declares one;
* footprints apart by ``gap_m``; a slot at the VRS centre stays there; other slots at least one
  footprint radius from it;
* module reference speeds (the full eq (8) along the path at the VRS speed) at most
  ``v_module_max``; the nominal shape at the first and last two stations;
* minimise deformation |p - p_nom|^2, rate |dp/ds|^2 and acceleration |d2p/ds2|^2 (finite
  differences; the schedule interpolates the stations with C2 cubic splines).

A VRS faster than :data:`SLOW_BELOW` of the module speed bound is slowed to it through the
window, and to half of that when the change of shape is infeasible at the first speed: the
window records the speed (``vrs_speed_mps``), the schedule's ``vrs_slowed`` says so, and the
simulation lowers eq (6)'s v_max there (from the braking distance before the window).

An infeasible NLP gets an answer from a small NLP: the narrowest single shape of the formation
under its links, the walls of the narrowest stretch relaxed by a slack sigma (minimised): the
width missing there is 2 sigma (:class:`PlanResult`); sigma = 0 means a shape fits but the change
of shape does not (transition too short for the speed and step bounds). ipopt is a local solver started from the nominal shape: "infeasible"
means no shape in reach of it fits (a formation that would have to swing a module round to the
other end of a chain, say, is not found); the missing width is then an upper bound.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from vrs_symbolic.interrupts import deferred_signals
from vrs_symbolic.params import ParamError
from vrs_symbolic.sampled_bound import analytic_straight_line_condition
from vrs_symbolic.schedule.schedule import ScheduleWindow, SlotSchedule
from vrs_symbolic.symbolic.deformation import connector_length_squared, lateral_offset, module_velocity_along_path

__all__ = ["PlannerSettings", "PlanResult", "plan_passage", "certified_module_speed", "signed_curvature",
           "SPEED_FRACTION"]


@dataclass(frozen=True)
class PlannerSettings:
    """Settings of :func:`plan_passage` (all lengths in m, speeds in m/s).

    Parameters
    ----------
    margin_m : float, default 0.15
        Clearance kept between a footprint and a wall: it has to cover the modules' tracking
        error in the transition (about 0.1 m with the paper's gains at 10 Hz and 1 m/s).
    gap_m : float, default 0.05
        Clearance kept between two footprints.
    station_ds_m : float, default 0.5
        Spacing of the stations.
    transition_m : float, default 4.0
        Length over which the shape changes before and after the passage.
    w_deformation, w_rate, w_accel : float
        Weights of |p - p_nom|^2, |dp/ds|^2 (m^2) and |d2p/ds2|^2 (m^4) in the objective.
    max_iter : int, default 500
        ipopt's iteration limit.
    max_step_m : float or None, default None
        Largest move of a slot from one station to the next (None: the footprint radius), so
        that footprints checked at the stations cannot pass through each other in between.
    """

    margin_m: float = 0.15
    gap_m: float = 0.05
    station_ds_m: float = 0.5
    transition_m: float = 4.0
    w_deformation: float = 1.0
    w_rate: float = 1.0
    w_accel: float = 1.0
    max_iter: int = 500
    max_step_m: float | None = None

    def __post_init__(self) -> None:
        if self.max_step_m is not None and (isinstance(self.max_step_m, bool) or not isinstance(self.max_step_m, (int, float))
                                            or not (math.isfinite(self.max_step_m) and self.max_step_m > 0)):
            raise ParamError(f"max_step_m: expected None or a finite number > 0 (m), got {self.max_step_m!r}")
        for key in ("margin_m", "gap_m", "w_deformation", "w_rate", "w_accel"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ParamError(f"{key}: expected a finite number >= 0, got {v!r}")
        for key in ("station_ds_m", "transition_m"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParamError(f"{key}: expected a finite number > 0, got {v!r}")
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ParamError(f"max_iter: expected an integer >= 1, got {self.max_iter!r}")


@dataclass
class PlanResult:
    """What :func:`plan_passage` found.

    Attributes
    ----------
    feasible : bool
    schedule : SlotSchedule or None
        The schedule (None when infeasible).
    message : str
        One line: what was planned, or where it fails and by how much.
    station_m : float or None
        Infeasible: the arc length where the most width is missing.
    missing_width_m : float or None
        Infeasible: the width missing there (the walls would have to move apart by this).
    missing_joint_travel_rad : float or None
        Infeasible with joint limits declared, and a shape fits with free joints: how far that
        shape turns a connector beyond its ``joint_limit_rad`` (the largest excess).
    solve_time_s : float
        Wall time of the NLP solves.
    windows : list of dict
        Per window: its span, stations, ipopt's status and iterations, the narrowest clearance.
    warning : str or None
        Feasible, but the scenario's VRS as it runs takes a module reference through a wall
        (set by :func:`~vrs_symbolic.sim.scenario_plan.plan_scenario`).
    """

    feasible: bool
    schedule: SlotSchedule | None
    message: str
    station_m: float | None = None
    missing_width_m: float | None = None
    solve_time_s: float = 0.0
    windows: list = field(default_factory=list)
    missing_joint_travel_rad: float | None = None
    warning: str | None = None

    def evidence(self) -> dict[str, Any]:
        """A JSON-ready summary (the file ``vrs plan`` writes next to an infeasible answer)."""
        return {"feasible": self.feasible, "message": self.message, "station_m": self.station_m,
                "missing_width_m": self.missing_width_m, "missing_joint_travel_rad": self.missing_joint_travel_rad,
                "solve_time_s": self.solve_time_s, "windows": self.windows, "warning": self.warning}


def signed_curvature(path, s: np.ndarray, h: float = 0.5) -> np.ndarray:
    """Signed curvature (left turn > 0, 1/m) of ``path`` at arc lengths ``s``: heading change over 2 h."""
    out = np.empty(len(s))
    for k, sk in enumerate(s):
        a, b = sk - h, sk + h
        if not path.closed:
            a, b = max(a, 0.0), min(b, path.length)
        if b <= a:
            out[k] = 0.0
            continue
        out[k] = math.remainder(path.heading_at(b) - path.heading_at(a), 2 * math.pi) / (b - a)
    return out


def tight_spans(formation, corridor, margin_m: float = 0.0, ds: float = 0.25) -> list[tuple[float, float, float]]:
    """``(s_a, s_b, shortfall)`` of the stretches where the fixed formation does not fit ``corridor``.

    At arc length s the formation (footprints of ``footprint_radius_m``, ``margin_m`` from the
    walls) must fit the narrowest bounds within its reach of s (conservative, as the planner);
    ``shortfall`` is the largest distance a footprint reaches past the margin in the stretch.
    """
    from scipy.ndimage import minimum_filter1d

    r = formation.footprint_radius_m
    p = formation.slot_positions()
    reach = float(np.max(np.hypot(p[:, 0], p[:, 1]))) + r
    s = np.arange(0.0, corridor.length + ds, ds)
    size = 2 * int(math.ceil(reach / ds)) + 1
    mode = "wrap" if corridor.closed else "nearest"
    left = minimum_filter1d(corridor.left_at(s), size, mode=mode)
    right = minimum_filter1d(corridor.right_at(s), size, mode=mode)
    short = np.maximum(float(np.max(p[:, 1])) + r + margin_m - left, -float(np.min(p[:, 1])) + r + margin_m - right)
    tight = short > 0
    spans = []
    k = 0
    while k < len(s):
        if not tight[k]:
            k += 1
            continue
        j = k
        while j + 1 < len(s) and tight[j + 1]:
            j += 1
        spans.append((float(s[k]), float(min(s[j], corridor.length)), float(short[k:j + 1].max())))
        k = j + 1
    return spans


def _windows(formation, corridor, settings, extra=()) -> list[tuple[float, float, float, float]]:
    """(window start, window end, span start, span end) per group of stretches the fixed formation does
    not fit, and of the ``extra`` (s_a, s_b) spans (where a VRS run takes the references past a wall)."""
    out: list[list[float]] = []
    spans = sorted([(a, b) for a, b, _ in tight_spans(formation, corridor, settings.margin_m)] + list(extra))
    for a, b in spans:
        lo, hi = a - settings.transition_m, b + settings.transition_m
        if out and lo <= out[-1][1]:
            out[-1][1], out[-1][3] = max(hi, out[-1][1]), max(b, out[-1][3])
        else:
            out.append([lo, hi, a, b])
    return [tuple(w) for w in out]


def plan_passage(formation, path, corridor, *, v_vrs: float, v_module_max: float,
                 settings: PlannerSettings = PlannerSettings(), vrs_track=None, extra_spans=()) -> PlanResult:
    """Plan the slot schedule of ``formation`` through ``corridor`` along ``path``.

    Parameters
    ----------
    formation : Formation
        Slots, links and ``footprint_radius_m``.
    path : Path
        The path the VRS follows (its arc length is the corridor's).
    corridor : Corridor
        Left/right bounds along the path.
    v_vrs : float
        The VRS speed through the passage, m/s (> 0; its set-point, ``pursuit.v_max``).
    v_module_max : float
        Bound on every module's reference speed, m/s (> 0; e.g. what ``vrs verify`` certifies at
        the control rate).
    settings : PlannerSettings
    vrs_track : callable, optional
        ``vrs_track(stations, x0, y0) -> (W, A, lo, hi)``: the corridor constraints ``lo <= A p <= hi``
        ((n, N, 2), (n, N), (n, N)) of every slot p = W p_stations at n instants of a VRS as it runs
        rather than on its path, W (n, K) the spline weights (:mod:`vrs_symbolic.schedule.vrs_aware`).
    extra_spans : sequence of (float, float)
        Arc-length spans planned as if the formation did not fit there (windows around them).

    Returns
    -------
    PlanResult
    """
    from vrs_symbolic.formation import Formation

    if not isinstance(formation, Formation):
        raise TypeError(f"formation: expected a Formation, got {type(formation).__name__}")
    if not isinstance(settings, PlannerSettings):
        raise TypeError(f"settings: expected a PlannerSettings, got {type(settings).__name__}")
    for key, v in (("v_vrs", v_vrs), ("v_module_max", v_module_max)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise ParamError(f"{key}: expected a finite speed > 0 (m/s), got {v!r}")
    r = formation.footprint_radius_m
    nominal = formation.slot_positions()
    reach = float(np.max(np.hypot(nominal[:, 0], nominal[:, 1]))) + r
    meta = {"formation": formation.name, "footprint_radius_m": r, "margin_m": settings.margin_m,
            "vrs_speed_mps": float(v_vrs), "v_module_max_mps": float(v_module_max), "vrs_slowed": False}
    windows, info = [], []
    t0 = time.perf_counter()
    for lo, hi, a, b in _windows(formation, corridor, settings, extra_spans):
        if lo < 0 or hi > path.length:  # (a window across the start of a closed path is not supported)
            where = a if lo < 0 else b
            return PlanResult(False, None, f"the stretch the formation does not fit at s = {where:.2f} m is too close to "
                              f"the path's {'start' if lo < 0 else 'end'}: the shape needs {settings.transition_m:g} m "
                              "(transition_m) to change before it and after it", station_m=where, missing_width_m=None,
                              solve_time_s=time.perf_counter() - t0, windows=info)
        K = max(int(math.ceil((hi - lo) / settings.station_ds_m)) + 1, 8)
        stations = np.linspace(lo, hi, K)
        # first the one narrow shape (small NLPs): if none fits, the full NLP cannot either
        kappa_st = signed_curvature(path, stations)
        lr_st = np.array([corridor.narrowest(s - reach, s + reach) for s in stations])
        bound_st = np.isfinite(lr_st).any(axis=1)
        k_st = int(np.argmin(np.where(np.isfinite(lr_st[:, 0]), lr_st[:, 0], 1e9)
                             + np.where(np.isfinite(lr_st[:, 1]), lr_st[:, 1], 1e9)))
        narrow = _static_shape(formation, float(lr_st[bound_st, 0].min()), float(lr_st[bound_st, 1].min()),
                               float(kappa_st[k_st]), settings)
        v_window = v_vrs if v_vrs < SLOW_BELOW * v_module_max else SLOW_BELOW * v_module_max
        if narrow is not None:
            ok, sol, detail = _solve(formation, path, corridor, stations, reach, v_window, v_module_max, settings, narrow,
                                     vrs_track)
            if not ok and v_window > 0.25 * v_vrs:
                # slower through the window: the module speeds of the change of shape scale with the VRS speed
                v_window *= 0.5
                ok, sol, detail = _solve(formation, path, corridor, stations, reach, v_window, v_module_max, settings,
                                         narrow, vrs_track)
                detail["vrs_speed_mps"] = v_window
        else:
            ok, sol, detail = False, None, {"s_from_m": float(stations[0]), "s_to_m": float(stations[-1]),
                                            "stations": K, "status": "no narrow shape fits", "iterations": 0}
        info.append(detail)
        if not ok:
            # the answer: the narrowest shape the links allow at the narrowest station (walls relaxed by sigma)
            kappa = signed_curvature(path, stations)
            lr = np.array([corridor.narrowest(s - reach, s + reach) for s in stations])
            bound = np.isfinite(lr).any(axis=1)
            score = np.where(np.isfinite(lr[:, 0]), lr[:, 0], 1e9) + np.where(np.isfinite(lr[:, 1]), lr[:, 1], 1e9)
            k = int(np.argmin(score))
            _, sigma = _static_shape(formation, float(lr[bound, 0].min()), float(lr[bound, 1].min()), float(kappa[k]),
                                     settings, slack=True)
            # the station of the answer: where the corridor itself is narrowest (the conservative
            # bounds of the stations reach before and after it)
            probe = np.linspace(a, b, max(int((b - a) / 0.05) + 1, 2))
            station = float(probe[int(np.argmin(corridor.width_at(probe)))])
            info.append({"relaxed_static_shape": True, "sigma_m": sigma, "station_m": station})
            elapsed = time.perf_counter() - t0
            if sigma is None:
                return PlanResult(False, None, f"no shape of formation {formation.name!r} found for s = {a:.2f}..{b:.2f} m "
                                  "even with the walls relaxed (links, spacing of the footprints)", station_m=a,
                                  solve_time_s=elapsed, windows=info)
            missing = 2 * sigma
            if missing < 1e-6:
                return PlanResult(False, None, f"ipopt found no schedule for s = {a:.2f}..{b:.2f} m ({detail['status']}) "
                                  "although a shape of the formation fits the passage: the change of shape over "
                                  f"{settings.transition_m:g} m (module speed bound {v_module_max:.3g} m/s, a slot moving "
                                  "at most a footprint radius per station) fails; try a longer transition_m",
                                  station_m=a, solve_time_s=elapsed, windows=info)
            joint = _missing_joint_travel(formation, float(lr[bound, 0].min()), float(lr[bound, 1].min()),
                                          float(kappa[k]), settings)
            joint_text = ""
            if joint is not None:
                info.append({"missing_joint_travel_rad": joint})
                joint_text = (f"; with free joints a shape fits: the joint limits lack {joint[1]:.3f} rad of travel "
                              f"(link {joint[0]})")
            return PlanResult(False, None, f"formation {formation.name!r} does not fit: at s = {station:.2f} m the "
                              f"corridor ({corridor.width_at(station):.3f} m wide) lacks {missing:.3f} m of width for "
                              f"the shapes {'its links allow' if formation.links else 'of its (unlinked) modules'} "
                              f"that the planner reaches from the nominal one (footprint "
                              f"radius {r:g} m, margin {settings.margin_m:g} m){joint_text}",
                              station_m=station, missing_width_m=missing, solve_time_s=elapsed, windows=info,
                              missing_joint_travel_rad=None if joint is None else joint[1])
        slowed = v_window < v_vrs
        meta["vrs_slowed"] = bool(meta["vrs_slowed"] or slowed)
        windows.append(ScheduleWindow(stations, sol[0], sol[1], signed_curvature(path, stations),
                                      v_window if slowed else None))
    elapsed = time.perf_counter() - t0
    meta["solve_time_s"] = elapsed
    schedule = SlotSchedule.of_formation(formation, windows, meta)
    n = len(windows)
    speeds = [w.vrs_speed_mps for w in windows if w.vrs_speed_mps is not None]
    speed_text = (f"VRS slowed to {min(speeds):.3g} m/s through {len(speeds)} window(s)" if speeds
                  else f"VRS speed {v_vrs:g} m/s kept")
    msg = (f"planned {n} window(s) for formation {formation.name!r} in {elapsed:.2f} s "
           f"({speed_text}, module speeds <= {v_module_max:.3g} m/s)") if n else \
        "the corridor bounds nothing: no deformation needed"
    return PlanResult(True, schedule, msg, solve_time_s=elapsed, windows=info)


def _missing_joint_travel(formation, left, right, kappa, st: PlannerSettings):
    """(link label, rad) the joint limits stop: the narrow shape with free joints and its largest excess turn.

    None when no link declares a limit, or when no shape fits even with free joints.
    """
    import dataclasses

    limited = [k for k in formation.links if k.joint_limit_rad is not None]
    if not limited:
        return None
    free = dataclasses.replace(formation, links=tuple(dataclasses.replace(k, joint_limit_rad=None) for k in formation.links))
    shape = _static_shape(free, left, right, kappa, st)
    if shape is None:
        return None
    nominal = formation.slot_positions()
    worst = ("", 0.0)
    for link in limited:
        ia, ib = formation.names.index(link.a), formation.names.index(link.b)
        d_nom = nominal[ib] + np.asarray(link.attach_b) - nominal[ia] - np.asarray(link.attach_a)
        d = shape[ib] + np.asarray(link.attach_b) - shape[ia] - np.asarray(link.attach_a)
        turn = abs(math.remainder(math.atan2(d[1], d[0]) - math.atan2(d_nom[1], d_nom[0]), 2 * math.pi))
        if turn - link.joint_limit_rad > worst[1]:
            worst = (link.label, turn - link.joint_limit_rad)
    return worst if worst[1] > 0 else None


def _joint_limit(opti, link, formation, pa, pb) -> None:
    """A declared ``joint_limit_rad``: the connector within that angle of its nominal direction.

    The modules head as the VRS, so both joint angles change by the connector's turn in the VRS
    frame: d . d_nom >= |d| |d_nom| cos(limit), with |d| = the rest length (held).
    """
    if link.joint_limit_rad is None:
        return
    nominal = formation.slot_positions()
    ia, ib = formation.names.index(link.a), formation.names.index(link.b)
    d_nom = nominal[ib] + np.asarray(link.attach_b) - nominal[ia] - np.asarray(link.attach_a)
    if np.hypot(*d_nom) < 1e-9 or link.joint_limit_rad >= math.pi:
        return
    d = pb + ca.DM(link.attach_b) - pa - ca.DM(link.attach_a)
    along = ca.mtimes(ca.DM(d_nom).T, d)
    opti.subject_to(along.T >= link.rest_length_m * float(np.hypot(*d_nom)) * math.cos(link.joint_limit_rad))


#: shears x += c y of the start of the static-shape NLP (multi-start: the nominal shape of a
#: cross is a saddle, its arms' offsets stationary in their joint angles)
STATIC_SHEARS = (0.0, 0.1, -0.1, 0.3, -0.3)


def _static_shape(formation, left: float, right: float, kappa: float, st: PlannerSettings, *, slack: bool = False):
    """The least deformed single shape inside [-right, left] (links, spacing): a small NLP, or None.

    Solved from the nominal shape squeezed sideways and sheared by each of :data:`STATIC_SHEARS`;
    the best local solution is kept. ``slack``: the walls may move out by sigma >= 0, minimised
    first: returns (shape, sigma), the narrowest shape found and how far it is from fitting.
    """
    best = None
    for shear in STATIC_SHEARS:
        found = _static_shape_from(formation, left, right, kappa, st, slack, shear)
        if found is not None and (best is None or found[2] < best[2]):
            best = found
    if best is None:
        return (None, None) if slack else None
    return (best[0], best[1]) if slack else best[0]


def _static_shape_from(formation, left, right, kappa, st: PlannerSettings, slack: bool, shear: float):
    """(shape, sigma, objective) of one start of :func:`_static_shape`, or None."""
    N, r = formation.n_modules, formation.footprint_radius_m
    nominal = formation.slot_positions()
    opti = ca.Opti()
    P = opti.variable(2, N)
    sigma = opti.variable() if slack else 0
    deformation = ca.sumsqr(P - ca.DM(nominal.T))
    if slack:
        opti.subject_to(sigma >= 0)
        objective = 1e3 * sigma + 1e-3 * deformation
    else:
        objective = deformation
    opti.minimize(objective)
    for i in range(N):
        if math.hypot(*nominal[i]) < 1e-9:
            opti.subject_to(P[:, i] == 0)
    for link in formation.links:
        ia, ib = formation.names.index(link.a), formation.names.index(link.b)
        opti.subject_to(connector_length_squared(P[:, ia], P[:, ib], ca.DM(link.attach_a), ca.DM(link.attach_b))
                        == link.rest_length_m**2)
        _joint_limit(opti, link, formation, P[:, ia], P[:, ib])
    for i, j in itertools.combinations(range(N), 2):
        opti.subject_to(ca.sumsqr(P[:, i] - P[:, j]) >= (2 * r + st.gap_m) ** 2)
    off = lateral_offset(P, kappa)
    if math.isfinite(left):
        opti.subject_to(off <= left - r - st.margin_m + sigma)
    if math.isfinite(right):
        opti.subject_to(off >= -(right - r - st.margin_m) - sigma)
    y_hi, y_lo = np.max(nominal[:, 1]), np.min(nominal[:, 1])
    hi = min(left - r - st.margin_m, y_hi) if math.isfinite(left) else y_hi
    lo = max(-(right - r - st.margin_m), y_lo) if math.isfinite(right) else y_lo
    squeeze = max(hi - lo, 0.0) / max(y_hi - y_lo, 1e-9)
    y0 = lo + (nominal[:, 1] - y_lo) * squeeze if y_hi > y_lo else nominal[:, 1]
    opti.set_initial(P, ca.DM(np.stack([nominal[:, 0] + shear * nominal[:, 1], y0])))
    if slack:
        opti.set_initial(sigma, max(left + right, 1.0) if math.isfinite(left + right) else 1.0)
    opti.solver("ipopt", {"print_time": False, "expand": True}, {"print_level": 0, "sb": "yes", "max_iter": 300})
    try:
        with deferred_signals():  # casadi's ipopt would swallow a Ctrl-C (or SIGTERM) and the plan run on
            sol = opti.solve()
    except RuntimeError:
        return None
    shape = np.array(sol.value(P)).reshape(2, N).T
    return shape, (max(float(sol.value(sigma)), 0.0) if slack else 0.0), float(sol.value(objective))


def _initial_guess(formation, stations, left, right, kappa, st: PlannerSettings, narrow=None):
    """(N, K) x and y: the static narrow shape where the corridor binds, blended (smoothstep) into the nominal."""
    nominal = formation.slot_positions()
    bound = np.isfinite(left) | np.isfinite(right)
    if not bound.any():
        return np.repeat(nominal[:, :1], len(stations), 1), np.repeat(nominal[:, 1:], len(stations), 1)
    k = int(np.argmin(np.where(np.isfinite(left), left, 1e9) + np.where(np.isfinite(right), right, 1e9)))
    if narrow is None:
        narrow = _static_shape(formation, float(left[bound].min()), float(right[bound].min()), float(kappa[k]), st)
    if narrow is None:
        narrow = nominal
    s_b = stations[bound]
    dist = np.maximum(np.maximum(s_b.min() - stations, stations - s_b.max()), 0.0)
    u = np.clip(1 - dist / st.transition_m, 0.0, 1.0)
    w = u * u * (3 - 2 * u)  # smoothstep
    x = nominal[:, :1] + (narrow[:, :1] - nominal[:, :1]) * w[None, :]
    y = nominal[:, 1:] + (narrow[:, 1:] - nominal[:, 1:]) * w[None, :]
    return x, y


def _solve(formation, path, corridor, stations, reach, v_vrs, v_module_max, st: PlannerSettings, narrow=None,
           track=None):
    N, K = formation.n_modules, len(stations)
    r = formation.footprint_radius_m
    nominal = formation.slot_positions()
    h = float(stations[1] - stations[0])
    kappa = signed_curvature(path, stations)
    left = np.array([corridor.narrowest(s - reach, s + reach)[0] for s in stations])
    right = np.array([corridor.narrowest(s - reach, s + reach)[1] for s in stations])

    opti = ca.Opti()
    X, Y = opti.variable(N, K), opti.variable(N, K)
    Xn, Yn = ca.repmat(ca.DM(nominal[:, 0]), 1, K), ca.repmat(ca.DM(nominal[:, 1]), 1, K)
    # deformation, rate and acceleration (second differences; the end stations are held nominal)
    dX, dY = (X[:, 1:] - X[:, :-1]) / h, (Y[:, 1:] - Y[:, :-1]) / h
    ddX, ddY = (X[:, 2:] - 2 * X[:, 1:-1] + X[:, :-2]) / h**2, (Y[:, 2:] - 2 * Y[:, 1:-1] + Y[:, :-2]) / h**2
    J = (st.w_deformation * ca.sumsqr(ca.vertcat(X - Xn, Y - Yn)) + st.w_rate * ca.sumsqr(ca.vertcat(dX, dY))
         + st.w_accel * ca.sumsqr(ca.vertcat(ddX, ddY))) * h
    for k in (0, 1, K - 2, K - 1):
        opti.subject_to(X[:, k] == nominal[:, 0])
        opti.subject_to(Y[:, k] == nominal[:, 1])
    centre = [i for i in range(N) if math.hypot(*nominal[i]) < 1e-9]
    for i in centre:
        opti.subject_to(X[i, :] == 0)
        opti.subject_to(Y[i, :] == 0)
    others = [i for i in range(N) if i not in centre]
    if others and not centre:
        opti.subject_to(ca.vec(X[others, :] ** 2 + Y[others, :] ** 2) >= r**2)
    # links at their rest length
    inner = slice(2, K - 2)
    for link in formation.links:
        ia, ib = formation.names.index(link.a), formation.names.index(link.b)
        pa, pb = ca.vertcat(X[ia, inner], Y[ia, inner]), ca.vertcat(X[ib, inner], Y[ib, inner])  # 2 x stations
        length2 = connector_length_squared(pa, pb, ca.DM(link.attach_a), ca.DM(link.attach_b))
        opti.subject_to(length2.T == link.rest_length_m**2)
        _joint_limit(opti, link, formation, pa, pb)
    # a slot moves at most one footprint radius from station to station: footprints, checked at the
    # stations, cannot tunnel through each other in between
    step = r if st.max_step_m is None else st.max_step_m
    opti.subject_to(ca.vec((X[:, 1:] - X[:, :-1]) ** 2 + (Y[:, 1:] - Y[:, :-1]) ** 2) <= step**2)
    # footprints apart
    pairs = list(itertools.combinations(range(N), 2))
    if pairs:
        ia, ib = [p[0] for p in pairs], [p[1] for p in pairs]
        d2 = (X[ia, 2:K - 2] - X[ib, 2:K - 2]) ** 2 + (Y[ia, 2:K - 2] - Y[ib, 2:K - 2]) ** 2
        opti.subject_to(ca.vec(d2) >= (2 * r + st.gap_m) ** 2)
    # start from one narrow shape held through the passage and blended into the nominal one over the
    # transitions: from the nominal shape itself ipopt ends in local optima that switch between
    # folds inside the passage (the fold cannot be undone without footprints passing each other)
    x0, y0 = _initial_guess(formation, stations, left, right, kappa, st, narrow)
    # corridor (finite bounds only): for a VRS on its path, or at the instants of a VRS as it runs
    if track is not None:  # the slots there are the splines' (linear in the stations' values: weights W)
        W, A, lo, hi = track(stations, x0, y0)
        if len(W):
            PX, PY = ca.mtimes(X, ca.DM(W).T), ca.mtimes(Y, ca.DM(W).T)  # (N, instants)
            off = ca.vec(ca.DM(A[..., 0].T) * PX + ca.DM(A[..., 1].T) * PY)
            for bound, sign in ((hi.ravel(), 1.0), (lo.ravel(), -1.0)):  # vec of (N, n) = ravel of (n, N)
                rows = np.flatnonzero(np.isfinite(bound)).tolist()
                if rows:
                    opti.subject_to(sign * off[rows] <= sign * ca.DM(bound[rows]))
    for k in range(K if track is None else 0):
        off = lateral_offset(ca.vertcat(X[:, k].T, Y[:, k].T), kappa[k]).T
        if math.isfinite(left[k]):
            opti.subject_to(off <= left[k] - r - st.margin_m)
        if math.isfinite(right[k]):
            opti.subject_to(off >= -(right[k] - r - st.margin_m))
    # module reference speeds (central differences inside, one-sided at the ends)
    kap = ca.DM(kappa[1:K - 1]).T
    for i in others:
        p = ca.vertcat(X[i, 1:K - 1], Y[i, 1:K - 1])
        dp = ca.vertcat(X[i, 2:] - X[i, :-2], Y[i, 2:] - Y[i, :-2]) / (2 * h)
        u = module_velocity_along_path(p, dp, v_vrs, kap)
        opti.subject_to(ca.sum1(u**2).T <= v_module_max**2)
    opti.minimize(J)
    opti.set_initial(X, x0)
    opti.set_initial(Y, y0)
    opti.solver("ipopt", {"print_time": False, "expand": True},  # expand: SX evaluation, several times faster
                {"print_level": 0, "max_iter": st.max_iter, "sb": "yes",
                                                 "tol": 1e-8, "acceptable_tol": 1e-6})
    t0 = time.perf_counter()
    try:
        with deferred_signals():  # casadi's ipopt would swallow a Ctrl-C (or SIGTERM) and the plan run on
            sol = opti.solve()
        ok = True
    except RuntimeError:
        sol, ok = opti.debug, False
    stats = opti.stats()
    detail = {"s_from_m": float(stations[0]), "s_to_m": float(stations[-1]), "stations": K,
              "status": str(stats.get("return_status")), "iterations": int(stats.get("iter_count", -1)),
              "solve_time_s": time.perf_counter() - t0}
    xs, ys = np.array(sol.value(X)).reshape(N, K), np.array(sol.value(Y)).reshape(N, K)
    xs[centre], ys[centre] = 0.0, 0.0  # exactly: ipopt meets the equality only to its tolerance
    return ok, (xs, ys), detail


#: A window is planned (and run) at most this fraction of the module speed bound: a faster VRS is
#: slowed to it through the window (the modules move at about the VRS speed, more in the turns).
SLOW_BELOW = 0.5

#: Fraction of the certified reference speed (``vrs verify``'s straight-line bound at the control
#: rate) the planner lets a module's reference reach.
SPEED_FRACTION = 0.8


def certified_module_speed(gains, control_rate_hz: float, fraction: float = SPEED_FRACTION) -> float:
    """``fraction`` of the reference speed below which the sampled kinematic loop is stable, m/s.

    The analytic straight-line condition of ``vrs verify`` (v_r T < min(2 K_th / K_y, 2 / K_th),
    :func:`vrs_symbolic.sampled_bound.analytic_straight_line_condition`, below the verifier).
    """
    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not (0 < fraction <= 1):
        raise ParamError(f"fraction: expected a number in (0, 1], got {fraction!r}")
    bound = analytic_straight_line_condition(gains.module, control_rate_hz)["vr_bound_mps"]
    if not bound > 0:
        raise ParamError(f"gains: the sampled kinematic loop is unstable at {control_rate_hz:g} Hz for every speed "
                         "(K_x T outside (0, 2)): no module speed to plan with")
    return fraction * bound
