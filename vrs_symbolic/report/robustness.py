"""REPORT.md section: the paper's gains under a fleet's spread (``vrs campaign``, issue 14)."""

from __future__ import annotations

import numpy as np

from vrs_symbolic.formation import load_formation
from vrs_symbolic.report.common import _fmt
from vrs_symbolic.scenarios import load_scenario

__all__ = ["ROBUSTNESS_CAMPAIGNS", "campaign_summary", "section_robustness"]


#: The robustness campaigns of REPORT (issue 14's fig10 variations, then each half alone, the
#: offsets without links, and the offsets as drawn, the connectors stretched at the start): label,
#: variations, trials, links (None: the scenario's). Small, for the
#: report's time; ``vrs campaign`` runs the 1000-trial one.
ROBUSTNESS_CAMPAIGNS = (
    ("plant and start offsets (issue 14's set)", "mass=0.3,inertia=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2", 40,
     None),
    ("plant only", "mass=0.3,inertia=0.3,resistance=0.4", 20, None),
    ("start offsets only", "offset_m=0.3,offset_rad=0.2", 20, None),
    ("start offsets only, links off", "offset_m=0.3,offset_rad=0.2", 20, False),
    ("start offsets only, stretched starts", "offset_m=0.3,offset_rad=0.2,stretched_starts", 20, None),
)


def campaign_summary(scenario: str, vary: str, trials: int, links: bool | None = None, seed: int = 0) -> dict:
    """``summary.json`` of a campaign run in memory (:func:`vrs_symbolic.campaign.runner.summarize`
    of the same trials ``vrs campaign`` would write)."""
    from vrs_symbolic.campaign.runner import expected_columns, summarize
    from vrs_symbolic.campaign.trials import CampaignSpec, trial_rows

    spec = CampaignSpec(scenario, trials, vary=vary, seed=seed, links=links)
    rows = trial_rows(spec, range(trials))
    header = expected_columns(spec)
    data = np.array([[float(r[c]) for c in header] for r in rows], float)
    return summarize(spec, header, data, scenario, load_scenario(scenario).claims)


def section_robustness(summaries=None, scenario: str = "fig10") -> str:
    """REPORT.md section: the paper's gains under the spread of a real fleet, as campaigns with intervals.

    ``summaries``: the :func:`campaign_summary` of each of :data:`ROBUSTNESS_CAMPAIGNS`, in order
    (run here when not given).
    """
    if summaries is None:
        summaries = [campaign_summary(scenario, vary, n, links) for _, vary, n, links in ROBUSTNESS_CAMPAIGNS]
    sc = load_scenario(scenario)
    linked = "with its physical links" if sc.links_enabled else "without links"
    threshold = summaries[0]["threshold_m"]
    lines = [f"Issue 14's target: with the paper's gains, at least 99 % of `{scenario}` runs ({linked}) stay bounded "
             f"(max module error after 5 s below {threshold:g} m, not diverged, no link broken) under mass and inertia "
             "+-30 %, ground resistance +-40 % and start offsets +-0.3 m, +-0.2 rad per module, each drawn uniformly "
             "per trial; linked, the perturbed starts are moved to the nearest poses with every connector at rest "
             "length (unless `stretched_starts` is asked for). "
             "Fractions with Wilson 95 % intervals, quantiles with percentile-bootstrap intervals; a driver is the "
             "Spearman rank correlation of a drawn parameter with the max error after 5 s. The campaigns are small "
             f"for the report's time: `vrs campaign {scenario} --trials 1000 --out DIR` runs the first at full size.",
             "",
             "| variations | trials | bounded | 95 % interval | diverged | p50 mean err >5 s (m) | p90 (m) | strongest driver |",
             "|---|---|---|---|---|---|---|---|"]
    for (label, *_), summary in zip(ROBUSTNESS_CAMPAIGNS, summaries):
        b = summary["bounded_fraction"]
        q = summary["mean_pos_err_after_5s_m"]
        drivers = {c: d["spearman_rho_with_max_err"] for c, d in summary["failure_drivers"].items()
                   if d["spearman_rho_with_max_err"] is not None}
        top = max(drivers, key=lambda c: abs(drivers[c])) if drivers else None
        driver = f"`{top}` (rho = {drivers[top]:+.2f})" if top else "-"
        lines.append(f"| {label} | {summary['completed']} | {summary['bounded']} ({b['value']:.2f}) | "
                     f"[{b['ci95'][0]:.2f}, {b['ci95'][1]:.2f}] | {summary['diverged']} | {_fmt(q['p50']['value'])} | "
                     f"{_fmt(q['p90']['value'])} | {driver} |")
    full, plant, offsets, unlinked, stretched = summaries
    lo, hi = full["bounded_fraction"]["ci95"]
    verdict = "holds" if lo >= 0.99 else ("does not hold" if hi < 0.99 else "is not settled by these trials")
    fraction = lambda summary: f"{summary['bounded_fraction']['value']:.2f}"
    peak = lambda summary: _fmt(summary.get("metric_means", {}).get("link_force_max_n", {}).get("mean"))
    plant_driver = plant["failure_drivers"].get("resistance_scale", {})
    lines += ["", f"The 99 % target **{verdict}** for the paper's gains (interval [{lo:.2f}, {hi:.2f}]). Where the "
              f"bounded fraction is lost: with the plant varied alone {fraction(plant)} of the runs stay bounded, and "
              f"the failures are the runs on a heavier ground (resistance factor {_fmt(plant_driver.get('mean_not_bounded'))} "
              f"on average in the runs not bounded, {_fmt(plant_driver.get('mean_bounded'))} in the others); with the "
              f"start offsets alone {fraction(offsets)} linked (the connectors at rest length at the start), "
              f"{fraction(stretched)} with the starts as drawn (the connectors stretched, as the campaigns before issue "
              f"20 started: peak link force {peak(stretched)} N on average, against {peak(offsets)} N at rest length), "
              f"against {fraction(unlinked)} with the links off (p90 of the mean error "
              f"after 5 s, linked: {_fmt(offsets['mean_pos_err_after_5s_m']['p90']['value'])} m). "
              + (f"`{sc.formation}` declares no `force_limit_n` (a breakaway), so no link can break in these runs."
                 if not any(k.force_limit_n is not None for k in load_formation(sc.formation).links) else
                 f"{full.get('trials_with_broken_link')} trials of the first campaign broke a link (not bounded).")]
    return "\n".join(lines)
