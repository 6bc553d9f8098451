"""REPORT.md section: the paper's law against the robust torque layer (``[robust]``, issue 20).

Runs what it shows (no result of the report's own runs is needed): the experiments on both
grounds and fig10 over seeds, the rate-aware cases, two campaigns, and ``vrs verify
--uncertainty`` on both gain sets (:func:`robust_layer_results`); :func:`robust_layer_markdown`
words them.
"""

from __future__ import annotations

import json

import numpy as np

from vrs_symbolic.params import load_gains
from vrs_symbolic.report.common import _fmt, has_random_inputs
from vrs_symbolic.scenarios import load_scenario

__all__ = ["ROBUST_SEEDS", "ROBUST_CASES", "ROBUST_RATE_AWARE_CASES", "ROBUST_HELDOUT_CASES", "ROBUST_CAMPAIGNS",
           "UNCERTAINTY_SPEC",
           "robust_layer_results", "robust_layer_markdown", "section_robust_layer"]

#: Runs per case that differ only in the seed of the scenario's random inputs.
ROBUST_SEEDS = 10
#: (scenario, paper's figure of Sec. 4.3 or None): the paper's law against ``paper-robust``.
ROBUST_CASES = (("exp1", 0.022), ("exp2", 0.053), ("exp2-biased", 0.053), ("fig10", None))
#: Cases of the rate-aware sets (``paper-rate-aware`` against ``paper-robust-rate-aware``).
ROBUST_RATE_AWARE_CASES = ("fig9", "fig10-fast")
#: Held-out cases of ``vrs tune`` (paths and formations no gain set here was chosen on).
ROBUST_HELDOUT_CASES = ("fig10-lemniscate", "fig9-cross9")
#: (label, --vary, trials) of the campaigns on fig10 (linked), both gain sets.
ROBUST_CAMPAIGNS = (("plant and start offsets (issue 14's set)",
                     "mass=0.3,inertia=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2", 40),
                    ("plant only", "mass=0.3,inertia=0.3,resistance=0.4", 20))
#: The uncertainty set of ``vrs verify --uncertainty`` in the section.
UNCERTAINTY_SPEC = "mass=0.3,inertia=0.3,resistance=0.4"


def _seeded(scenario: str, gains: str, metric: str = "mean_pos_err_after_5s_m") -> np.ndarray:
    """The metric over :data:`ROBUST_SEEDS` runs (one run for a scenario without random inputs)."""
    from vrs_symbolic.campaign.trials import CampaignSpec, trial_rows

    n = ROBUST_SEEDS if has_random_inputs(load_scenario(scenario)) else 1
    rows = trial_rows(CampaignSpec(scenario, n, vary="", seed=0, gains=gains), range(n))
    return np.array([float(r[metric]) if r[metric] not in ("", None) else np.nan for r in rows])


def _heldout(label: str, gains: str) -> np.ndarray:
    """The mean error after 5 s of a held-out case over :data:`ROBUST_SEEDS` seeds (one run without noise)."""
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import simulate
    from vrs_symbolic.tune.evaluate import resolve_case

    sc, path, fm = resolve_case(label).load()
    seeds = range(ROBUST_SEEDS) if has_random_inputs(sc) else (None,)
    return np.array([compute_metrics(simulate(sc, gains=load_gains(gains), path=path, formation=fm, seed=k))
                     ["mean_pos_err_after_5s_m"] for k in seeds], float)


def _exact_plant_fig9(gains: str) -> float:
    """fig9's mean error after 5 s with the plant equal to the controller's model (no mismatch at all)."""
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import simulate

    exact = load_gains(gains).with_overrides({"plant": {"mass_scale": 1.0, "inertia_scale": 1.0, "friction_scale": 1.0}})
    return compute_metrics(simulate("fig9", gains=exact))["mean_pos_err_after_5s_m"]


def _ideal_tracking_fig9(gains: str) -> float:
    """fig9's mean error after 5 s of the kinematic layer alone (the modules' velocity = V_c at every instant)."""
    from vrs_symbolic.metrics import SETTLE_S
    from vrs_symbolic.sim import simulate
    from vrs_symbolic.sim.ideal import ideal_velocity_tracking_of

    run = simulate("fig9", gains=load_gains(gains))
    err = ideal_velocity_tracking_of(run)
    return float(np.mean(err[run.t >= SETTLE_S]))


def _cell(values: np.ndarray) -> str:
    from vrs_symbolic.campaign.statistics import mean_interval

    finite = values[np.isfinite(values)]
    if len(values) == 1:
        return f"{_fmt(values[0])} (deterministic)"
    if len(finite) < 2:
        return f"no value in {len(values) - len(finite)} of {len(values)} runs"
    mean, (lo, hi) = mean_interval(finite)
    return f"{_fmt(mean)} [{_fmt(lo)}, {_fmt(hi)}]" + ("" if len(finite) == len(values) else
                                                       f" ({len(finite)} of {len(values)} runs)")


def _campaign(vary: str, trials: int, gains: str) -> dict:
    from vrs_symbolic.campaign.runner import expected_columns, summarize
    from vrs_symbolic.campaign.trials import CampaignSpec, trial_rows

    spec = CampaignSpec("fig10", trials, vary=vary, seed=0, gains=gains)
    rows = trial_rows(spec, range(trials))
    header = expected_columns(spec)
    data = np.array([[float(r[c]) for c in header] for r in rows], float)
    return summarize(spec, header, data, "fig10", load_scenario("fig10").claims)


def robust_layer_results() -> dict:
    """What the section shows, computed (runs its cases; about a minute of CPU).

    ``{"robust": the paper-robust GainSet, "cases": {scenario: {gain set: values over seeds}}
    (:data:`ROBUST_CASES`), "rate_aware": likewise (:data:`ROBUST_RATE_AWARE_CASES`),
    "exact_plant": {gain set: fig9's error with no mismatch}, "ideal": fig9's error of the
    kinematic layer alone, "heldout": {case: {gain set: values}}, "campaigns": {label: {gain set:
    summary}}, "uncertainty": {gain set: UncertaintyResult}}``.
    """
    import warnings

    from vrs_symbolic.sim import GainsOverriddenWarning
    from vrs_symbolic.verify.uncertainty import uncertainty_check

    both, rate_aware = ("paper", "paper-robust"), ("paper-rate-aware", "paper-robust-rate-aware")
    with warnings.catch_warnings():  # the cases' own overrides apply to every gain set, by design
        warnings.simplefilter("ignore", GainsOverriddenWarning)
        return {
            "robust": load_gains("paper-robust"),
            "cases": {name: {g: _seeded(name, g) for g in both} for name, _ in ROBUST_CASES},
            "rate_aware": {name: {g: _seeded(name, g) for g in rate_aware} for name in ROBUST_RATE_AWARE_CASES},
            "exact_plant": {g: _exact_plant_fig9(g) for g in rate_aware},
            "ideal": _ideal_tracking_fig9("paper-robust-rate-aware"),
            "heldout": {label: {g: _heldout(label, g) for g in both} for label in ROBUST_HELDOUT_CASES},
            "campaigns": {label: {g: _campaign(vary, n, g) for g in both} for label, vary, n in ROBUST_CAMPAIGNS},
            "uncertainty": {g: uncertainty_check(load_gains(g), UNCERTAINTY_SPEC, rate_hz=10.0) for g in both},
        }


def section_robust_layer() -> str:
    """The section's Markdown (runs its cases; about a minute of CPU): :func:`robust_layer_markdown`
    of :func:`robust_layer_results`."""
    return robust_layer_markdown(robust_layer_results())


def robust_layer_markdown(computed: dict) -> str:
    """The section's Markdown from :func:`robust_layer_results`."""
    robust = computed["robust"]
    opts, r = robust.robust_options, robust.robust
    lines = ["`gains/paper-robust.toml` keeps every gain of `gains/paper.toml` and switches on the robust torque layer "
             "(`[robust]`, not in the paper): per-channel switching gains and boundary layers "
             f"(gamma_v = {r.gamma_v:g} m/s^2, gamma_w = {r.gamma_w:g} rad/s^2, eps = {r.eps_v:g}, {r.eps_w:g}), the online "
             f"estimate of the rolling and turning resistance projected onto [{r.resistance_min:g}, {r.resistance_max:g}] "
             f"({'on' if opts.estimate_resistance else 'off'}; at the velocity command V_c, not the measured V: "
             f"{'on' if opts.reference_regressor else 'off'}) and a disturbance observer of the acceleration the model "
             f"still misses ({'on' if opts.disturbance_observer else 'off'}, {r.observer_bandwidth_hz:g} Hz), all outside "
             "sat(s). Its constants come from the uncertainty set, the sampled condition and the declared speed-noise "
             "level, not from these scenarios' errors (the file's `[provenance]`). exp2 runs on the declared zero-mean ground (resistance factor 1 +- 0.25 about "
             "the plant's own), exp2-biased on the older draw that is never lighter than the model ([1, 1.5]).",
             "", f"Mean module position error after 5 s (m), mean over {ROBUST_SEEDS} seeds with a Student-t 95 % "
             "interval:", "",
             "| case | paper (Sec. 4.3) | paper's law | paper-robust |", "|---|---|---|---|"]
    for name, paper_value in ROBUST_CASES:
        cells = [_cell(computed["cases"][name][g]) for g in ("paper", "paper-robust")]
        lines.append(f"| `{name}` | {_fmt(paper_value) if paper_value else '-'} | {cells[0]} | {cells[1]} |")
    lines += ["", "The rate-aware sets (`paper-rate-aware` and `paper-robust-rate-aware`, the same robust layer):", "",
              "| case | paper-rate-aware | paper-robust-rate-aware |", "|---|---|---|"]
    for name in ROBUST_RATE_AWARE_CASES:
        cells = [_cell(computed["rate_aware"][name][g]) for g in ("paper-rate-aware", "paper-robust-rate-aware")]
        lines.append(f"| `{name}` | {cells[0]} | {cells[1]} |")
    fig9 = computed["exact_plant"]
    real = float(np.nanmean(computed["rate_aware"]["fig9"]["paper-robust-rate-aware"]))
    met = real <= 0.05
    lines += ["", (f"fig9 meets its 0.05 m target with `paper-robust-rate-aware` ({_fmt(real)} m). " if met else
                   f"fig9 misses its 0.05 m target with `paper-robust-rate-aware` ({_fmt(real)} m). ")
              + f"With the plant equal to the model (no mismatch left for any torque layer to absorb) fig9 gives "
              f"{_fmt(fig9['paper-rate-aware'])} m with `paper-rate-aware` and {_fmt(fig9['paper-robust-rate-aware'])} m "
              "with `paper-robust-rate-aware`: at 10 Hz and 5 m/s what limits it is the sampled loop (eq (21) with the "
              "paper's K at the outer modules' reference speeds of 11-13 m/s, and the torque layer's one-period lag), "
              "not the plant."]
    ideal = computed["ideal"]
    text = (f"With the modules' velocity equal to the V_c that eq (21) commands at every control instant (no dynamics "
            f"at all, exact sensing; `sim.ideal.ideal_velocity_tracking`, the same compiled `module_step`), fig9 gives "
            f"{_fmt(ideal)} m with the kinematic layer of `paper-robust-rate-aware` (the paper's K with the rate-aware "
            "options)")
    if ideal > 0.05 and met:
        text += (", above the target the real loop meets: the robust torque layer, which does not track V_c exactly "
                 "(it lags it by its dynamics and compensates the resistance at V_c), ends nearer the slots than exact "
                 "tracking of V_c would; we have not isolated why.")
    elif ideal > 0.05:
        text += ", above the 0.05 m target: with this kinematic layer a torque layer that tracks V_c cannot reach it."
    else:
        text += "."
    lines += ["", text]
    lines += ["", "Held-out cases (paths and formations no constant of the robust layer was chosen on), mean module "
              "position error after 5 s (m):", "", "| case | paper's law | paper-robust | robust - paper, paired by seed |",
              "|---|---|---|---|"]
    for label in ROBUST_HELDOUT_CASES:
        v = computed["heldout"][label]
        diff = v["paper-robust"] - v["paper"]
        paired = (f"{_fmt(float(np.mean(diff)))} m, robust worse in {int(np.sum(diff > 0))} of {len(diff)}"
                  if np.all(np.isfinite(diff)) else "-")
        lines.append(f"| `{label}` | {_cell(v['paper'])} | {_cell(v['paper-robust'])} | {paired} |")
    lines += ["", "Campaigns on `fig10` (linked, link-consistent starts; bounded: max module error after 5 s below "
              "0.5 m, not diverged, no link broken), Wilson 95 % intervals:", "",
              "| variations | trials | paper's law: bounded [95 %] | paper-robust: bounded [95 %] | p90 mean err >5 s (m), paper / robust |",
              "|---|---|---|---|---|"]
    for label, _vary, n in ROBUST_CAMPAIGNS:
        s = computed["campaigns"][label]
        b = {g: s[g]["bounded_fraction"] for g in s}
        lines.append(f"| {label} | {n} | {b['paper']['value']:.2f} [{b['paper']['ci95'][0]:.2f}, {b['paper']['ci95'][1]:.2f}] | "
                     f"{b['paper-robust']['value']:.2f} [{b['paper-robust']['ci95'][0]:.2f}, "
                     f"{b['paper-robust']['ci95'][1]:.2f}] | "
                     f"{_fmt(s['paper']['mean_pos_err_after_5s_m']['p90']['value'])} / "
                     f"{_fmt(s['paper-robust']['mean_pos_err_after_5s_m']['p90']['value'])} |")
    lines += ["", f"What the switching layer absorbs, `vrs verify --uncertainty {UNCERTAINTY_SPEC}` at 10 Hz (worst "
              "plant-minus-model acceleration per channel under the law's torques; the residual is what the resistance "
              "estimate leaves; covered: below gamma and within the sampled boundary-layer condition):", ""]
    for name in ("paper", "paper-robust"):
        res = computed["uncertainty"][name]
        chans = json.loads(res.to_json())["channels"]
        parts = [f"{ch} {_fmt(c['residual_mismatch'])} {c['units']} against gamma {_fmt(c['gamma'])} "
                 f"({'covered' if c['covered'] else 'not covered: ' + '; '.join(c['reasons'])})" for ch, c in chans.items()]
        verdict = "exit 0, covered" if res.ok else f"exit 1, runs out in {', '.join(res.runs_out)}"
        lines.append(f"- `{name}`: {verdict}" + (f"; {'; '.join(parts)}" if parts else ""))
    lines += ["- The certificate covers the switching layer with the resistance estimate; the disturbance observer is "
              "not in it (a lagging observer estimate could, in a transient, add to the mismatch it removes on "
              "average). The runs above have both on."]
    return "\n".join(lines)
