"""REPORT.md section: the tuned gains (``vrs tune``) and what any gains can reach (``vrs landscape``)."""

from __future__ import annotations

import warnings

from vrs_symbolic.sim import GainsOverriddenWarning

__all__ = ["section_tuning"]


def section_tuning(results) -> str:
    from vrs_symbolic import tune
    from vrs_symbolic.tune.evaluate import error_breakdown_markdown
    from vrs_symbolic.tune.landscape import evidence_section

    with warnings.catch_warnings():
        # the tuned sets run each case with its scenario's overrides, as the tuner did: by design
        warnings.simplefilter("ignore", GainsOverriddenWarning)
        text = tune.report_section(results)
        breakdown = error_breakdown_markdown("fig9")
    if breakdown:
        # the numbers are in the table (computed by this run); no fixed prose repeats them
        text += ("\n\n### Where the fig9 error comes from\n\n" + breakdown + "\nPer tuned set: when the largest "
                 "error after 5 s occurs, how much of the error the window after it holds, the error outside it, how "
                 "far the integral z of eq (22) winds up and how often the torques saturate.")
    evidence = evidence_section()
    if evidence:
        text += ("\n\n### What the tuned gains can reach at all (`vrs landscape`)\n\n"
                 "Exact simulations over a grid of gains, refined locally, with and without the stability constraint of "
                 "`vrs tune`; computed by the command named under each table (minutes, so not rerun by `vrs reproduce`)."
                 "\n\n" + evidence)
    return text
