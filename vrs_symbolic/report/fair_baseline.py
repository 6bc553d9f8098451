"""REPORT.md's section on the ref. [4] baseline judged fairly (issue 27): the paper's "about
10 %" claim against the tuned reconstruction (``scenarios/fig11-fair.toml``), next to a sweep
of d_0, with intervals over seeds.

:func:`fair_baseline_runs` computes the runs the claims table does not already have (fig11
at the other d_0 of :data:`SWEEP_D0`, its other constants as shipped): one run at the
scenario's seed and the :data:`~vrs_symbolic.report.tables.CLAIM_REPEATS` seeds of the claims
table (trial k of a campaign with nothing varied, so run k pairs with fig10's run k).
:func:`fair_baseline_markdown` words them with the report's own runs of fig10, fig11 and
fig11-fair and their repeats (:func:`~vrs_symbolic.report.tables.repeat_rows`).
"""

from __future__ import annotations

import math

from vrs_symbolic.report.common import _fmt
from vrs_symbolic.report.tables import CLAIM_REPEATS

__all__ = ["SWEEP_D0", "FAIR_SCENARIO", "FAIR_HEADING_SCENARIO", "fair_baseline_runs", "fair_baseline_markdown"]

#: d_0 (m) of the sweep; fig11's other constants as shipped.
SWEEP_D0 = (0.05, 0.1, 0.2, 0.5, 1.0)
#: The tuned reconstruction the verdict rests on: d_0, n and T_f tuned, the paper's gains on both
#: channels as printed (``vrs tune --params bearing_blend_m,blend_exponent,derivative_filter_s``).
FAIR_SCENARIO = "fig11-fair"
#: Also tuned, shown beside it: the turn-rate channel's gains scaled by s_phi as well (the paper's
#: numbers then no longer hold on that channel: what per-channel gains reach within the bounds).
FAIR_HEADING_SCENARIO = "fig11-fair-heading"
_METRIC = "mean_pos_err_after_5s_m"


def _variant_runs(base: str, pid, repeats: int) -> dict:
    """One run of ``base`` with the baseline parameters ``pid`` at its seed, and ``repeats`` at the claims' seeds."""
    from vrs_symbolic.campaign.trials import (METRIC_COLUMNS, CampaignSpec, _cell, simulate_trials, trial_inputs,
                                              trial_metric)
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.scenarios import load_scenario
    from vrs_symbolic.sim import simulate

    spec = CampaignSpec(base, repeats, vary="", seed=0)
    inputs = [trial_inputs(spec, k) for k in range(repeats)]
    results = simulate_trials([(sc.replace(baseline_pid=pid), gs) for sc, gs, _ in inputs])
    rows = []
    for res in results:
        m = compute_metrics(res)
        rows.append({c: _cell(trial_metric(m, c)) for c in METRIC_COLUMNS})
    single = compute_metrics(simulate(load_scenario(base).replace(baseline_pid=pid)))
    return {"single": {c: _cell(trial_metric(single, c)) for c in METRIC_COLUMNS}, "seeds": rows}


def fair_baseline_runs(repeats: int = CLAIM_REPEATS, skip=(0.1,)) -> dict:
    """``{d_0: {"single": metrics, "seeds": [metrics per seed]}}`` for the d_0 of :data:`SWEEP_D0` not in
    ``skip`` (fig11's own d_0: the report runs it already), fig11's other constants kept."""
    from vrs_symbolic.scenarios import load_scenario

    pid = load_scenario("fig11").baseline_pid
    return {d0: _variant_runs("fig11", pid.replace(bearing_blend_m=d0), repeats)
            for d0 in SWEEP_D0 if not any(abs(d0 - s) < 1e-12 for s in skip)}


def _paired(claim, rows, ref_rows, single, ref_single):
    """The cells of one variant: single run (error, ratio, holds) and over the seeds (error, ratio, holds)."""
    from vrs_symbolic.campaign.statistics import claim_holds_count, mean_interval

    err = [r[_METRIC] if not r["diverged"] else math.nan for r in rows]
    ref = [r[_METRIC] for r in ref_rows]
    ratios = [b / a for a, b in zip(err, ref) if math.isfinite(a) and a > 0 and math.isfinite(b)]
    e1, r1 = single[_METRIC], (ref_single[_METRIC] / single[_METRIC] if single[_METRIC] else math.nan)
    holds1 = claim.holds(None if single["diverged"] else e1, ref_single[_METRIC])
    k, n, (lo, hi) = claim_holds_count(claim, err, ref)

    def spread(values):
        finite = [v for v in values if math.isfinite(v)]
        if len(finite) < 2:
            return "-"
        mean, (a, b) = mean_interval(finite)
        return f"{_fmt(mean)} [{_fmt(a)}, {_fmt(b)}]" + ("" if len(finite) == len(values) else f" ({len(finite)} runs)")

    force = [r["link_force_max_n"] for r in rows]
    return {"single_err": e1, "single_ratio": r1, "single_holds": holds1, "err": spread(err), "ratio": spread(ratios),
            "ratio_mean": (sum(ratios) / len(ratios)) if ratios else math.nan,
            "max_err": spread([r["max_pos_err_after_5s_m"] for r in rows]), "force": spread(force),
            "k": k, "n": n, "wilson": (lo, hi)}


def _at_bounds(scenario) -> str:
    """The tuned constants of ``scenario`` within 2 % of an end of their range (the search wanted more room)."""
    from vrs_symbolic.symbolic.baseline import BASELINE_CONSTANT_BOUNDS

    near = []
    for name in scenario.provenance.get("params", ()):
        lo, hi = BASELINE_CONSTANT_BOUNDS[name]
        v = getattr(scenario.baseline_pid, name)
        if abs(v - lo) <= 0.02 * (hi - lo) or abs(hi - v) <= 0.02 * (hi - lo):
            near.append(f"{name} = {v:g} in [{lo:g}, {hi:g}]")
    return ("; at the edge of its range: " + ", ".join(near)) if near else "; no constant at the edge of its range"


def _verdict(lo: float, hi: float) -> str:
    """The claim over the seeds from the Wilson interval of the fraction of seeds where it holds."""
    if lo > 0.5:
        return "**holds** over the seeds (the Wilson interval of the fraction lies above 1/2)"
    if hi < 0.5:
        return "does **not** hold over the seeds (the Wilson interval of the fraction lies below 1/2)"
    return "is **undecided** over the seeds (the Wilson interval of the fraction contains 1/2)"


def fair_baseline_markdown(results, repeats: dict | None, sweep: dict | None) -> str:
    """The section from the report's runs (fig10, fig11, fig11-fair), their repeats and :func:`fair_baseline_runs`."""
    need = ("fig10", "fig11", FAIR_SCENARIO)
    if any(n not in results for n in need) or not repeats or any(repeats.get(n) is None for n in need) or sweep is None:
        return f"_Needs the runs of {', '.join(need)} with their repeats over seeds: not all were run._"
    r11, _ = results["fig11"]
    claim = next((c for c in r11.scenario.claims if c.compare_to == "fig10" and c.metric == _METRIC), None)
    if claim is None:
        return "_fig11 has no claim on its ratio to fig10._"
    ref_rows, ref_single = repeats["fig10"], results["fig10"][1]
    fair_sc = results[FAIR_SCENARIO][0].scenario
    variants = []
    for d0 in SWEEP_D0:
        if abs(d0 - r11.scenario.bearing_blend_m) < 1e-12:
            variants.append((f"fig11 as shipped, d_0 = {d0:g} m", r11.scenario.baseline_pid, results["fig11"][1],
                             repeats["fig11"]))
        elif d0 in sweep:
            variants.append((f"d_0 = {d0:g} m", r11.scenario.baseline_pid.replace(bearing_blend_m=d0),
                             sweep[d0]["single"], sweep[d0]["seeds"]))
    variants.append((f"**`{FAIR_SCENARIO}`, tuned**", fair_sc.baseline_pid, results[FAIR_SCENARIO][1],
                     repeats[FAIR_SCENARIO]))
    heading = FAIR_HEADING_SCENARIO in results and repeats.get(FAIR_HEADING_SCENARIO) is not None
    if heading:
        variants.append((f"`{FAIR_HEADING_SCENARIO}`, tuned with s_phi", results[FAIR_HEADING_SCENARIO][0].scenario.baseline_pid,
                         results[FAIR_HEADING_SCENARIO][1], repeats[FAIR_HEADING_SCENARIO]))
    n = len(ref_rows)
    lines = [
        "The baseline of Fig. 11 is our reconstruction of ref. [4]; every constant it chose (d_0 of the bearing / "
        "heading blend, the blend exponent n, the derivative filter T_f, the heading-channel scale s_phi) is a runtime "
        "parameter of its Function. `scenarios/fig11-fair.toml` has them tuned by `vrs tune` (CMA-ES on the baseline's "
        "own mean position error after 5 s, within the documented bounds, on training seeds "
        f"{list(fair_sc.provenance.get('training_seeds', []))}, none of the seeds below); the paper's k_p, k_i, k_d "
        f"are kept. The claim: \"{claim.text}\", band [{_fmt(claim.band[0])}, {_fmt(claim.band[1])}] on baseline / "
        f"fig10, i.e. a ratio fig10 / baseline in [{1 / claim.band[1]:.2f}, {1 / claim.band[0]:.2f}].",
        "",
        f"Single run: the scenario's seed, against fig10's run. Over {n} seeds: the claims table's seeds, run k against "
        "fig10's run k; each figure's mean over the seeds with a Student-t 95 % interval, and the runs in which the "
        "claim holds with a Wilson 95 % interval.",
        "",
        "| baseline | d_0 (m) | n | T_f (s) | s_phi | single run: mean error >5 s (m) | ratio fig10 / baseline | holds | "
        f"over {n} seeds: mean error >5 s (m) | max error >5 s (m) | max link force (N) | ratio fig10 / baseline | "
        "holds in |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    cells = {}
    for label, pid, single, rows in variants:
        c = _paired(claim, rows, ref_rows, single, ref_single)
        cells[label] = c
        verdict = {True: "yes", False: "**no**", None: "-"}[c["single_holds"]]
        lines.append(f"| {label} | {pid.bearing_blend_m:g} | {pid.blend_exponent:g} | {pid.derivative_filter_s:g} | "
                     f"{pid.heading_gain_scale:g} | {_fmt(c['single_err'])} | {c['single_ratio']:.3f} | {verdict} | "
                     f"{c['err']} | {c['max_err']} | {c['force']} | {c['ratio']} | {c['k']} of {c['n']} "
                     f"[{c['wilson'][0]:.2f}, {c['wilson'][1]:.2f}] |")
    n_sweep = len(variants) - 1 - heading
    fair = cells[variants[n_sweep][0]]
    swept = [cells[label]["ratio_mean"] for label, *_ in variants[:n_sweep]]
    verdicts = {cells[label]["k"] > cells[label]["n"] / 2 for label, *_ in variants[:n_sweep]}
    lines += [
        "",
        f"**The verdict rests on the tuned reconstruction, `{FAIR_SCENARIO}`** (d_0 = {fair_sc.baseline_pid.bearing_blend_m:g} m, "
        f"n = {fair_sc.baseline_pid.blend_exponent:g}, T_f = {fair_sc.baseline_pid.derivative_filter_s:g} s, "
        f"s_phi = {fair_sc.baseline_pid.heading_gain_scale:g}): the ratio fig10 / baseline is {fair['ratio']} over "
        f"the seeds ({fair['single_ratio']:.3f} in the single run), and the paper's \"about 10 %\" "
        + _verdict(*fair["wilson"]) + f": it holds in {fair['k']} of {fair['n']} seeds "
        f"[{fair['wilson'][0]:.2f}, {fair['wilson'][1]:.2f}]. It keeps the paper's k_p, k_i, k_d on both channels, "
        "as printed; only the constants the paper does not give are tuned" + _at_bounds(fair_sc) + ".",
        "",
        "Over the d_0 sweep the mean ratio runs from "
        f"{min(swept):.3f} to {max(swept):.3f}: "
        + ("the claim's verdict over the seeds is the same at every d_0 tried."
           if len(verdicts) == 1 else
           "the claim's verdict depends on d_0, which is why it is judged against the tuned reconstruction, not the "
           "d_0 first chosen.")
        + " fig11 as shipped (d_0 = 0.1 m, chosen before any run) is kept as the paper's figure; its claim rows in "
        "the claims table are the reconstruction as first shipped, the `fig11-fair` rows the fair one.",
    ]
    if heading:
        c = cells[variants[-1][0]]
        pid = variants[-1][1]
        lines += ["", f"`{FAIR_HEADING_SCENARIO}` tunes s_phi too (s_phi = {pid.heading_gain_scale:g}: the turn-rate "
                  f"channel's PID is {pid.heading_gain_scale:g} x the paper's gains), so the paper's printed gains no "
                  f"longer hold on that channel; it shows what a reconstruction with per-channel gains reaches within the bounds: "
                  f"ratio {c['ratio']} over the seeds, the claim holds in {c['k']} of {c['n']} "
                  f"[{c['wilson'][0]:.2f}, {c['wilson'][1]:.2f}]" + _at_bounds(results[FAIR_HEADING_SCENARIO][0].scenario)
                  + "."]
    return "\n".join(lines)
