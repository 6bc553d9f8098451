"""The exact replay of one campaign trial as an ordinary run (``vrs simulate SCENARIO --campaign DIR --trial K``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic.campaign.runner import TRIALS_FILE, load_spec, read_trials
from vrs_symbolic.campaign.trials import METRIC_COLUMNS, trial_inputs, trial_metric
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import load_scenario
from vrs_symbolic.sim import SimResult, simulate

__all__ = ["Replay", "replay_trial"]


@dataclass
class Replay:
    result: SimResult
    metrics: dict
    recorded: dict | None  # the trial's row of trials.csv, if it is there
    mismatches: list[str]  # metrics that differ from the recorded row (empty: identical)


def replay_trial(campaign_dir, trial: int, *, scenario: str | None = None) -> Replay:
    """Simulate trial ``trial`` of the campaign in folder ``campaign_dir`` alone, and compare with its row.

    ``scenario``, if given, must name the campaign's scenario (a guard against replaying the
    wrong folder).
    """
    spec = load_spec(campaign_dir)
    if isinstance(trial, bool) or not isinstance(trial, (int, np.integer)) or not 0 <= trial < spec.trials:
        raise ParamError(f"trial: expected an integer in [0, {spec.trials - 1}], got {trial!r}")
    if scenario is not None and load_scenario(scenario).name != load_scenario(spec.scenario).name:
        raise ParamError(f"scenario: the campaign in {campaign_dir} ran {spec.scenario!r}, got {scenario!r}")
    sc, gs, _ = trial_inputs(spec, int(trial))
    result = simulate(sc, gains=gs)
    metrics = compute_metrics(result)
    recorded, mismatches = None, []
    path = FsPath(campaign_dir) / TRIALS_FILE
    if path.exists():
        header, data = read_trials(path)
        rows = data[data[:, 0] == trial] if len(data) else data
        if len(rows):
            recorded = dict(zip(header, rows[0].tolist()))
            for key in METRIC_COLUMNS:
                mine = trial_metric(metrics, key)
                mine = math.nan if mine is None else float(mine)
                theirs = recorded[key]
                if not (mine == theirs or (math.isnan(mine) and math.isnan(theirs))):
                    mismatches.append(f"{key}: replay {mine!r}, trials.csv {theirs!r}")
    return Replay(result, metrics, recorded, mismatches)
