"""REPORT.md section: the paper's law against ``gains/paper-rate-aware.toml`` (issue 12)."""

from __future__ import annotations

import warnings

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import load_gains
from vrs_symbolic.report.common import _fmt
from vrs_symbolic.sim import GainsOverriddenWarning, simulate

__all__ = ["RATE_AWARE_CASES", "RATE_AWARE_SETS", "rate_aware_results", "rate_aware_markdown", "section_rate_aware"]


RATE_AWARE_CASES = ("fig9", "fig10", "fig9-cross9", "fig10-lemniscate")


#: The gain sets the section compares.
RATE_AWARE_SETS = ("paper", "paper-rate-aware")


def rate_aware_results() -> dict:
    """What the section shows, computed: ``{"metrics": {case: {gain set: metrics}}, "verify": {gain
    set: VerificationResult}}`` for :data:`RATE_AWARE_CASES` and :data:`RATE_AWARE_SETS`.

    Each case runs as its scenario says (linked where its formation has links); the verdicts
    are ``vrs verify --rate 10 --vr-max 13.3 --omega-max 1.4`` on both gain sets. Needs none of
    the report's runs.
    """
    from vrs_symbolic import verify
    from vrs_symbolic.tune.evaluate import resolve_case

    sets = {name: load_gains(name) for name in RATE_AWARE_SETS}
    metrics = {}
    with warnings.catch_warnings():  # the cases' own overrides apply to both sets, by design
        warnings.simplefilter("ignore", GainsOverriddenWarning)
        for label in RATE_AWARE_CASES:
            sc, path, fm = resolve_case(label).load()
            metrics[label] = {n: compute_metrics(simulate(sc, gains=g, path=path, formation=fm)) for n, g in sets.items()}
    region = verify.OperatingRegion(vr_max=13.3, omega_r_max=1.4)
    return {"metrics": metrics, "verify": {name: verify.verify(g, rate_hz=10.0, region=region) for name, g in sets.items()}}


def section_rate_aware() -> str:
    """REPORT.md section: the paper's law against ``gains/paper-rate-aware.toml`` (issue 12);
    :func:`rate_aware_markdown` of :func:`rate_aware_results`."""
    return rate_aware_markdown(rate_aware_results())


def rate_aware_markdown(computed: dict) -> str:
    """The section's Markdown from :func:`rate_aware_results`."""
    lines = ["`gains/paper-rate-aware.toml` keeps the paper's K_x, K_y, K_th and switches on the options of the "
             "rate-aware layer (speed-scheduled K_y, K_th derived from the verifier's one-period map, the |omega_c| "
             "limit, anti-windup of eq (22), the formation-aware speed cap of eq (6); `vrs verify --derive-schedule`). "
             "Mean module position error after 5 s (m), each case as its scenario runs it:", "",
             "| case | paper | paper-rate-aware | run time paper / rate-aware (s of motion) | diverged (paper, rate-aware) |",
             "|---|---|---|---|---|"]
    for label, m in computed["metrics"].items():
        p, r = m["paper"], m["paper-rate-aware"]
        lines.append(f"| {label} | {_fmt(p['mean_pos_err_after_5s_m'])} | {_fmt(r['mean_pos_err_after_5s_m'])} | "
                     f"{p['duration_s']:.1f} / {r['duration_s']:.1f} | {_fmt(p['diverged'])}, {_fmt(r['diverged'])} |")
    lines.append("")
    for name, res in computed["verify"].items():
        checks = sorted({v.check for v in res.violations})
        lines.append(f"- `vrs verify --gains {name} --rate 10 --vr-max 13.3 --omega-max 1.4`: "
                     + ("**certified** (exit 0)" if res.ok else f"**not certified** (exit 1: {', '.join(checks)})"))
    lines.append("- A longer run time with the rate-aware set is the cost of the speed cap: the formation slows where "
                 "an outer module's reference speed would leave the certified range.")
    lines.append("- The stability map over control rate and reference speed, both laws, with simulated fig9 runs: "
                 "`reports/evidence/stability_map.png`, from `vrs verify --gains paper-rate-aware --map --omega-max 1.4 "
                 "--out reports/evidence` (not rerun by `vrs reproduce`).")
    return "\n".join(lines)
