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
#: A run that did not diverge is still flagged as bad (``run_warnings``) when its torques saturate
#: on more than this fraction of the control instants ...
WARN_SATURATION_FRACTION = 0.2
#: ... or when its largest module error after 5 s exceeds the formation's scale: its largest slot
#: distance from the VRS centre, and at least this (m).
WARN_ERROR_FLOOR_M = 0.5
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


def _sensed_figures(sensed_err, after) -> dict:
    """The position error as the controllers read it (:attr:`ModuleTrajectory.sensed_position_error`:
    the sensed or estimated position against the desired one), mean over the run and after 5 s, m.

    Without ``[sensors]`` (no sensor error, latency or estimator) the controllers read the true
    position, so these equal ``mean_pos_err_m`` and ``mean_pos_err_after_5s_m``. With sensors they
    are the like-for-like figure for an experiment that reports the robots' own estimate."""
    return {"mean_pos_err_sensed_m": _f(np.mean(sensed_err)),
            "mean_pos_err_sensed_after_5s_m": _f(np.mean(sensed_err[after])) if after.any() else None}


def _link_figures(force, stretch) -> dict:
    """RMS and max of |F| (N) and max |elongation| (m) over the control instants (all links given)."""
    return {"force_rms_n": _f(np.sqrt(np.mean(force**2))), "force_max_n": _f(np.max(force)),
            "stretch_max_m": _f(np.max(np.abs(stretch)))}


def link_metrics(result, after) -> dict:
    """The link keys of ``metrics.json``: None (null) where the run has no links."""
    links = result.modules.links if result.modules is not None else None
    if links is None or len(links.labels) == 0:
        return {**{k: None for k in LINK_KEYS}, "per_link": None, "link_force_rms_after_5s_n": None,
                "links_broken": None, "first_link_break_s": None}
    force, stretch = links.force_magnitude, links.stretch
    total = _link_figures(force, stretch)
    per_link = [{"a": k.a, "b": k.b, **_link_figures(force[:, j], stretch[:, j])}
                for j, k in enumerate(result.formation.links)]
    broken = links.broken
    t = result.vrs["t"][: result.n_steps]
    return {"link_force_rms_n": total["force_rms_n"], "link_force_max_n": total["force_max_n"],
            "link_stretch_max_m": total["stretch_max_m"], "per_link": per_link,
            "link_force_rms_after_5s_n": _f(np.sqrt(np.mean(force[after] ** 2))) if after.any() else None,
            # breakaway (force_limit_n): the links that broke, and when the first one did
            "links_broken": [label for label, b in zip(links.labels, broken) if b],
            "first_link_break_s": _f(t[int(np.min(links.break_step[broken]))]) if broken.any() else None}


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


#: Values of ``metrics.json``'s ``divergence_cause`` (None: the run did not diverge).
DIVERGENCE_CAUSES = ("vrs_lost_path", "vrs_state_not_finite", "plant_state_not_finite", "controller_state_not_finite",
                     "module_error_above_bound")


def divergence_cause(result) -> str | None:
    """Why a run diverged, one of :data:`DIVERGENCE_CAUSES` (None when it did not).

    ``plant_state_not_finite`` is the plant integrator blowing up (or torques that were not
    finite): a numerical failure of the simulation, not of the controller, which is what
    ``module_error_above_bound`` (a module beyond the scenario's ``divergence_bound_m``) and
    ``controller_state_not_finite`` report.
    """
    from vrs_symbolic.sim.modules import position_error

    if not result.diverged:
        return None
    vrs, mods = result.vrs, result.modules
    if getattr(vrs, "lost_path", False):
        return "vrs_lost_path"
    if getattr(vrs, "diverged", False):
        return "vrs_state_not_finite"
    if mods.X_end is not None and not np.isfinite(mods.X_end).all():
        return "plant_state_not_finite"
    bound = result.scenario.divergence_bound_m
    last_ref = mods.logs["q_r"][mods.k_end - 1]
    if mods.X_end is not None and np.any(position_error(mods.X_end, last_ref) > bound):
        return "module_error_above_bound"
    if np.any(mods.position_error > bound):
        return "module_error_above_bound"
    return "controller_state_not_finite"


def run_warnings(metrics: dict, formation) -> list[str]:
    """One-line warnings for a run that is bad but did not diverge (empty when it is fine).

    A run is flagged when its torques saturate on more than ``WARN_SATURATION_FRACTION`` of the
    control instants, or when its largest module error after 5 s exceeds the formation's scale
    (its largest slot distance ``max(l)``, at least ``WARN_ERROR_FLOOR_M``). A diverged run has
    its own flag (``diverged``) and gets no warning here.

    Parameters
    ----------
    metrics : dict
        The figures of :func:`compute_metrics` (``diverged``, ``torque_saturation_fraction``,
        ``max_pos_err_after_5s_m``).
    formation : Formation or None
        The run's formation (None: a VRS-only run, never flagged).
    """
    if formation is None or metrics.get("diverged"):
        return []
    found = []
    sat = metrics.get("torque_saturation_fraction")
    if sat is not None and sat > WARN_SATURATION_FRACTION:
        found.append(f"torques saturate on {100 * sat:.0f} % of the control instants "
                     f"(more than {100 * WARN_SATURATION_FRACTION:.0f} %): the torque layer is out of authority")
    scale = max(WARN_ERROR_FLOOR_M, max(formation.l))
    err = metrics.get("max_pos_err_after_5s_m")
    if err is not None and err > scale:
        found.append(f"the largest module error after 5 s, {err:.3g} m, exceeds the formation's scale of {scale:.3g} m: "
                     f"the formation did not hold, although the run did not diverge")
    return found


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
        ``vrs_lost_path``, ``mean_pos_err_sensed_m`` and ``mean_pos_err_sensed_after_5s_m`` (the
        error from what the controllers read; equal to the true one without ``[sensors]``), the
        link keys, ``link_force_rms_after_5s_n``, ``links_broken``, ``first_link_break_s`` and
        ``run_warnings`` (:func:`run_warnings`, a list of one-line texts, empty for a good run).
    """
    from vrs_symbolic.sim import SimResult
    from vrs_symbolic.sim.plan import law_readings

    if not isinstance(result, SimResult):
        raise TypeError(f"result: expected a SimResult (of vrs_symbolic.sim.simulate), got {type(result).__name__}: "
                        f"{result!r:.60}")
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
    cause = divergence_cause(result)
    module_keys = ("mean_pos_err_m", "max_pos_err_m", "rms_pos_err_m", "mean_pos_err_after_5s_m", "max_pos_err_after_5s_m",
                   "mean_speed_err_mps", "mean_abs_speed_err_after_5s_mps", "torque_saturation_fraction")
    if mods is None:
        out.update({k: None for k in module_keys + ("mean_pos_err_sensed_m", "mean_pos_err_sensed_after_5s_m")})
        out["per_module"] = []
    else:
        pos_err, speed_err = mods.position_error, mods.speed_error
        tau_max = result.gains.plant_model.tau_max
        sat = np.any(np.abs(mods.logs["tau_cmd"]) > tau_max * (1 + 1e-9), axis=2)
        out.update(_module_figures(pos_err, speed_err, sat, after))
        out.update(_sensed_figures(mods.sensed_position_error, after))
        out["per_module"] = [
            {"name": name, **_module_figures(pos_err[:, i], speed_err[:, i], sat[:, i], after)}
            for i, name in enumerate(result.formation.names)
        ]
    out.update(link_metrics(result, after))
    if cause == "plant_state_not_finite" and out["per_link"] is not None:
        # the period that blew up is not logged: the figures of the logged ones (0.0 at a first-period
        # blow-up) would read as slack links, so the peak is reported as not known
        out.update({k: None for k in LINK_KEYS + ("link_force_rms_after_5s_n",)})
        out["per_link"] = [{"a": e["a"], "b": e["b"], "force_rms_n": None, "force_max_n": None, "stretch_max_m": None}
                           for e in out["per_link"]]
    out["run_warnings"] = run_warnings(out, result.formation)
    out["divergence_cause"] = cause
    from vrs_symbolic.schedule.run import passage_metrics  # here: schedule imports the planner (casadi.Opti)

    out.update(passage_metrics(result))  # issue 21: corridor clearance and the transition (null without a corridor)
    gs = result.gains
    out["config"] = {
        "toolkit_version": __version__,
        "gains_source": display_path(gs.source) if gs.source else gs.source,
        "gains_digest": gs.digest(),
        "gains": {k: v for k, v in gs.to_dict().items() if k != "provenance"},
        "gains_overrides": {table: dict(values) for table, values in sc.overrides.items()},
        # the law that ran (the plan's options, switches merged); a result put together by hand: the scenario's
        "readings": result.plan.readings if getattr(result, "plan", None) is not None else law_readings(sc.law),
        "seed": int(result.seed) if getattr(result, "seed", None) is not None else sc.seed,
        "speed_noise_mps": sc.speed_noise_mps,
        "stick_slip_amplitude": sc.stick_slip_amplitude,
        "ground": {"model": sc.ground_model, "mean": sc.ground_mean, "amplitude": sc.stick_slip_amplitude,
                   "hold_s": sc.stick_slip_hold_s},
        "control_rate_hz": sc.control_rate_hz,
        "plant_rate_hz": sc.plant_rate_hz,
        "path": getattr(result.path, "name", "path"),
        "path_length_m": _f(result.path.length),
        "formation": result.formation.name if result.formation is not None else None,
        "links": result.extra.get("links", {"enabled": False, "admittance": None, "eq9_reading": None}),
        "duration_source": result.extra.get("duration_source", "scenario"),
        "duration_bound_s": _f(result.extra.get("duration_bound_s", sc.duration_s)),
        "controller": result.extra.get("controller", "casadi"),  # "c-double" / "c-float": software in the loop
    }
    return {k: out[k] for k in METRIC_KEYS} | {k: v for k, v in out.items() if k not in METRIC_KEYS}
