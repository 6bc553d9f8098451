"""Run every scenario, write figures, metrics and ``reports/REPORT.md`` (``vrs reproduce``).

Every number in REPORT.md comes from this run (simulations with the exact laws, the verifier,
the tuned gain files present in ``gains/``); the prose around them is conditional on what was
measured, so the report cannot claim what the run did not show.
"""

from __future__ import annotations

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
from vrs_symbolic.report.experiments import EXPERIMENTS, experiment_rows, experiments_markdown
from vrs_symbolic.report.fair_baseline import FAIR_SCENARIO, fair_baseline_markdown, fair_baseline_runs
from vrs_symbolic.report.nmpc import NMPC_CASES, section_nmpc
from vrs_symbolic.report.findings import findings_runs, section_left_out
from vrs_symbolic.report.links import links_comparison, links_markdown
from vrs_symbolic.report.passage import section_passage
from vrs_symbolic.report.rate_aware import section_rate_aware
from vrs_symbolic.report.robust_layer import section_robust_layer
from vrs_symbolic.report.robustness import ROBUSTNESS_CAMPAIGNS, campaign_summary, section_robustness
from vrs_symbolic.report.sil import SIL_CASES, section_sil
from vrs_symbolic.report.tables import repeat_rows
from vrs_symbolic.report.tuning import section_tuning
from vrs_symbolic.report.verification import verification_markdown, verification_results
from vrs_symbolic.report.writer import write_metrics_csv, write_report
from vrs_symbolic.scenarios import known_scenarios, load_scenario
from vrs_symbolic.sim import simulate

__all__ = ["DEFAULT_REPORT_DIR", "REPRODUCE_PHASES", "run_scenarios", "rendered_figures", "default_workers", "selected_scenarios",
           "reproduce"]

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


def run_scenarios(names, out_dir: FsPath, *, plots: bool = True, log=print, executor=None, phases=None) -> dict:
    """Simulate each scenario; write its metrics and figures; return {name: (result, metrics)}.

    One line per scenario goes to ``log``; on an interactive terminal a progress bar runs below.
    With an ``executor`` (``concurrent.futures``-style) the figures are drawn there while the
    next scenario runs; this returns after every figure is written. ``phases``: a
    :class:`~vrs_symbolic.progress.Phases` told when the scenarios and the figures start.
    """
    from vrs_symbolic.plots import plot_result
    from vrs_symbolic.progress import ProgressBar
    from vrs_symbolic.sim import prebuild_loop_functions

    names = list(names)
    # the module loops the scenarios need are independent builds: compile them side by side first
    prebuild_loop_functions(names)
    results, figures = {}, []
    if phases is not None:
        phases.start("scenarios", f"{len(names)} simulation(s)")
    with ProgressBar(len(names), "vrs reproduce", log=log, unit="scenario") as bar:
        for name in names:
            t0 = time.perf_counter()
            result = simulate(name)
            metrics = compute_metrics(result)
            (out_dir / "metrics").mkdir(parents=True, exist_ok=True)
            atomic_write_text(out_dir / "metrics" / f"{name}.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n")
            if plots:
                if executor is None:
                    plot_result(result, out_dir / "figures")
                else:
                    figures.append(executor.submit(rendered_figures, result))
            results[name] = (result, metrics)
            bar.write(f"  {name:22s} {time.perf_counter() - t0:6.2f} s  diverged={metrics['diverged']}")
            bar.update(postfix=name)
    if phases is not None and figures:
        phases.start("figures", f"waiting for the figures of {len(figures)} run(s)")
    for done in figures:  # only this process writes into out_dir: a stopped worker leaves nothing there
        for file_name, data in done.result().items():  # a figure that failed raises here
            atomic_write_bytes(out_dir / "figures" / file_name, data)
    return results


def rendered_figures(result) -> dict[str, bytes]:
    """The figures of one run as {file name: PNG bytes}, as :func:`vrs_symbolic.plots.plot_result`
    would write them (drawn in a scratch folder)."""
    from vrs_symbolic.plots import plot_result

    with tempfile.TemporaryDirectory(prefix="vrs_figures_") as scratch:
        return {FsPath(f).name: FsPath(f).read_bytes() for f in plot_result(result, scratch)}


def _executor(workers: int):
    """This process (1) or spawned workers that leave Ctrl-C to it (the campaign's executors)."""
    from vrs_symbolic.campaign.executors import open_executor

    return open_executor(workers)


def _stop(executor) -> None:
    """Cancel what is queued and end the workers now (they write no files: nothing is lost)."""
    processes = list((getattr(executor, "_processes", None) or {}).values())  # no public API before 3.14
    executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join()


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
              plots: bool = True, log=print, workers: int | None = None) -> FsPath:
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
    names = selected_scenarios(scenarios)
    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gains = load_gains("paper")
    phases = Phases(REPRODUCE_PHASES, "vrs reproduce")
    executor = _executor(workers)
    try:
        tuning = executor.submit(section_tuning, None)  # re-simulates on its own: needs none of the runs
        rate_aware = executor.submit(section_rate_aware)  # likewise
        robust = executor.submit(section_robust_layer)  # likewise
        # the generated C in the closed loop (issue 24): fig10 and exp2, one row per precision
        sil = executor.submit(section_sil) if set(SIL_CASES) <= set(names) else None
        # the seeds of every scenario with random inputs (the claims' intervals), and the experiments'
        wanted = [n for n in dict.fromkeys([*names, *EXPERIMENTS]) if has_random_inputs(load_scenario(n))]
        pending = {n: executor.submit(repeat_rows, n) for n in wanted}
        # the ref. [4] baseline at the other d_0 of the sweep, over the claims' seeds (issue 27)
        fair = executor.submit(fair_baseline_runs) if {"fig10", "fig11", FAIR_SCENARIO} <= set(names) else None
        # the per-module NMPC against the paper's law (issue 27), on a worker while the rest runs
        nmpc = (executor.submit(section_nmpc, duration_s=NMPC_DURATION_S, instructions=True)
                if set(NMPC_CASES) <= set(names)
                else None)
        campaigns = [executor.submit(campaign_summary, "fig10", vary, n, links)
                     for _, vary, n, links in ROBUSTNESS_CAMPAIGNS]
        results = run_scenarios(names, out, plots=plots, log=log, executor=executor, phases=phases)
        phases.start("seed repeats", f"{len(pending)} scenario(s) with random inputs, over their seeds")
        repeats = {n: f.result() for n, f in pending.items()}
        # the sections' own runs, then their Markdown from them
        phases.start("findings")
        findings = findings_runs(results)
        phases.start("fair baseline", "ref. [4] with its own constants tuned, the d_0 sweep")
        fair_section = fair_baseline_markdown(results, repeats, None if fair is None else fair.result())
        phases.start("NMPC baseline", f"the paper's law against a per-module NMPC, {NMPC_DURATION_S:g} s runs")
        nmpc_section = (nmpc.result() if nmpc is not None else
                        f"Not computed: this reproduce leaves out a scenario of {', '.join(NMPC_CASES)}.")
        phases.start("links", "admittance on against off")
        linked = links_comparison(results)
        links_section = links_markdown(results, linked)
        phases.start("experiments", "Sec. 4.3 repeated")
        experiment_runs = experiment_rows(repeats)
        experiments_section = experiments_markdown(experiment_runs)
        phases.start("verification", "vrs verify on the paper's gains")
        verification = verification_results(results, gains)
        phases.start("robustness campaigns", f"{len(campaigns)} campaign(s) of fig10")
        robustness_section = section_robustness([f.result() for f in campaigns])
        phases.start("narrow passage")
        passage_section = section_passage(results, out / "figures")
        phases.start("rate-aware law")
        rate_aware_section = rate_aware.result()
        phases.start("robust torque layer")
        robust_section = robust.result()
        phases.start("generated C in the loop", f"{', '.join(SIL_CASES)} with the C module controllers")
        sil_section = (sil.result() if sil is not None else
                       f"Not computed: this reproduce leaves out a scenario of {', '.join(SIL_CASES)}.")
        phases.start("tuned gains", "re-simulating the tuned gain files")
        tuning_section = tuning.result()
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
        _stop(executor)
        raise
    executor.shutdown(wait=True)
    phases.start("write report", f"{out / 'REPORT.md'} and metrics.csv")
    write_metrics_csv(results, out)
    report = write_report(results, out, wall_s=time.perf_counter() - t0, sections=sections, repeats=repeats,
                          findings=findings)
    phases.close()
    return report
