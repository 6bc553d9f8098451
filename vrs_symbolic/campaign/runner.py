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

import contextlib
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
from vrs_symbolic.campaign.digests import changed_inputs, input_digests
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
#: the phases of :func:`run_campaign`, each announced on stderr as it starts (``vrs_symbolic.progress.Phases``)
CAMPAIGN_PHASES = ("compile", "workers", "trials", "summary", "figures")
FIGURES_DIR = "figures"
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
    try:
        rows = [[float(x) for x in line.split(",")] for line in complete[1:]]
    except ValueError:
        bad = next(i for i, line in enumerate(complete[1:], 2) if not _numbers(line))
        raise ParamError(f"{path}, line {bad}: not a row of numbers {complete[bad - 1][:60]!r}; "
                         "not a trials.csv this toolkit wrote") from None
    if any(len(r) != len(header) for r in rows):
        raise ParamError(f"trials: {path} has a row whose length differs from its header")
    return header, np.array(rows, float).reshape(len(rows), len(header))


def _numbers(line: str) -> bool:
    try:
        [float(x) for x in line.split(",")]
    except ValueError:
        return False
    return True


def load_spec(out_dir) -> CampaignSpec:
    """The spec of the campaign in folder ``out_dir`` (its ``campaign.json``)."""
    return CampaignSpec.from_dict(_read_manifest(out_dir)["spec"])


def _read_manifest(out_dir) -> dict:
    """``campaign.json`` of ``out_dir`` as a dict with a ``spec`` table (ParamError if it is not one)."""
    path = FsPath(out_dir) / SPEC_FILE
    if not path.exists():
        raise FileNotFoundError(f"campaign: no {SPEC_FILE} in {out_dir} (not a campaign folder)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParamError(f"campaign: {path} is not valid JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("spec"), dict):
        raise ParamError(f"campaign: {path} is not a campaign file (expected a JSON object with a 'spec' table)")
    return data


def _saved_digests(out: FsPath) -> dict:
    digests = _read_manifest(out).get("digests")
    return digests if isinstance(digests, dict) else {}


@contextlib.contextmanager
def _folder_lock(out: FsPath):
    """Hold an exclusive lock on the folder ``out`` for the duration of the block.

    An advisory ``flock`` on the folder itself (no lock file: the folder holds exactly the
    files of the campaign); the kernel drops it when the process ends, so a killed campaign
    never leaves the folder locked.
    """
    import fcntl

    fd = os.open(out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ParamError(f"out_dir: another campaign is writing into {str(out)!r} (the folder is locked); wait "
                             "for it to end or choose another folder") from None
        yield
    finally:
        os.close(fd)  # releases the lock


def _owned_files(out: FsPath) -> list[FsPath]:
    """The files an earlier campaign in ``out`` wrote (its manifest), never anything else."""
    names = [TRIALS_FILE, SUMMARY_FILE]
    listed = _read_manifest(out).get("files") if (out / SPEC_FILE).exists() else None
    if isinstance(listed, list):
        names += [n for n in listed if isinstance(n, str) and n.startswith(FIGURES_DIR + "/") and ".." not in n]
    elif (out / SPEC_FILE).exists():  # a campaign.json of an older version lists nothing: the names campaigns draw
        figures = out / FIGURES_DIR
        names += [f"{FIGURES_DIR}/{p.name}" for p in sorted(figures.glob("error_vs_*.png"))]
        names += [f"{FIGURES_DIR}/ecdf_error.png"]
    return [out / n for n in names]


def _check_folder(out: FsPath, *, resume: bool, force: bool) -> None:
    """Refuse a folder that is not this campaign's to write into (before any work starts)."""
    if out.exists() and not out.is_dir():
        raise ParamError(f"out_dir: {str(out)!r} exists and is not a folder")
    if not out.exists():
        if resume:
            raise ParamError(f"resume: {str(out)!r} does not exist (nothing to resume)")
        return
    entries = [e for e in os.listdir(out) if not (e.startswith(".") and e.endswith(".tmp"))]
    if (out / SPEC_FILE).exists():
        _read_manifest(out)  # a corrupt campaign.json is refused by name, whatever the mode
        if not resume and not force:
            raise ParamError(f"out_dir: {str(out)!r} holds a campaign already; pass --resume to finish it or --force "
                             "to replace its results")
        return
    if entries:
        shown = ", ".join(sorted(entries)[:3]) + (", ..." if len(entries) > 3 else "")
        raise ParamError(f"out_dir: {str(out)!r} is not empty ({shown}) and holds no {SPEC_FILE}: it is not a "
                         "campaign's folder; choose a new or empty folder")
    if resume:
        raise ParamError(f"resume: {str(out)!r} holds no {SPEC_FILE} (nothing to resume)")


def _write_manifest(out: FsPath, spec: CampaignSpec, digests: dict, files: list[str]) -> None:
    atomic_write_text(out / SPEC_FILE, json.dumps({"toolkit_version": __version__, "spec": spec.to_dict(),
                                                   "digests": digests, "files": sorted(set(files))}, indent=2) + "\n")


def _resume_point(spec: CampaignSpec, out: FsPath, columns: list[str], digests: dict, scenario) -> int:
    """Trials already in ``trials.csv`` as whole chunks (the file is cut back to them); ``scenario``:
    the campaign's (its legacy digest recognises a ``campaign.json`` of before, ``changed_inputs``)."""
    old = load_spec(out)
    if old.to_dict() != spec.to_dict():
        differ = sorted(k for k, v in spec.to_dict().items() if old.to_dict().get(k) != v)
        raise ParamError(f"resume: the campaign in {out} was run with other settings ({', '.join(differ)}); "
                         f"saved {({k: old.to_dict()[k] for k in differ})}")
    saved = _saved_digests(out)
    differ = changed_inputs(digests, saved, scenario)
    if not saved:
        import warnings

        warnings.warn(f"resume: {out / SPEC_FILE} records no digests (an older campaign): a changed gain, scenario, "
                      "formation or path file cannot be detected", stacklevel=3)
    if differ:
        raise ParamError(f"resume: the {', '.join(differ)} of the campaign in {out} changed since it was run "
                         f"(the digests in {SPEC_FILE} differ); rerun with --force to start again")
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


def _current_setup(spec: CampaignSpec, digests: dict | None = None):
    """``campaign_setup(spec)``, read again from the files when they changed since it was cached.

    The setup is cached by the spec's text (file names, not contents); a gain, scenario,
    formation or path file edited between two campaigns of one process (or of one long-lived
    dask worker) must not run the trials with the old contents.
    """
    from vrs_symbolic.campaign.trials import _setup

    if digests is None:  # the parent: always from the files as they are now
        _setup.cache_clear()
        return campaign_setup(spec)
    setup = campaign_setup(spec)
    if input_digests(setup) != digests:
        _setup.cache_clear()
        setup = campaign_setup(spec)
        if input_digests(setup) != digests:
            raise ParamError("campaign: the gain, scenario, formation or path files changed while the campaign ran")
    return setup


def _run_chunk(spec_dict: dict, trials: list[int], digests: dict | None = None) -> list[dict]:
    """One unit of work (module level, so that worker processes can run it); ``digests``: the
    inputs the campaign started with (the worker's cached setup is checked against them)."""
    spec = CampaignSpec.from_dict(spec_dict)
    if digests is not None:
        _current_setup(spec, digests)
    return trial_rows(spec, trials)


def _append(path: FsPath, text: str) -> None:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def run_campaign(spec: CampaignSpec, out_dir, *, workers: int | None = None, dask: str | None = None,
                 resume: bool = False, plots: bool = True, progress: bool = True, force: bool = False) -> CampaignResult:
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
        Keep the trials already in ``out_dir`` and run the rest (the settings and the digests of
        the gains, scenario, formation and path must be the same).
    plots, progress : bool
        Draw the figures; report progress on stderr.
    force : bool
        Replace the results of the campaign already in ``out_dir`` (without it, and without
        ``resume``, a folder holding a campaign is refused). Only the files that campaign wrote
        (its ``campaign.json`` lists them) are removed, and only once the new run has started.

    The folder must be new, empty or a campaign's; it is locked while the campaign writes
    (a second campaign into it is refused). Bad input is refused before any trial runs.

    Raises
    ------
    CampaignInterrupted
        On Ctrl-C, after the running chunks are saved and a partial summary is written (a
        second Ctrl-C aborts at once with KeyboardInterrupt; ``resume`` repairs the file).
    """
    if not isinstance(spec, CampaignSpec):
        raise TypeError(f"spec: expected a CampaignSpec, got {type(spec).__name__}")
    t0 = time.perf_counter()
    if not str(os.fspath(out_dir)).strip():
        raise ParamError(f"out_dir: expected a folder name, got {os.fspath(out_dir)!r}")
    out = FsPath(out_dir)
    from vrs_symbolic.limits import check_campaign

    check_campaign(trials=spec.trials, workers=workers, dask=dask)
    _check_folder(out, resume=resume, force=force)
    setup = _current_setup(spec)
    if setup.scenario.duration_s <= SETTLE_S:  # the errors after SETTLE_S would not exist: refuse before the trials
        raise ParamError(f"duration_s: the runs must last longer than {SETTLE_S:g} s for the errors after it, "
                         f"got {setup.scenario.duration_s:g} s")
    linked = setup.plan.linked  # the links the trials run, from the campaign's run plan
    if spec.links is True and setup.formation.n_links == 0:  # options that would do nothing are refused
        raise ParamError(f"links: True (on), but formation {setup.formation.name!r} has no links; the trials would "
                         "run unlinked all the same")
    if spec.vary.get("link_stiffness") is not None and not linked:
        raise ParamError(f"vary: link_stiffness varies the links, but these trials run without links (formation "
                         f"{setup.formation.name!r} has {setup.formation.n_links}, links {spec.links!r}); drop it")
    if linked:  # the trials' RK4 plant step against the stiffest link mode
        from vrs_symbolic.sim.step_checks import check_linked_plant_step

        sc = setup.scenario
        stiffness, plant = _stiffest_draw(spec, sc.link_stiffness_scale, setup.plan.loop_parameters.plant)
        check_linked_plant_step(sc, setup.formation.with_link_stiffness_scaled(stiffness), plant, setup.base_poses)
    digests = input_digests(setup)
    out.mkdir(parents=True, exist_ok=True)
    with _folder_lock(out):
        _check_folder(out, resume=resume, force=force)  # again, under the lock: another run may have started
        return _run_locked(spec, setup, out, digests, t0, workers=workers, dask=dask, resume=resume, plots=plots,
                           progress=progress)


def _stiffest_draw(spec: CampaignSpec, stiffness_scale: float, plant):
    """The stiffest links and lightest modules any trial can draw (the fastest link mode)."""
    from vrs_symbolic.campaign.variations import RELATIVE

    k = spec.vary.get("link_stiffness")
    if k is not None:
        stiffness_scale *= 1.0 + k.spread
    for name, attr in (("mass", "m"), ("inertia", "I")):
        v = spec.vary.get(name)
        if v is not None:
            base = getattr(plant, attr)
            low = base * (1.0 - v.spread) if v.kind == RELATIVE else base - v.spread
            if low > 0:
                plant = plant.replace(**{attr: low})
    return stiffness_scale, plant


def _chunks(start: int, trials: int, size: int):
    """The chunks of trials from ``start``, made as they are submitted (never all at once)."""
    for s in range(start, trials, size):
        yield list(range(s, min(s + size, trials)))


def _run_locked(spec, setup, out: FsPath, digests: dict, t0: float, *, workers, dask, resume, plots,
                progress) -> CampaignResult:
    """:func:`run_campaign` once the folder is checked and locked."""
    from vrs_symbolic.progress import Phases
    from vrs_symbolic.sim import prebuild_loop_functions

    phases = Phases(CAMPAIGN_PHASES, f"campaign {setup.scenario.name}", enabled=progress)
    phases.start("compile", "the module loop of the trials")
    prebuild_loop_functions([setup.plan])  # compiled once here, not in every worker
    columns = expected_columns(spec)
    path = out / TRIALS_FILE
    done = _resume_point(spec, out, columns, digests, setup.scenario) if resume else 0
    n_chunks = -(-(spec.trials - done) // spec.chunk_size)
    chunk_iter = _chunks(done, spec.trials, spec.chunk_size)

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

    # the executor first: Ctrl-C or SIGTERM while it starts (or connects) ends the run at once
    phases.start("workers", f"dask {dask}" if dask is not None else f"{workers or 'default'} worker(s)")
    with open_executor(workers, dask) as executor, interrupt_to_stop(StopRequest(), message=None,
                                                                      keep_ignored=True) as stop:
        # the run has started (the executor is up): only now are the old results replaced
        if not resume:  # a fresh run: nothing of an earlier one stays, and nothing else is touched
            for stale in _owned_files(out):
                if stale.is_file() or stale.is_symlink():
                    stale.unlink()
        kept = [str(f.relative_to(out)) for f in _owned_files(out)[2:]] if resume and (out / SPEC_FILE).exists() else []
        _write_manifest(out, spec, digests, kept)
        if done == 0:
            atomic_write_text(path, ",".join(columns) + "\n")
        submitted = 0
        phases.start("trials", f"{spec.trials - done} trial(s) in {n_chunks} chunk(s)" + (f", {done} kept" if done else ""))
        while next_chunk < n_chunks and not stop.requested:
            while (submitted < n_chunks and len(in_flight) < _IN_FLIGHT_PER_WORKER * executor.n_workers
                   and not stop.requested):
                in_flight[executor.submit(_run_chunk, spec.to_dict(), next(chunk_iter), digests)] = submitted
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
    phases.start("summary", "intervals, quantiles and correlations of the trials")
    header, data = read_trials(path)
    summary = summarize(spec, header, data, setup.scenario.name, claims=setup.scenario.claims)
    atomic_write_text(out / SUMMARY_FILE, json.dumps(summary, indent=2, allow_nan=False) + "\n")
    if interrupted:
        raise CampaignInterrupted(summary["completed"], spec.trials)
    if plots:
        from vrs_symbolic.campaign.figures import plot_campaign

        # listed before they are drawn, so that an interrupted drawing leaves no file the campaign forgets
        names = ["ecdf_error.png", *(f"error_vs_{c}.png" for c in varied_columns(header, spec))]
        _write_manifest(out, spec, digests, [f"{FIGURES_DIR}/{n}" for n in names])
        phases.start("figures", f"{len(names)} figure(s) in {FIGURES_DIR}/")
        plot_campaign(header, data, spec, out / FIGURES_DIR)
    phases.close()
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
