"""Run every scenario, write figures, metrics and ``reports/REPORT.md`` (``vrs reproduce``).

Every number in REPORT.md comes from this run (simulations with the exact laws, the verifier,
the tuned gain files present in ``gains/``); the prose around them is conditional on what was
measured, so the report cannot claim what the run did not show.
"""

from __future__ import annotations

import functools
import json
import os
import tempfile
import time
from pathlib import Path as FsPath
from typing import Sequence

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import atomic_write_bytes, atomic_write_text, load_gains
from vrs_symbolic.progress import Phases
from vrs_symbolic.report.common import has_random_inputs
from vrs_symbolic.report.result_cache import ResultCache
from vrs_symbolic.report.experiments import EXPERIMENTS, experiment_rows, experiments_markdown
from vrs_symbolic.report.fair_baseline import FAIR_SCENARIO, fair_baseline_markdown, fair_baseline_runs
from vrs_symbolic.report.nmpc import NMPC_CASES, section_nmpc
from vrs_symbolic.report.findings import findings_runs, section_left_out
from vrs_symbolic.report.links import links_comparison, links_markdown
from vrs_symbolic.report.passage import PASSAGE_SCENARIOS, section_passage
from vrs_symbolic.report.rate_aware import RATE_AWARE_CASES, section_rate_aware
from vrs_symbolic.report.robust_layer import (ROBUST_CASES, ROBUST_HELDOUT_CASES, ROBUST_RATE_AWARE_CASES,
                                              section_robust_layer)
from vrs_symbolic.report.robustness import ROBUSTNESS_CAMPAIGNS, campaign_summary, section_robustness
from vrs_symbolic.report.sil import SIL_CASES, section_sil
from vrs_symbolic.report.tables import repeat_rows
from vrs_symbolic.report.tuning import section_tuning
from vrs_symbolic.report.verification import verification_markdown, verification_results
from vrs_symbolic.report.writer import write_metrics_csv, write_report
from vrs_symbolic.scenarios import known_scenarios, load_scenario
from vrs_symbolic.sim import simulate

__all__ = ["DEFAULT_REPORT_DIR", "REPRODUCE_PHASES", "run_scenarios", "scenario_run", "rendered_figures", "default_workers",
           "selected_scenarios", "reproduce"]

#: Where :func:`~vrs_symbolic.report.reproduce` writes unless told otherwise.
#: Default output folder: ``reports`` of the working folder (run from the checkout root, the checkout's own)
DEFAULT_REPORT_DIR = "reports"


#: The length of the NMPC section's runs, s: its cost is about the run's own length per case (fig10,
#: 9 modules), so the section runs them shorter than the scenarios; both laws at the same length.
NMPC_DURATION_S = 30.0

#: the phases of :func:`reproduce`, each announced on stderr as it starts (``vrs_symbolic.progress.Phases``)
REPRODUCE_PHASES = ("scenarios", "figures", "seed repeats", "findings", "fair baseline", "NMPC baseline", "links",
                    "experiments", "verification", "robustness campaigns", "narrow passage", "rate-aware law",
                    "robust torque layer", "generated C in the loop", "tuned gains", "write report")


def run_scenarios(names, out_dir: FsPath, *, plots: bool = True, log=print, executor=None, phases=None,
                  cache: ResultCache | None = None) -> dict:
    """Simulate each scenario; write its metrics and figures; return {name: (result, metrics)}.

    One line per scenario goes to ``log``; on an interactive terminal a progress bar runs below.
    With an ``executor`` (``concurrent.futures``-style) the figures are drawn there while the
    next scenario runs; this returns after every figure is written. ``phases``: a
    :class:`~vrs_symbolic.progress.Phases` told when the scenarios and the figures start.
    ``cache``: a :class:`~vrs_symbolic.report.result_cache.ResultCache` the runs and their
    figures are read from when it has them, and stored in otherwise (default: none).
    """
    from vrs_symbolic.progress import ProgressBar
    from vrs_symbolic.sim import prebuild_loop_functions

    names = list(names)
    cache = cache if cache is not None else ResultCache(enabled=False)
    # the module loops of the runs to compute are independent builds: compile them side by side first
    prebuild_loop_functions([name for name in names if not cache.has("scenario_run", [name])])
    results, figures = {}, []
    if phases is not None:
        phases.start("scenarios", f"{len(names)} simulation(s)")
    with ProgressBar(len(names), "vrs reproduce", log=log, unit="scenario") as bar:
        for name in names:
            t0 = time.perf_counter()
            result, metrics = cache.call("scenario_run", scenario_run, name)
            (out_dir / "metrics").mkdir(parents=True, exist_ok=True)
            atomic_write_text(out_dir / "metrics" / f"{name}.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n")
            if plots:
                figures.append(cache.submit(executor, "scenario_figures", rendered_figures, result, key_args=[name]))
            results[name] = (result, metrics)
            bar.write(f"  {name:22s} {time.perf_counter() - t0:6.2f} s  diverged={metrics['diverged']}")
            bar.update(postfix=name)
    if phases is not None and figures:
        phases.start("figures", f"waiting for the figures of {len(figures)} run(s)")
    for done in figures:  # only this process writes into out_dir: a stopped worker leaves nothing there
        for file_name, data in done.result().items():  # a figure that failed raises here
            atomic_write_bytes(out_dir / "figures" / file_name, data)
    return results


def scenario_run(name: str):
    """``(simulate(name), compute_metrics(...))``: one scenario's run and its metrics."""
    result = simulate(name)
    return result, compute_metrics(result)


def rendered_figures(result) -> dict[str, bytes]:
    """The figures of one run as {file name: PNG bytes}, as :func:`vrs_symbolic.plots.plot_result`
    would write them (drawn in a scratch folder)."""
    from vrs_symbolic.plots import plot_result

    with tempfile.TemporaryDirectory(prefix="vrs_figures_") as scratch:
        return {FsPath(f).name: FsPath(f).read_bytes() for f in plot_result(result, scratch)}


class _LazyExecutor:
    """The workers, started at the first call (a reproduction that computes nothing starts none):
    this process (1) or spawned workers that leave Ctrl-C to it (the campaign's executors)."""

    def __init__(self, workers: int):
        self.workers = workers
        self.executor = None

    def submit(self, fn, *args, **kwargs):
        if self.executor is None:
            from vrs_symbolic.campaign.executors import open_executor

            self.executor = open_executor(self.workers)
        return self.executor.submit(fn, *args, **kwargs)

    def stop(self) -> None:
        """Cancel what is queued and end the workers now (they write no files: nothing is lost)."""
        if self.executor is None:
            return
        processes = list((getattr(self.executor, "_processes", None) or {}).values())  # no public API before 3.14
        self.executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join()

    def shutdown(self) -> None:
        if self.executor is not None:
            self.executor.shutdown(wait=True)


def default_workers() -> int:
    """Processes :func:`~vrs_symbolic.report.reproduce` uses besides its own: two, or one on a single core."""
    return 2 if (os.cpu_count() or 1) > 1 else 1


def selected_scenarios(names: Sequence[str] | None = None) -> list[str]:
    """The scenarios a reproduction runs: ``names``, each checked, or every known one.

    Raises
    ------
    ValueError
        An unknown scenario (the message lists the known ones).
    """
    names = list(names) if names else known_scenarios()
    for name in names:
        load_scenario(name)  # fail before any simulation, with the list of known scenarios
    return names


def reproduce(out_dir: str | os.PathLike = DEFAULT_REPORT_DIR, scenarios: Sequence[str] | None = None, *,
              plots: bool = True, log=print, workers: int | None = None, cache: bool = True) -> FsPath:
    """Run the scenarios and write ``metrics/``, ``figures/``, ``metrics.csv`` and ``REPORT.md``.

    Parameters
    ----------
    out_dir : path
        Output folder (created if missing); default ``reports`` of the working folder.
    scenarios : sequence of str, optional
        Scenario names (default: every known scenario).
    plots : bool
        Draw the figures.
    log : callable
        Receives one line per scenario as it completes.
    workers : int, optional
        Worker processes besides this one (default :func:`default_workers`): the figures and
        the sections that need none of the runs (tuned gains, the rate-aware law) are made
        there while this process simulates. ``1`` does everything here, in order. The files
        are the same.
    cache : bool, default True
        Read what an earlier reproduction of the same code and inputs computed, and store
        what this one computes (:class:`~vrs_symbolic.report.result_cache.ResultCache`; its key covers the
        package's files, the libraries, the compiler, the environment and the arguments).
        ``False`` computes everything and stores nothing. A scenario given by a path of its
        own (not a shipped name) turns it off. The first line of REPORT.md says what was read.

    Returns
    -------
    Path
        The ``REPORT.md`` written.
    """
    t0 = time.perf_counter()
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")
    if not isinstance(cache, bool):
        raise TypeError(f"cache: expected a bool, got {cache!r}")
    names = selected_scenarios(scenarios)
    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gains = load_gains("paper")
    phases = Phases(REPRODUCE_PHASES, "vrs reproduce")
    # the key covers the shipped files only: a scenario of the user's own (a path) is computed
    results_cache = ResultCache(enabled=cache and set(names) <= set(known_scenarios()))
    executor = _LazyExecutor(workers)
    submit = functools.partial(results_cache.submit, executor)
    selection = [sorted(names), plots]  # what a section computed from the runs depends on besides the context
    # A section that runs scenarios of its own runs when the reproduction runs them all; a subset
    # (``--scenario``) leaves it out and says so.
    selected = set(names)
    everything = selected >= set(known_scenarios())
    # (their cases that are not shipped scenarios, e.g. fig10-lemniscate, are built in code from shipped ones)
    rate_aware_cases = set(RATE_AWARE_CASES) & set(known_scenarios())
    robust_cases = {*(n for n, _ in ROBUST_CASES), *ROBUST_RATE_AWARE_CASES, *ROBUST_HELDOUT_CASES} & set(known_scenarios())
    try:
        # the tuned gain files re-simulated on their own scenarios: needs none of the runs
        tuning = submit("tuned_gains", section_tuning, None) if everything else None
        rate_aware = submit("rate_aware", section_rate_aware) if rate_aware_cases <= selected else None  # likewise
        robust = submit("robust_layer", section_robust_layer) if robust_cases <= selected else None  # likewise
        # the generated C in the closed loop (issue 24): fig10 and exp2, one row per precision
        sil = submit("sil", section_sil) if set(SIL_CASES) <= selected else None
        # the seeds of every scenario with random inputs (the claims' intervals, the experiments')
        experiments = set(EXPERIMENTS) <= selected
        wanted = [n for n in names if has_random_inputs(load_scenario(n))]
        pending = {n: submit("seed_repeats", repeat_rows, n) for n in wanted}
        # the ref. [4] baseline at the other d_0 of the sweep, over the claims' seeds (issue 27)
        fair = submit("fair_baseline", fair_baseline_runs) if {"fig10", "fig11", FAIR_SCENARIO} <= set(names) else None
        # the per-module NMPC against the paper's law (issue 27), on a worker while the rest runs
        nmpc = (submit("nmpc", section_nmpc, duration_s=NMPC_DURATION_S, instructions=True)
                if set(NMPC_CASES) <= set(names)
                else None)
        campaigns = ([submit("campaign", campaign_summary, "fig10", vary, n, links)
                      for _, vary, n, links in ROBUSTNESS_CAMPAIGNS] if "fig10" in selected else None)
        results = run_scenarios(names, out, plots=plots, log=log, executor=executor, phases=phases, cache=results_cache)
        phases.start("seed repeats", f"{len(pending)} scenario(s) with random inputs, over their seeds")
        repeats = {n: f.result() for n, f in pending.items()}
        # the sections' own runs, then their Markdown from them
        phases.start("findings")
        findings = results_cache.call("findings", findings_runs, results, key_args=selection)
        phases.start("fair baseline", "ref. [4] with its own constants tuned, the d_0 sweep")
        fair_section = fair_baseline_markdown(results, repeats, None if fair is None else fair.result())
        phases.start("NMPC baseline", f"the paper's law against a per-module NMPC, {NMPC_DURATION_S:g} s runs")
        nmpc_section = nmpc.result() if nmpc is not None else _left_out(NMPC_CASES)
        phases.start("links", "admittance on against off")
        linked = results_cache.call("links", links_comparison, results, key_args=selection)
        links_section = links_markdown(results, linked)
        phases.start("experiments", "Sec. 4.3 repeated")
        experiments_section = (experiments_markdown(experiment_rows(repeats)) if experiments
                               else _left_out(EXPERIMENTS))
        phases.start("verification", "vrs verify on the paper's gains")
        verification = results_cache.call("verification", verification_results, results, gains, key_args=selection)
        phases.start("robustness campaigns", f"{len(ROBUSTNESS_CAMPAIGNS)} campaign(s) of fig10")
        robustness_section = (section_robustness([f.result() for f in campaigns]) if campaigns is not None
                              else _left_out(["fig10"]))
        phases.start("narrow passage")
        if set(PASSAGE_SCENARIOS) <= selected:
            passage_section, passage_figures = results_cache.call("passage", passage_with_figures, results,
                                                                  key_args=selection)
            for file_name, data in passage_figures.items():
                atomic_write_bytes(out / "figures" / file_name, data)
        else:
            passage_section = _left_out(PASSAGE_SCENARIOS)
        phases.start("rate-aware law")
        rate_aware_section = rate_aware.result() if rate_aware is not None else _left_out(sorted(rate_aware_cases))
        phases.start("robust torque layer")
        robust_section = robust.result() if robust is not None else _left_out(sorted(robust_cases))
        phases.start("generated C in the loop", f"{', '.join(SIL_CASES)} with the C module controllers")
        sil_section = sil.result() if sil is not None else _left_out(SIL_CASES)
        phases.start("tuned gains", "re-simulating the tuned gain files")
        tuning_section = (tuning.result() if tuning is not None else
                          "Not computed: this reproduce runs a subset of the scenarios (the tuned gain files run "
                          "on scenarios of their own).")
        sections = {
            "The ref. [4] baseline judged fairly: its own constants tuned, a d_0 sweep over seeds (issue 27)":
                fair_section,
            "A modern baseline: per-module NMPC from the same model (issue 27)": nmpc_section,
            "Physically linked modules: admittance on against off (eqs (9)-(10))": links_section,
            "Sec. 4.3 as it was run: the experiments repeated, with sensor errors": experiments_section,
            "Robustness: the paper's gains under a fleet's spread (`vrs campaign`)": robustness_section,
            "Through a narrow passage: the formation changes shape, the links hold (issue 21)": passage_section,
            "What the simulation leaves out": section_left_out(),
            "Stability verification (`vrs verify`)": verification_markdown(verification),
            "The generated C in the closed loop (`--controller c`, issue 24)": sil_section,
            "Deployable at 10 Hz: the rate-aware law (`gains/paper-rate-aware.toml`)": rate_aware_section,
            "Robust to the ground: the robust torque layer (`gains/paper-robust.toml`)": robust_section,
            "Tuned gains (`vrs tune`)": tuning_section,
        }
    except BaseException:
        # Ctrl-C or a failure: stop at once instead of drawing the queued figures first
        executor.stop()
        raise
    executor.shutdown()
    phases.start("write report", f"{out / 'REPORT.md'} and metrics.csv")
    write_metrics_csv(results, out)
    report = write_report(results, out, wall_s=time.perf_counter() - t0, sections=sections, repeats=repeats,
                          findings=findings, provenance=results_cache.summary())
    phases.close()
    return report


def _left_out(cases) -> str:
    """The text of a section this reproduction leaves out."""
    return f"Not computed: this reproduce leaves out a scenario of {', '.join(cases)}."


def passage_with_figures(results) -> tuple[str, dict[str, bytes]]:
    """The narrow-passage section's Markdown and its figure as {file name: PNG bytes}."""
    with tempfile.TemporaryDirectory(prefix="vrs_figures_") as scratch:
        markdown = section_passage(results, scratch)
        return markdown, {f.name: f.read_bytes() for f in FsPath(scratch).iterdir() if f.is_file()}
