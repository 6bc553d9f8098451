"""``vrs verify --schedule``: the module references of a slot schedule against the sampled loop's stability.

Along each window of a schedule, at the VRS speed it was planned for and the path curvature it
was planned on, every module's reference speed v_r (the full eq (8)) and turn rate omega_r
(:func:`~vrs_symbolic.symbolic.frames.moving_slot_heading_rate`) are evaluated at the stations
and midway between them; the spectral radius of the linearised one-period map of the
kinematic loop at the control rate (:func:`vrs_symbolic.verify.discrete.spectral_radius`) must
stay below 1, and v_r below the analytic straight-line bound.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from vrs_symbolic.params import ParamError

__all__ = ["check_schedule"]


@functools.lru_cache(maxsize=None)
def _reference_rates() -> ca.Function:
    from vrs_symbolic.symbolic import frames

    v, w, th = ca.SX.sym("v_F"), ca.SX.sym("omega_F"), ca.SX.sym("th_F")
    slot = ca.SX.sym("slot", 6)
    vel = frames.moving_slot_module_velocity(v, w, th, slot[0], slot[1], slot[2], slot[3])
    omega = frames.moving_slot_heading_rate(v, w, *(slot[k] for k in range(6)))
    return ca.Function("schedule_reference_rates", [v, w, th, slot], [frames.reference_speed(vel), omega])


def check_schedule(schedule, gains, rate_hz: float, *, v_vrs: float | None = None, substeps: int = 20) -> dict:
    """Module reference speeds and the one-period spectral radius along ``schedule``.

    Parameters
    ----------
    schedule : SlotSchedule
        With its windows' curvature (written by the planner).
    gains : GainSet
    rate_hz : float
        Control rate.
    v_vrs : float, optional
        VRS speed (default: the schedule's ``vrs_speed_mps``).
    substeps : int
        RK4 substeps of the one-period map.

    Returns
    -------
    dict
        ``ok``, ``v_r_max_mps``, ``omega_r_max_radps``, ``rho_max`` and where (``s_m``, module),
        ``vr_bound_mps`` (the analytic straight-line bound at the rate).
    """
    from vrs_symbolic.verify.discrete import analytic_straight_line_condition, spectral_radius

    v = schedule.meta.get("vrs_speed_mps") if v_vrs is None else v_vrs
    if v is None or not (float(v) > 0):
        raise ParamError(f"v_vrs: expected the VRS speed (> 0, m/s), got {v!r} (the schedule names none)")
    v = float(v)
    f = _reference_rates()
    rows = []
    for w in schedule.windows:
        if w.kappa is None:
            raise ParamError(f"schedule window at s = {w.s_start:g} m: no kappa_per_m (curvature); re-plan with vrs plan")
        s = np.sort(np.concatenate([w.stations, 0.5 * (w.stations[1:] + w.stations[:-1])]))
        kappa = np.interp(s, w.stations, w.kappa)
        for sk, kk in zip(s, kappa):
            slots = schedule.slots_at(float(sk), v, 0.0)
            for i, name in enumerate(schedule.names):
                vr, wr = (float(x) for x in f(v, kk * v, 0.0, slots[:, i]))
                rows.append((sk, name, vr, wr))
    bound = analytic_straight_line_condition(gains.module, rate_hz)["vr_bound_mps"]
    if not rows:
        return {"ok": True, "v_r_max_mps": None, "omega_r_max_radps": None, "rho_max": None, "s_m": None,
                "module": None, "vr_bound_mps": bound, "points": 0}
    vr = np.array([r[2] for r in rows])
    wr = np.array([r[3] for r in rows])
    rho = np.asarray(spectral_radius(gains.module, rate_hz, vr, wr, substeps=substeps), float).ravel()
    k = int(np.argmax(rho))
    return {"ok": bool(rho.max() < 1.0 and vr.max() < bound), "v_r_max_mps": float(vr.max()),
            "omega_r_max_radps": float(np.abs(wr).max()), "rho_max": float(rho[k]), "s_m": float(rows[k][0]),
            "module": rows[k][1], "vr_bound_mps": float(bound), "points": len(rows)}
