"""The report's tables of measured results: the metrics of every run, and the paper's claims
(and the toolkit's own targets) next to what was measured, with their spread over seeds."""

from __future__ import annotations

import math

from vrs_symbolic.report.common import _fmt, has_random_inputs
from vrs_symbolic.scenarios import load_scenario

__all__ = ["TABLE_KEYS", "CLAIM_REPEATS", "metrics_table", "claims_table", "repeat_rows", "plant_rate_note"]

TABLE_KEYS = (
    ("mean_pos_err_after_5s_m", "mean pos err >5 s (m)"),
    ("max_pos_err_after_5s_m", "max pos err >5 s (m)"),
    ("mean_speed_err_mps", "mean speed err (m/s)"),
    ("vrs_mean_cross_track_after_5s_m", "VRS mean XTE >5 s (m)"),
    ("vrs_max_cross_track_after_5s_m", "VRS max XTE >5 s (m)"),
    ("steering_total_variation_rad", "steering TV (rad)"),
    ("torque_saturation_fraction", "torque sat."),
    ("link_force_rms_n", "link force RMS (N)"),
    ("diverged", "diverged"),
    ("duration_s", "t end (s)"),
    ("wall_time_s", "wall (s)"),
)

CLAIM_REPEATS = 10  # seeds per scenario with random inputs, for the claims' intervals


def metrics_table(results) -> str:
    head = "| scenario | paper | " + " | ".join(label for _, label in TABLE_KEYS) + " |"
    sep = "|" + "---|" * (2 + len(TABLE_KEYS))
    rows = [head, sep]
    for name, (result, m) in results.items():
        rows.append(f"| `{name}` | {result.scenario.paper} | " + " | ".join(_fmt(m[k]) for k, _ in TABLE_KEYS) + " |")
    return "\n".join(rows)


def plant_rate_note(results) -> str:
    """One sentence: the plant integration of the runs above, the rates below the 1 kHz reference mode
    named with the tolerance each scenario declares (``plant_tolerance_m``)."""
    coarse = {}
    for name, (result, _) in results.items():
        sc = result.scenario
        if sc.is_formation and sc.plant_rate_hz < 1000.0:
            coarse.setdefault((sc.plant_rate_hz, sc.plant_tolerance_m), []).append(f"`{name}`")
    text = ("Plant: RK4 at each scenario's `plant_rate_hz`, 1 kHz (the reference mode) unless named here")
    if not coarse:
        return text + "; every run here is in the reference mode."
    parts = [f"{', '.join(names)} at {rate:g} Hz (within {tol:g} m of the reference mode)"
             for (rate, tol), names in sorted(coarse.items())]
    return (text + ": " + "; ".join(parts) + ", the lowest rates `bench/bench_plant_rate.py` measured within the "
            "declared tolerance (every module position at every control instant and every metric in metres; "
            "`tests/test_plant_rate.py` checks each against a run at 1 kHz).")


def _reference_text(claim, ref) -> str:
    if claim.op == "between":
        return f"in [{_fmt(claim.band[0])}, {_fmt(claim.band[1])}]"
    if claim.op == "same_sign":
        return (f"sign of {_fmt(ref)}, magnitude in [{_fmt(abs(ref) / claim.factor)}, "
                f"{_fmt(abs(ref) * claim.factor)}]")
    return f"{claim.op} {_fmt(ref)}" if claim.factor == 1 else f"{claim.op} {claim.factor:g} x {_fmt(ref)}"


def claims_table(results, from_paper: bool = True, repeats: dict | None = None) -> str:
    """The claims of the paper (``from_paper``) or the toolkit's own targets, measured.

    ``repeats`` (scenario name -> :func:`repeat_rows`) adds each claim's spread over seeds: the
    mean of its metric with a Student-t 95 % interval, and the runs in which it holds with a
    Wilson 95 % interval (a claim against another scenario pairs run k with its run k). A
    scenario without random inputs is marked deterministic: every seed gives its one run.
    """
    repeated = repeats is not None
    head = "| scenario | claim | source | measured | reference | holds |"
    rows = [head + (f" over {CLAIM_REPEATS} seeds: mean [95 % CI] | holds in [95 % CI] |" if repeated else ""),
            "|---|---|---|---|---|---|" + ("---|---|" if repeated else "")]
    for name, (result, m) in results.items():
        for claim in result.scenario.claims:
            if claim.from_paper != from_paper:
                continue
            measured = m.get(claim.metric) if claim.metric else None
            if isinstance(measured, bool):  # "diverged <= 0": booleans compare as 0/1
                measured = float(measured)
            ref = None
            ref_text = "-"
            if claim.compare_to:
                other = results.get(claim.compare_to)
                if other is not None:
                    ref = other[1].get(claim.metric)
                    scale = "" if claim.factor == 1 else f"{claim.factor:g} x "
                    if claim.op == "between":
                        ref_text = (f"ratio to {scale}{_fmt(ref)} (`{claim.compare_to}`) in "
                                    f"[{_fmt(claim.band[0])}, {_fmt(claim.band[1])}]")
                    else:
                        ref_text = f"{claim.op} {scale}{_fmt(ref)} (`{claim.compare_to}`)"
                else:
                    ref_text = f"`{claim.compare_to}` not run"
            elif claim.value is not None or claim.op == "between":
                ref = claim.value
                ref_text = _reference_text(claim, ref)
            holds = claim.holds(measured, ref)
            verdict = {True: "yes", False: "**no**", None: "not measurable"}[holds]
            row = f"| `{name}` | {claim.text} | {claim.source} | {_fmt(measured)} | {ref_text} | {verdict} |"
            if repeated:
                row += " " + " | ".join(_claim_spread(claim, name, ref, results, repeats)) + " |"
            rows.append(row)
    return "\n".join(rows) if len(rows) > 2 else "_none in the scenarios run_"


def repeat_rows(name: str, repeats: int = CLAIM_REPEATS) -> list[dict] | None:
    """``trials.csv`` rows of ``repeats`` runs of scenario ``name`` that differ only in the seed
    (a campaign with nothing varied: trial k from (0, k)); None without random inputs."""
    from vrs_symbolic.campaign.trials import CampaignSpec, trial_rows

    if not has_random_inputs(load_scenario(name)):
        return None
    return trial_rows(CampaignSpec(name, repeats, vary="", seed=0), range(repeats))


def _claim_spread(claim, name, ref, results, repeats) -> tuple[str, str]:
    """The two interval cells of a claim: its metric over the seeds, and where it holds."""
    from vrs_symbolic.campaign.statistics import claim_holds_count, mean_interval

    own = repeats.get(name)
    other = repeats.get(claim.compare_to) if claim.compare_to else None
    if own is None and other is None:
        return "deterministic", "deterministic"
    if claim.metric is None or (claim.compare_to and claim.compare_to not in results):
        return "-", "-"
    n = len(own if own is not None else other)

    def series(rows, single):  # a scenario's metric per run; a deterministic one is its run n times
        if rows is None:
            return [single] * n
        if claim.metric not in rows[0]:
            return None
        return [float(r[claim.metric]) for r in rows]

    values = series(own, results[name][1].get(claim.metric))
    refs = series(other, ref) if claim.compare_to else [ref] * n
    if values is None or refs is None:
        return "not repeated", "not repeated"
    values = [float(v) if v is not None else math.nan for v in values]
    finite = [v for v in values if math.isfinite(v)]
    if len(finite) < 2:
        spread = f"no value in {n - len(finite)} of {n} runs"
    else:
        mean, (lo, hi) = mean_interval(finite)
        spread = f"{_fmt(mean)} [{_fmt(lo)}, {_fmt(hi)}]" + (f" ({len(finite)} of {n} runs)" if len(finite) < n else "")
    k, n, (lo, hi) = claim_holds_count(claim, values, refs)
    return spread, f"{k} of {n} [{lo:.2f}, {hi:.2f}]"
