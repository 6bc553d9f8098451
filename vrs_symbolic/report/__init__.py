"""``vrs reproduce``: run every scenario, write figures, metrics and ``reports/REPORT.md``.

Every number in REPORT.md comes from the run (simulations with the exact laws, the verifier,
the tuned gain files present in ``gains/``); the prose around them is conditional on what was
measured, so the report cannot claim what the run did not show.

One module per job:

- ``vrs_symbolic.report.run``: the runs (``reproduce``, ``run_scenarios``, the workers);
- ``vrs_symbolic.report.writer``: ``REPORT.md`` and ``metrics.csv``, written atomically;
- ``vrs_symbolic.report.tables``: the metrics table, the claims tables and their spread over seeds;
- the sections, each computing what it shows apart from the Markdown that words it
  (``*_results`` / ``*_comparison`` / ``*_runs`` then ``*_markdown``):
  ``vrs_symbolic.report.findings``, ``vrs_symbolic.report.links``,
  ``vrs_symbolic.report.experiments``, ``vrs_symbolic.report.robustness``,
  ``vrs_symbolic.report.fair_baseline``,
  ``vrs_symbolic.report.passage``, ``vrs_symbolic.report.verification``,
  ``vrs_symbolic.report.rate_aware``, ``vrs_symbolic.report.robust_layer``,
  ``vrs_symbolic.report.tuning``, ``vrs_symbolic.report.nmpc`` (the NMPC baseline, 30 s runs in
  ``vrs reproduce``; ``python bench/bench_nmpc.py --report`` for the full lengths);
- ``vrs_symbolic.report.common``: the number format and which scenarios have random inputs.
"""

from __future__ import annotations

from vrs_symbolic.report.common import has_random_inputs
from vrs_symbolic.report.experiments import EXPERIMENTS, experiment_rows, experiments_markdown, section_experiment_repeats
from vrs_symbolic.report.fair_baseline import FAIR_SCENARIO, SWEEP_D0, fair_baseline_markdown, fair_baseline_runs
from vrs_symbolic.report.findings import findings_runs, formation_findings, section_left_out, vrs_findings
from vrs_symbolic.report.links import links_comparison, links_markdown, section_links
from vrs_symbolic.report.passage import section_passage
from vrs_symbolic.report.rate_aware import (RATE_AWARE_CASES, rate_aware_markdown, rate_aware_results,
                                            section_rate_aware)
from vrs_symbolic.report.robust_layer import section_robust_layer
from vrs_symbolic.report.robustness import ROBUSTNESS_CAMPAIGNS, campaign_summary, section_robustness
from vrs_symbolic.report.run import (DEFAULT_REPORT_DIR, default_workers, rendered_figures, reproduce, run_scenarios,
                                     selected_scenarios)
from vrs_symbolic.report.tables import CLAIM_REPEATS, TABLE_KEYS, claims_table, metrics_table, repeat_rows
from vrs_symbolic.report.tuning import section_tuning
from vrs_symbolic.report.verification import (report_section, section_verification, verification_markdown,
                                              verification_results)
from vrs_symbolic.report.writer import READINGS, write_metrics_csv, write_report

__all__ = [
    "DEFAULT_REPORT_DIR", "reproduce", "run_scenarios", "rendered_figures", "default_workers", "selected_scenarios",
    "READINGS", "write_report", "write_metrics_csv",
    "TABLE_KEYS", "CLAIM_REPEATS", "metrics_table", "claims_table", "repeat_rows", "has_random_inputs",
    "vrs_findings", "findings_runs", "formation_findings", "section_left_out",
    "links_comparison", "links_markdown", "section_links",
    "EXPERIMENTS", "experiment_rows", "experiments_markdown", "section_experiment_repeats",
    "ROBUSTNESS_CAMPAIGNS", "campaign_summary", "section_robustness",
    "section_passage",
    "verification_results", "verification_markdown", "report_section", "section_verification",
    "RATE_AWARE_CASES", "rate_aware_results", "rate_aware_markdown", "section_rate_aware",
    "section_robust_layer", "section_tuning",
    "SWEEP_D0", "FAIR_SCENARIO", "fair_baseline_runs", "fair_baseline_markdown",
]
