"""The checkpointed campaign: chunks of trials on an executor, ``trials.csv``, ``summary.json``.

The trials are cut into fixed chunks of ``spec.chunk_size`` (the unit of work, of batching and
of checkpointing). Chunks run on the executor (a few in flight per worker) and are appended
to ``trials.csv`` in trial order, each with one write and an fsync; a chunk that finished out
of order waits in memory for the ones before it. ``campaign.json`` (the spec) is written
first. On Ctrl-C the chunks not started are cancelled, the ones running are finished and
appended, and the run stops with a partial ``summary.json``. ``resume=True`` keeps the whole
chunks already in ``trials.csv`` (a torn last write is cut off) and runs the rest: the folder
then holds exactly the files an uninterrupted run writes, byte for byte (the summary and the
figures are always computed from ``trials.csv`` as written, never from numbers in memory).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic import __version__
from vrs_symbolic.campaign.executors import open_executor
from vrs_symbolic.campaign.statistics import (Z95, bootstrap_quantile_intervals, bounded_mask, claim_holds_count,
                                              mean_interval, varied_columns, wilson_interval)
from vrs_symbolic.campaign.trials import METRIC_COLUMNS, CampaignSpec, campaign_setup, trial_inputs, trial_rows
from vrs_symbolic.interrupts import StopRequest, interrupt_to_stop
from vrs_symbolic.metrics import SETTLE_S
from vrs_symbolic.params import ParamError, atomic_write_text

__all__ = ["CampaignResult", "run_campaign", "read_trials", "summarize", "expected_columns", "load_spec",
           "SPEC_FILE", "TRIALS_FILE", "SUMMARY_FILE", "QUANTILES", "BOOTSTRAP_RESAMPLES"]

SPEC_FILE, TRIALS_FILE, SUMMARY_FILE = "campaign.json", "trials.csv", "summary.json"
QUANTILES = (0.5, 0.9, 0.99)
BOOTSTRAP_RESAMPLES = 2000
_BOOTSTRAP_STREAM = 0xB007  # the bootstrap's seed words next to the campaign seed (no trial uses them)
_IN_FLIGHT_PER_WORKER = 2


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped the campaign; the finished chunks are saved (``completed`` trials)."""

    def __init__(self, completed: int, trials: int):
        super().__init__(f"interrupted after {completed} of {trials} trials")
        self.completed, self.trials = completed, trials


@dataclass
class CampaignResult:
    summary: dict
    out_dir: FsPath
    wall_time_s: float
    computed_trials: int  # trials simulated by this call (not those resumed from disk)


def _format(value) -> str:
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(int(value))
    return repr(float(value))  # shortest text that reads back to the same double


def _csv_text(rows, columns, header: bool) -> str:
    lines = [",".join(columns)] if header else []
    lines += [",".join(_format(row[c]) for c in columns) for row in rows]
    return "\n".join(lines) + "\n"


def expected_columns(spec: CampaignSpec) -> list[str]:
    """The ``trials.csv`` header of ``spec`` (trial, the draws, the metrics)."""
    _, _, draw = trial_inputs(spec, 0)
    return ["trial", *draw.columns(campaign_setup(spec).formation.names), *METRIC_COLUMNS]


def read_trials(path) -> tuple[list[str], np.ndarray]:
    """Header and (n, columns) float array of a ``trials.csv`` (whole lines only)."""
    text = FsPath(path).read_text(encoding="utf-8")
    lines = text.split("\n")
    complete = lines[:-1]  # the text after the last newline is a torn write (or empty)
    if not complete:
        return [], np.zeros((0, 0))
    header = complete[0].split(",")
    rows = [[float(x) for x in line.split(",")] for line in complete[1:]]
    if any(len(r) != len(header) for r in rows):
        raise ParamError(f"trials: {path} has a row whose length differs from its header")
    return header, np.array(rows, float).reshape(len(rows), len(header))


def load_spec(out_dir) -> CampaignSpec:
    """The spec of the campaign in folder ``out_dir`` (its ``campaign.json``)."""
    path = FsPath(out_dir) / SPEC_FILE
    if not path.exists():
        raise FileNotFoundError(f"campaign: no {SPEC_FILE} in {out_dir} (not a campaign folder)")
    return CampaignSpec.from_dict(json.loads(path.read_text(encoding="utf-8"))["spec"])


def _resume_point(spec: CampaignSpec, out: FsPath, columns: list[str]) -> int:
    """Trials already in ``trials.csv`` as whole chunks (the file is cut back to them)."""
    old = load_spec(out)
    if old.to_dict() != spec.to_dict():
        differ = sorted(k for k, v in spec.to_dict().items() if old.to_dict().get(k) != v)
        raise ParamError(f"resume: the campaign in {out} was run with other settings ({', '.join(differ)}); "
                         f"saved {({k: old.to_dict()[k] for k in differ})}")
    path = out / TRIALS_FILE
    if not path.exists():
        return 0
    header, data = read_trials(path)
    if header and header != columns:
        raise ParamError(f"resume: {path} has other columns than this campaign writes")
    n = len(data)
    if n and not np.array_equal(data[:, 0], np.arange(n)):
        raise ParamError(f"resume: {path} does not hold trials 0..{n - 1} in order")
    keep = n if n == spec.trials else (n // spec.chunk_size) * spec.chunk_size
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    kept = "\n".join(lines[:1 + keep]) + "\n"
    if kept != text:  # a torn write or a partial chunk: back to whole chunks
        atomic_write_text(path, kept)
    return keep


def _run_chunk(spec_dict: dict, trials: list[int]) -> list[dict]:
    """One unit of work (module level, so that worker processes can run it)."""
    return trial_rows(CampaignSpec.from_dict(spec_dict), trials)


def _append(path: FsPath, text: str) -> None:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def run_campaign(spec: CampaignSpec, out_dir, *, workers: int | None = None, dask: str | None = None,
                 resume: bool = False, plots: bool = True, progress: bool = True) -> CampaignResult:
    """Run (or with ``resume`` finish) the campaign ``spec`` into ``out_dir``.

    Parameters
    ----------
    spec : CampaignSpec
        The trials and their variations.
    out_dir : path
        Folder of ``campaign.json``, ``trials.csv``, ``summary.json`` and ``figures/``.
    workers : int or None
        Worker processes (1: in this process; default: the CPUs).
    dask : str or None
        ``"local"`` (a LocalCluster of ``workers`` on 127.0.0.1) or a scheduler address.
    resume : bool
        Keep the trials already in ``out_dir`` and run the rest (the settings must be the same).
    plots, progress : bool
        Draw the figures; report progress on stderr.

    Raises
    ------
    CampaignInterrupted
        On Ctrl-C, after the running chunks are saved and a partial summary is written (a
        second Ctrl-C aborts at once with KeyboardInterrupt; ``resume`` repairs the file).
    """
    if not isinstance(spec, CampaignSpec):
        raise TypeError(f"spec: expected a CampaignSpec, got {type(spec).__name__}")
    t0 = time.perf_counter()
    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from vrs_symbolic.sim import prebuild_loop_functions

    setup = campaign_setup(spec)
    prebuild_loop_functions([(setup.scenario, setup.gains)])  # compiled once here, not in every worker
    columns = expected_columns(spec)
    path = out / TRIALS_FILE
    done = _resume_point(spec, out, columns) if resume else 0
    if not resume:  # a fresh run: nothing of an earlier one stays (figures of other variations included)
        for stale in (path, out / SUMMARY_FILE, *sorted((out / "figures").glob("*.png"))):
            if stale.exists():
                stale.unlink()
        atomic_write_text(out / SPEC_FILE, json.dumps({"toolkit_version": __version__, "spec": spec.to_dict()},
                                                      indent=2) + "\n")
    if done == 0:
        atomic_write_text(path, ",".join(columns) + "\n")
    chunks = [list(range(s, min(s + spec.chunk_size, spec.trials))) for s in range(done, spec.trials, spec.chunk_size)]

    def say(text):
        if progress:
            print(f"campaign {setup.scenario.name}: {text}", file=sys.stderr, flush=True)

    computed, next_chunk, pending, in_flight = 0, 0, {}, {}

    def collect(futures) -> None:  # finished chunks, then whatever is now contiguous into the file
        nonlocal computed, next_chunk
        for fut in futures:
            index = in_flight.pop(fut)
            if not fut.cancelled():
                pending[index] = fut.result()  # a chunk that failed raises here
        while next_chunk in pending:
            rows = pending.pop(next_chunk)
            _append(path, _csv_text(rows, columns, header=False))
            computed += len(rows)
            next_chunk += 1

    with interrupt_to_stop(StopRequest(), message=None, keep_ignored=True) as stop, open_executor(workers, dask) as executor:
        submitted = 0
        while next_chunk < len(chunks) and not stop.requested:
            while (submitted < len(chunks) and len(in_flight) < _IN_FLIGHT_PER_WORKER * executor.n_workers
                   and not stop.requested):
                in_flight[executor.submit(_run_chunk, spec.to_dict(), chunks[submitted])] = submitted
                submitted += 1
            finished, _ = wait(list(in_flight), timeout=0.5, return_when=FIRST_COMPLETED)
            collect(finished)
            if finished:
                rate = computed / max(time.perf_counter() - t0, 1e-9)
                say(f"{done + computed}/{spec.trials} trials ({rate:.2f} trials/s)")
        if stop.requested:
            for fut in list(in_flight):
                fut.cancel()  # those not started; the running ones finish and are kept
            say(f"interrupted: finishing {sum(not f.cancelled() for f in in_flight)} running chunk(s)")
            wait(list(in_flight))
            collect(list(in_flight))
    interrupted = stop.requested
    header, data = read_trials(path)
    summary = summarize(spec, header, data, setup.scenario.name, claims=setup.scenario.claims)
    atomic_write_text(out / SUMMARY_FILE, json.dumps(summary, indent=2, allow_nan=False) + "\n")
    if interrupted:
        raise CampaignInterrupted(summary["completed"], spec.trials)
    if plots:
        from vrs_symbolic.campaign.figures import plot_campaign

        plot_campaign(header, data, spec, out / "figures")
    return CampaignResult(summary, out, time.perf_counter() - t0, computed)


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _claims(claims, header: list[str], data: np.ndarray) -> list[dict]:
    """Each claim of the scenario over the trials: the fraction of trials where it holds (Wilson
    interval). Claims against another scenario, or on a metric trials.csv does not hold, are
    listed with ``null``."""
    col = {c: i for i, c in enumerate(header)}
    out = []
    for claim in claims:
        entry = {"text": claim.text, "metric": claim.metric, "op": claim.op, "value": claim.value,
                 "band": None if claim.band is None else list(claim.band),
                 "holds": None, "holds_fraction": None, "ci95": None}
        if claim.metric in col and claim.compare_to is None and (claim.value is not None or claim.band is not None):
            k, n, ci = claim_holds_count(claim, data[:, col[claim.metric]])
            entry.update(holds=k, holds_fraction=k / n, ci95=list(ci))
        out.append(entry)
    return out


def summarize(spec: CampaignSpec, header: list[str], data: np.ndarray, scenario_name: str, claims=()) -> dict:
    """``summary.json`` of the trials in ``data`` (rows of ``trials.csv``); ``claims``: the
    scenario's, each counted over the trials."""
    from scipy.stats import spearmanr

    n = len(data)
    out: dict = {"scenario": scenario_name, "toolkit_version": __version__, "spec": spec.to_dict(),
                 "trials": spec.trials, "completed": n, "settle_s": SETTLE_S, "threshold_m": spec.threshold_m}
    if n == 0:
        return out
    col = {c: i for i, c in enumerate(header)}
    diverged = data[:, col["diverged"]] != 0
    bounded = bounded_mask(header, data, spec.threshold_m)
    k = int(bounded.sum())
    lo, hi = wilson_interval(k, n)
    out["bounded"] = k
    out["diverged"] = int(diverged.sum())
    broken = data[:, col["n_links_broken"]] if "n_links_broken" in col else np.full(n, np.nan)
    # trials that broke a link (force_limit_n), none of them bounded; null without links
    out["trials_with_broken_link"] = None if np.all(np.isnan(broken)) else int(np.sum(broken > 0))
    out["bounded_fraction"] = {"value": k / n, "ci95": [lo, hi], "method": f"Wilson score interval, z = {Z95:.6f}"}
    mean_err = data[:, col["mean_pos_err_after_5s_m"]].copy()
    if np.any(np.isnan(mean_err[~diverged])):
        raise ParamError(f"duration_s: the runs must last longer than {SETTLE_S} s for the errors after it")
    mean_err[diverged] = math.inf
    ss = np.random.SeedSequence([spec.seed, _BOOTSTRAP_STREAM])
    estimates = bootstrap_quantile_intervals(mean_err, QUANTILES, resamples=BOOTSTRAP_RESAMPLES, seed=ss)
    out["mean_pos_err_after_5s_m"] = {
        f"p{round(e.q * 100)}": {"value": _num(e.value), "ci95": [_num(e.ci95[0]), _num(e.ci95[1])]} for e in estimates}
    out["mean_pos_err_after_5s_m"]["method"] = (f"percentile bootstrap, {BOOTSTRAP_RESAMPLES} resamples; diverged trials "
                                                "count as infinite error (null)")
    means = {}  # every metric of the claims tables, as mean +- interval over the trials that did not diverge
    for key in METRIC_COLUMNS:
        x = data[~diverged, col[key]]
        if key in ("diverged", "duration_s") or len(x) < 2 or not np.all(np.isfinite(x)):
            continue
        m, (lo_m, hi_m) = mean_interval(x)
        means[key] = {"mean": m, "ci95": [lo_m, hi_m]}
    out["metric_means"] = means
    out["metric_means_method"] = "mean over the trials that did not diverge, Student-t 95 % interval"
    max_err = data[:, col["max_pos_err_after_5s_m"]].copy()
    max_err[diverged | np.isnan(max_err)] = math.inf
    worst = int(np.lexsort((data[:, 0], -max_err))[0])  # largest error, ties to the lowest trial
    params = [c for c in header if c not in METRIC_COLUMNS and c != "trial"]
    row = data[worst]
    out["worst_trial"] = {"trial": int(row[0]), "diverged": bool(diverged[worst]),
                          "max_pos_err_after_5s_m": _num(row[col["max_pos_err_after_5s_m"]]),
                          "mean_pos_err_after_5s_m": _num(row[col["mean_pos_err_after_5s_m"]]),
                          "parameters": {c: (int(row[col[c]]) if c == "noise_seed" else _num(row[col[c]]))
                                         for c in params}}
    drivers = {}
    finite_rank = np.where(np.isfinite(max_err), max_err, np.nanmax(np.where(np.isfinite(max_err), max_err, 0)) + 1)
    for c in varied_columns(header, spec):
        x = data[:, col[c]]
        rho = spearmanr(x, finite_rank).statistic if n > 2 and np.ptp(x) > 0 else math.nan
        drivers[c] = {"spearman_rho_with_max_err": _num(rho),
                      "mean_bounded": _num(np.mean(x[bounded])) if bounded.any() else None,
                      "mean_not_bounded": _num(np.mean(x[~bounded])) if (~bounded).any() else None}
    out["failure_drivers"] = drivers
    out["claims"] = _claims(claims, header, data)
    return out
