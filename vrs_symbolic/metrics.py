"""Figures of merit of a simulation, under the keys of the ``metrics.json`` contract (SI units)."""

from __future__ import annotations

import math

import numpy as np

from vrs_symbolic import __version__
from vrs_symbolic.params import display_path

SETTLE_S = 5.0
METRIC_KEYS = (
    "scenario", "duration_s", "n_modules", "mean_pos_err_m", "max_pos_err_m", "rms_pos_err_m",
    "mean_pos_err_after_5s_m", "max_pos_err_after_5s_m", "mean_speed_err_mps", "mean_abs_speed_err_after_5s_mps",
    "vrs_mean_cross_track_m", "vrs_max_cross_track_m", "vrs_mean_cross_track_after_5s_m",
    "steering_total_variation_rad", "torque_saturation_fraction", "link_force_rms_n", "link_force_max_n",
    "link_stretch_max_m", "diverged", "wall_time_s", "per_module", "per_link", "config",
)
#: The link figures (null without links): whole run, at the control instants.
LINK_KEYS = ("link_force_rms_n", "link_force_max_n", "link_stretch_max_m")


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _module_figures(pos_err, speed_err, sat, after):
    return {
        "mean_pos_err_m": _f(np.mean(pos_err)),
        "max_pos_err_m": _f(np.max(pos_err)),
        "rms_pos_err_m": _f(np.sqrt(np.mean(pos_err**2))),
        "mean_pos_err_after_5s_m": _f(np.mean(pos_err[after])) if after.any() else None,
        "max_pos_err_after_5s_m": _f(np.max(pos_err[after])) if after.any() else None,
        "mean_speed_err_mps": _f(np.mean(speed_err)),
        "mean_abs_speed_err_after_5s_mps": _f(np.mean(np.abs(speed_err[after]))) if after.any() else None,
        "torque_saturation_fraction": _f(np.mean(sat)),
    }


def _link_figures(force, stretch) -> dict:
    """RMS and max of |F| (N) and max |elongation| (m) over the control instants (all links given)."""
    return {"force_rms_n": _f(np.sqrt(np.mean(force**2))), "force_max_n": _f(np.max(force)),
            "stretch_max_m": _f(np.max(np.abs(stretch)))}


def link_metrics(result, after) -> dict:
    """The link keys of ``metrics.json``: None (null) where the run has no links."""
    links = result.modules.links if result.modules is not None else None
    if links is None or len(links.labels) == 0:
        return {**{k: None for k in LINK_KEYS}, "per_link": None, "link_force_rms_after_5s_n": None}
    force, stretch = links.force_magnitude, links.stretch
    total = _link_figures(force, stretch)
    per_link = [{"a": k.a, "b": k.b, **_link_figures(force[:, j], stretch[:, j])}
                for j, k in enumerate(result.formation.links)]
    return {"link_force_rms_n": total["force_rms_n"], "link_force_max_n": total["force_max_n"],
            "link_stretch_max_m": total["stretch_max_m"], "per_link": per_link,
            "link_force_rms_after_5s_n": _f(np.sqrt(np.mean(force[after] ** 2))) if after.any() else None}


def reached_end(result) -> bool:
    """Whether the VRS reached the end of its path: stopped at the end of an open path, or
    completed a lap of a closed one (the VRS run, which the modules do not cut short).

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run.

    Returns
    -------
    bool
        The ``vrs_reached_end`` entry of ``metrics.json``.
    """
    vrs = result.vrs
    if vrs.reached_end:
        return True
    return bool(result.path.closed and len(vrs) and vrs["s"][-1] >= result.path.length)


def compute_metrics(result) -> dict:
    """``metrics.json`` content for a simulated run (the keys of the contract, SI units).

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run.

    Returns
    -------
    dict
        The contract's keys in order (``scenario`` ... ``config``), then the extra ones
        (``vrs_max_cross_track_after_5s_m``, ``vrs_mean_speed_m_s``, ``vrs_reached_end``,
        ``vrs_lost_path``, the link keys and ``link_force_rms_after_5s_n``).
    """
    sc, vrs, mods = result.scenario, result.vrs, result.modules
    n = result.n_steps
    t = vrs["t"][:n]
    after = t >= SETTLE_S
    cross = np.abs(vrs["cross_track"][:n])
    delta = vrs["delta"][:n]
    out: dict = {
        "scenario": sc.name,
        "duration_s": _f(t[-1]) if len(t) else 0.0,
        "n_modules": result.formation.n_modules if result.formation is not None else 0,
        "vrs_mean_cross_track_m": _f(np.mean(cross)),
        "vrs_max_cross_track_m": _f(np.max(cross)),
        "vrs_mean_cross_track_after_5s_m": _f(np.mean(cross[after])) if after.any() else None,
        "vrs_max_cross_track_after_5s_m": _f(np.max(cross[after])) if after.any() else None,
        "steering_total_variation_rad": _f(np.sum(np.abs(np.diff(delta)))),
        "vrs_mean_speed_m_s": _f(np.mean(vrs["v"][:n])),
        "vrs_reached_end": reached_end(result),
        "vrs_lost_path": bool(getattr(vrs, "lost_path", False)),
        "diverged": bool(result.diverged),
        "wall_time_s": float(result.wall_time_s),
    }
    module_keys = ("mean_pos_err_m", "max_pos_err_m", "rms_pos_err_m", "mean_pos_err_after_5s_m", "max_pos_err_after_5s_m",
                   "mean_speed_err_mps", "mean_abs_speed_err_after_5s_mps", "torque_saturation_fraction")
    if mods is None:
        out.update({k: None for k in module_keys})
        out["per_module"] = []
    else:
        pos_err, speed_err = mods.position_error, mods.speed_error
        tau_max = result.gains.plant_model.tau_max
        sat = np.any(np.abs(mods.logs["tau_cmd"]) > tau_max * (1 + 1e-9), axis=2)
        out.update(_module_figures(pos_err, speed_err, sat, after))
        out["per_module"] = [
            {"name": name, **_module_figures(pos_err[:, i], speed_err[:, i], sat[:, i], after)}
            for i, name in enumerate(result.formation.names)
        ]
    out.update(link_metrics(result, after))
    from vrs_symbolic.schedule.run import passage_metrics  # here: schedule imports the planner (casadi.Opti)

    out.update(passage_metrics(result))  # issue 21: corridor clearance and the transition (null without a corridor)
    gs = result.gains
    out["config"] = {
        "toolkit_version": __version__,
        "gains_source": display_path(gs.source) if gs.source else gs.source,
        "gains_digest": gs.digest(),
        "gains": {k: v for k, v in gs.to_dict().items() if k != "provenance"},
        "gains_overrides": {table: dict(values) for table, values in sc.overrides.items()},
        "readings": {"lookahead": sc.lookahead, "eq5_reading": sc.reading, "omega_r": sc.omega_r,
                     "eq25_resolution": sc.resolution, "eq26_mapping": sc.mapping,
                     "controller": getattr(sc, "controller", "vrs_asmc")},
        "seed": int(result.seed) if getattr(result, "seed", None) is not None else sc.seed,
        "speed_noise_mps": sc.speed_noise_mps,
        "stick_slip_amplitude": sc.stick_slip_amplitude,
        "control_rate_hz": sc.control_rate_hz,
        "plant_rate_hz": sc.plant_rate_hz,
        "path": getattr(result.path, "name", "path"),
        "path_length_m": _f(result.path.length),
        "formation": result.formation.name if result.formation is not None else None,
        "links": result.extra.get("links", {"enabled": False, "admittance": None, "eq9_reading": None}),
        "duration_source": result.extra.get("duration_source", "scenario"),
        "duration_bound_s": _f(result.extra.get("duration_bound_s", sc.duration_s)),
    }
    return {k: out[k] for k in METRIC_KEYS} | {k: v for k, v in out.items() if k not in METRIC_KEYS}
