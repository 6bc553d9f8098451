"""Trials of a campaign: built from (spec, k), and simulated in batches.

A trial is an ordinary run: :func:`trial_inputs` gives the (Scenario, GainSet) pair that
:func:`vrs_symbolic.sim.simulate` replays on its own. :func:`simulate_trials` runs many at
once: trials that share everything but the plant, the start poses and the random draws (the
same scenario, formation, duration and gains; every campaign trial today) form a batch, whose
VRS is simulated once. Independent modules: the trials x modules are the columns of one
mapped module period (``simulate_modules`` with per-column plant
parameters, initial states and noise, and one divergence group per trial). Linked modules:
the linked formation step mapped over the trials
(:func:`vrs_symbolic.sim.linked.simulate_linked_trials`, per-trial plant and link parameters).
Either way each trial is computed by the same compiled Function as its single run, so the
batch gives the single runs' numbers, bit for bit.
"""

from __future__ import annotations

import functools
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic.campaign.variations import (VariationSpec, apply_draw, draw_trial, link_consistent_draw,
                                              parse_variations)
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import ParamError
from vrs_symbolic.sim import RunPlan, SimResult, module_drive, plan_loop, plan_run, run_facts, vrs_motion
from vrs_symbolic.sim.modules import simulate_modules

__all__ = ["CampaignSpec", "CampaignSetup", "campaign_setup", "trial_inputs", "trial_plan", "simulate_trials", "trial_rows",
           "METRIC_COLUMNS", "DEFAULT_VARY", "trial_metric"]

#: plant mass, inertia and resistance +-30/30/40 %, start offsets +-0.3 m and +-0.2 rad
DEFAULT_VARY = "mass=0.3,inertia=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2"

#: the metrics.json keys that trials.csv holds per trial (scalars that do not depend on the machine)
METRIC_COLUMNS = ("diverged", "duration_s", "mean_pos_err_m", "max_pos_err_m", "rms_pos_err_m",
                  "mean_pos_err_after_5s_m", "max_pos_err_after_5s_m", "mean_speed_err_mps",
                  "mean_abs_speed_err_after_5s_mps", "torque_saturation_fraction", "vrs_mean_cross_track_after_5s_m",
                  "link_force_max_n", "n_links_broken", "mean_pos_err_sensed_m", "mean_pos_err_sensed_after_5s_m")


def trial_metric(metrics: dict, key: str):
    """The ``trials.csv`` value of column ``key`` (of :data:`METRIC_COLUMNS`) from a run's metrics:
    the metric itself, except ``n_links_broken``, the length of ``links_broken`` (None without links)."""
    if key == "n_links_broken":
        broken = metrics["links_broken"]
        return None if broken is None else len(broken)
    return metrics[key]


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParamError(f"{name}: expected an integer >= 1, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class CampaignSpec:
    """Everything the trials of a campaign depend on (``campaign.json`` of its folder).

    Parameters
    ----------
    scenario : str
        Scenario name or TOML file (a file is kept as an absolute path).
    trials : int
        Number of trials, k = 0 .. trials - 1.
    vary : VariationSpec, text or mapping
        What is varied (:func:`~vrs_symbolic.variation_spec.parse_variations`); default
        :data:`DEFAULT_VARY`, the spreads of issue 14's fig10 campaign.
    seed : int
        The campaign seed: trial k depends only on (seed, k).
    gains : str or None
        Gain set name or file (default: the scenario's).
    duration_s : float or None
        Simulated time (default: the scenario's).
    threshold_m : float
        "Bounded": max module position error after 5 s below this, and not diverged.
    chunk_size : int
        Trials per unit of work, checkpoint and batch (does not change any result).
    links : bool or None
        Simulate the formation's physical links (None: the scenario's ``[links] enabled``).
        Linked or not, the trials of a chunk run batched.
    plant_rate_hz : float or None
        Plant integration rate of every trial instead of the scenario's (None: the scenario's,
        1000 Hz for every shipped one, the reference mode), a whole multiple of the control rate
        (as ``simulate(plant_rate_hz=)``; ``bench/bench_plant_rate.py`` says what it costs in accuracy).
    law : str or None
        The module controller of every trial instead of the scenario's (as ``simulate(law=)``:
        ``"vrs_asmc"``, ``"individual_pid"`` or ``"nmpc"``; None: the scenario's).
    """

    scenario: str
    trials: int
    vary: VariationSpec | str = DEFAULT_VARY
    seed: int = 0
    gains: str | None = None
    duration_s: float | None = None
    threshold_m: float = 0.5
    chunk_size: int = 25
    links: bool | None = None
    plant_rate_hz: float | None = None
    law: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "trials", _positive_int("trials", self.trials))
        object.__setattr__(self, "chunk_size", _positive_int("chunk_size", self.chunk_size))
        object.__setattr__(self, "vary", parse_variations(self.vary))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParamError(f"seed: expected an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        t = self.threshold_m
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t <= 0:
            raise ParamError(f"threshold_m: expected a positive number, got {t!r}")
        object.__setattr__(self, "threshold_m", float(t))
        if self.links is not None and not isinstance(self.links, bool):
            raise ParamError(f"links: expected True, False or None, got {self.links!r}")
        d = self.duration_s
        if isinstance(d, int) and not isinstance(d, bool) and abs(d) > 1e300:  # math.isfinite would overflow
            raise ParamError(f"duration_s: expected a positive number or None, got an integer of {len(str(d))} digits")
        if d is not None and (isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d <= 0):
            raise ParamError(f"duration_s: expected a positive number or None, got {d!r}")
        r = self.plant_rate_hz
        if r is not None:
            if isinstance(r, bool) or not isinstance(r, (int, float)):
                raise ParamError(f"plant_rate_hz: expected a positive number or None, got {r!r:.60}")
            if not (math.isfinite(float(r)) and float(r) > 0):
                raise ParamError(f"plant_rate_hz: expected a positive number or None, got {r!r}")
            object.__setattr__(self, "plant_rate_hz", float(r))
        if self.law is not None:
            from vrs_symbolic.symbolic.controllers import CONTROLLERS

            if not isinstance(self.law, str) or self.law not in CONTROLLERS:
                raise ParamError(f"law: expected one of {tuple(CONTROLLERS)} or None, got {self.law!r}")
        for name in ("scenario", "gains"):
            value = getattr(self, name)
            if value is not None and FsPath(str(value)).suffix == ".toml" and FsPath(str(value)).exists():
                object.__setattr__(self, name, str(FsPath(str(value)).resolve()))

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "trials": self.trials, "vary": self.vary.to_dict(), "seed": self.seed,
                "gains": self.gains, "duration_s": self.duration_s, "threshold_m": self.threshold_m,
                "chunk_size": self.chunk_size, "links": self.links,
                # only when set: a campaign.json written before the option existed reads back equal
                **({} if self.plant_rate_hz is None else {"plant_rate_hz": self.plant_rate_hz}),
                **({} if self.law is None else {"law": self.law})}

    @classmethod
    def from_dict(cls, data: dict) -> "CampaignSpec":
        known = {"scenario", "trials", "vary", "seed", "gains", "duration_s", "threshold_m", "chunk_size", "links",
                 "plant_rate_hz", "law"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParamError(f"campaign spec: unknown key(s) {unknown}; known: {sorted(known)}")
        return cls(**data)

    @property
    def trial_key(self) -> str:
        """What the trials depend on (not their number, threshold or chunking), as text."""
        return json.dumps({k: v for k, v in self.to_dict().items() if k in ("scenario", "vary", "seed", "gains",
                                                                            "duration_s", "links", "plant_rate_hz", "law")},
                          sort_keys=True)


@dataclass
class CampaignSetup:
    """The resolved inputs shared by the trials of a campaign, and their run plan (``plan``)."""

    spec: CampaignSpec
    scenario: object
    gains: object
    path: object
    formation: object
    base_poses: np.ndarray  # (N, 3) module start poses before the offsets
    plan: RunPlan | None = None  # the run plan of the campaign's scenario before any draw (its links, law, switches)


@functools.lru_cache(maxsize=4)
def _setup(trial_key: str) -> CampaignSetup:
    spec = CampaignSpec.from_dict({**json.loads(trial_key), "trials": 1})
    head = plan_loop(spec.scenario, gains=spec.gains)  # the scenario, gains and formation resolved
    sc, gs, fm = head.scenario, head.gains, head.formation
    if fm is None:
        raise ParamError(f"scenario: a campaign needs a scenario with a formation, got {sc.name!r} (VRS only)")
    if spec.duration_s is not None:
        sc = sc.replace(duration_s=float(spec.duration_s))
    if spec.links is not None:
        sc = sc.replace(links_enabled=spec.links)
    if spec.plant_rate_hz is not None:  # checked against the control rate by the scenario, named
        try:
            sc = sc.replace(plant_rate_hz=spec.plant_rate_hz)
        except ValueError as exc:
            raise ParamError(f"plant_rate_hz: {exc}") from None
    if spec.law is not None:
        from vrs_symbolic.sim import with_law

        sc = with_law(sc, spec.law)
    from vrs_symbolic.sim import initial_module_states

    plan = plan_run(sc, gains=gs)  # the campaign's scenario as its trials run it, before any draw
    base = initial_module_states(plan.scenario, fm, np.asarray(plan.scenario.initial_pose, float))[:, :3]
    return CampaignSetup(spec, plan.scenario, plan.gains, plan.path, plan.formation, base, plan)


def campaign_setup(spec: CampaignSpec) -> CampaignSetup:
    """The resolved scenario, gains, path, formation and start poses of ``spec`` (cached)."""
    return _setup(spec.trial_key)


def trial_inputs(spec: CampaignSpec, trial: int):
    """``(scenario, gains, draw)`` of trial ``trial``: :func:`vrs_symbolic.sim.simulate(scenario,
    gains=gains)` is its exact run."""
    setup = campaign_setup(spec)
    draw = draw_trial(spec.vary, spec.seed, trial, setup.formation.n_modules, setup.gains)
    # linked: the connectors start at rest length (unless the spec asks for stretched starts)
    draw = link_consistent_draw(draw, spec.vary, setup.scenario, setup.formation, setup.base_poses)
    sc, gs = apply_draw(draw, setup.scenario, setup.gains, setup.formation, setup.base_poses)
    return sc, gs, draw


def trial_plan(spec: CampaignSpec, trial: int) -> RunPlan:
    """The :class:`~vrs_symbolic.sim.RunPlan` of trial ``trial``: ``run_plan`` of it is the trial's
    single run, :func:`simulate_trials` takes it as a run."""
    sc, gs, _ = trial_inputs(spec, trial)
    return plan_run(sc, gains=gs)


def _batch_key(sc, gs) -> str:
    """Trials with equal keys share the VRS run and the loop's shared inputs: one batch."""
    neutral = sc.replace(module_initial_poses=None, seed=0, link_stiffness_scale=1.0)
    return repr((neutral, gs.pursuit, gs.module, gs.model, gs.admittance))


def _unlinked_batch(plan, vrs, drives, plants, formations, slots=None):
    """The trials x modules of independent modules: one mapped module period, a group per trial.

    ``plan``: the batch's :class:`~vrs_symbolic.sim.RunPlan`; ``slots``: the moving slots of a slot
    schedule ((K, 6, N), shared by the trials); default the formation's fixed slots."""
    sc0, fm = plan.scenario, plan.formation
    N, T = fm.n_modules, len(drives)
    resistance = None
    if drives[0].resistance is not None:
        resistance = np.concatenate([d.resistance for d in drives], axis=1)
    traj = simulate_modules(
        vrs.pose, np.column_stack([vrs["v"], vrs["omega"]]),
        np.tile(fm.slots(), (1, T)) if slots is None else np.tile(slots, (1, 1, T)),
        np.concatenate([d.X0 for d in drives]), plan.loop_parameters, dt=sc0.dt, substeps=sc0.plant_substeps,
        options=plan.law_options, noise=np.concatenate([d.noise for d in drives], axis=1),
        resistance_scale=resistance, divergence_bound_m=sc0.divergence_bound_m,
        latency_periods=sc0.sensors.latency_periods, estimator=sc0.sensors.estimator_params,
        plant=np.repeat(plants, N, axis=0), groups=np.repeat(np.arange(T), N))
    return [traj.group(g, np.arange(g * N, (g + 1) * N)) for g in range(T)]


def _linked_batch(plan, vrs, drives, plants, formations, slots=None):
    """The trials of a linked formation: the linked step mapped over the trials, one call per period.

    ``plan``: the batch's :class:`~vrs_symbolic.sim.RunPlan`; ``slots``: the moving slots of a slot
    schedule ((K, 6, N), shared by the trials); default the formation's fixed slots."""
    from vrs_symbolic.sim.linked import LinkedModules, simulate_linked_trials

    sc0, fm = plan.scenario, plan.formation
    N = fm.n_modules
    stack = (lambda name: None if getattr(drives[0], name) is None
             else np.stack([getattr(d, name) for d in drives], axis=1))
    return simulate_linked_trials(
        vrs.pose, np.column_stack([vrs["v"], vrs["omega"]]), fm.slots() if slots is None else slots,
        np.stack([d.X0 for d in drives]),
        plan.loop_parameters, [LinkedModules.of_formation(f) for f in formations], dt=sc0.dt,
        substeps=sc0.plant_substeps, options=plan.law_options, noise=stack("noise"),
        force_noise=stack("force_noise"), admittance_on=plan.admittance_on,
        resistance_scale=stack("resistance"), divergence_bound_m=sc0.divergence_bound_m,
        latency_periods=sc0.sensors.latency_periods, plant=np.repeat(plants[:, None, :], N, axis=1),
        estimator=sc0.sensors.estimator_params)


def _run_pair(run):
    """``(scenario, gains)`` of a run given as a pair or as a :class:`~vrs_symbolic.sim.RunPlan`
    (made by ``plan_run(scenario, gains=gains)``, nothing else changed)."""
    if isinstance(run, RunPlan):
        return run.scenario, run.gains
    return run


def simulate_trials(runs) -> list[SimResult]:
    """Simulate ``(scenario, gains)`` runs (with formations), batched; one SimResult per run.

    A run may also be a :class:`~vrs_symbolic.sim.RunPlan` of ``plan_run(scenario, gains=gains)``
    (:func:`trial_plan`). Runs that share a batch key (everything but the plant mismatch, the
    module start poses and the noise seed) are stepped together on the plan of the batch's first
    run; each result is what ``simulate(scenario, gains=gains)`` gives, up to its ``wall_time_s``
    (the batch's time shared equally).
    Independent modules: the trials x modules are the columns of one mapped module period.
    Linked modules (one coupled plant per formation): the linked formation step mapped over
    the trials, each with its own link parameters (a varied stiffness stays in the batch).
    """
    runs = [_run_pair(run) for run in runs]
    results: list[SimResult | None] = [None] * len(runs)
    batches: dict[str, list[int]] = {}
    for i, (sc, gs) in enumerate(runs):
        batches.setdefault(_batch_key(sc, gs), []).append(i)
    for members in batches.values():
        t0 = time.perf_counter()
        sc0, gs0 = runs[members[0]]
        # the batch's plan (as simulate: its corridor and slot schedule, refused if the formation does not fit)
        plan = plan_run(sc0, gains=gs0)
        path_obj, fm = plan.path, plan.formation
        if fm is None:
            raise ParamError(f"runs: scenario {sc0.name!r} has no formation")
        schedule = plan.moving_schedule
        vrs, q_F0 = vrs_motion(plan.scenario, plan.gains, path_obj, fm, v_max_at=plan.v_max_at)
        if plan.corridor is not None:
            from vrs_symbolic.schedule.run import check_references

            check_references(plan.scenario, schedule, vrs, path_obj, plan.corridor, fm)  # no reference through a wall
        drives, plants, formations = [], [], []
        for i in members:
            sc, gs = runs[i]
            drives.append(module_drive(sc, fm, vrs, q_F0))
            plants.append(gs.with_overrides(sc.overrides).plant_model.to_vector())
            formations.append(fm.with_link_stiffness_scaled(sc.link_stiffness_scale) if plan.linked else fm)
        slots = None
        if schedule is not None:
            from vrs_symbolic.schedule.run import moving_slots_along

            slots = moving_slots_along(schedule, vrs, fm)
        batch = _linked_batch if plan.linked else _unlinked_batch
        trajectories = batch(plan, vrs, drives, np.array(plants), formations, slots)
        share = (time.perf_counter() - t0) / len(members)
        for i, drive, traj in zip(members, drives, trajectories):
            sc, gs = runs[i]
            res = SimResult(sc, gs.with_overrides(sc.overrides), path_obj, vrs, fm, traj, seed=drive.seed,
                            extra=run_facts(sc, linked=plan.linked, admittance_on=plan.admittance_on), plan=plan)
            if plan.corridor is not None:
                res.extra["corridor"] = plan.corridor
            if schedule is not None:
                res.extra["schedule"] = schedule
            res.wall_time_s = share
            results[i] = res
    return results  # type: ignore[return-value]


def _cell(value):
    if value is None:
        return math.nan
    if isinstance(value, bool):
        return int(value)
    return float(value)


def trial_rows(spec: CampaignSpec, trials) -> list[dict]:
    """The ``trials.csv`` rows of ``trials`` (indices): draws and metrics, batched runs."""
    trials = [int(k) for k in trials]
    inputs = [trial_inputs(spec, k) for k in trials]
    results = simulate_trials([(sc, gs) for sc, gs, _ in inputs])
    names = campaign_setup(spec).formation.names
    rows = []
    for k, (_, _, draw), res in zip(trials, inputs, results):
        metrics = compute_metrics(res)
        rows.append({"trial": k, **draw.columns(names), **{m: _cell(trial_metric(metrics, m)) for m in METRIC_COLUMNS}})
    return rows
