"""REPORT.md section: Sec. 4.3 as it was run, the experiments repeated over seeds with sensor errors."""

from __future__ import annotations

import numpy as np

from vrs_symbolic.report.tables import CLAIM_REPEATS, repeat_rows
from vrs_symbolic.scenarios import load_scenario

__all__ = ["EXPERIMENTS", "experiment_rows", "experiments_markdown", "section_experiment_repeats"]


#: The experiments' cases the section repeats over seeds (raw sensor readings, then filtered).
EXPERIMENTS = ("exp1-sensors", "exp1-sensors-kf", "exp2-sensors", "exp2-sensors-kf")


def experiment_rows(repeats: dict | None = None) -> dict[str, list[dict]]:
    """``{case: trials.csv rows}`` of each of :data:`EXPERIMENTS`: taken from ``repeats`` (scenario
    name -> :func:`~vrs_symbolic.report.tables.repeat_rows`) where given, else run here."""
    repeats = repeats or {}
    return {name: repeats.get(name) or repeat_rows(name) for name in EXPERIMENTS}


def section_experiment_repeats(repeats: dict | None = None) -> str:
    """REPORT.md section: exp1 and exp2 as campaigns of :data:`CLAIM_REPEATS` runs (Sec. 4.3 as it was run).

    Only the seed of the random draws changes from run to run (sensor errors, the ground of exp2):
    :func:`repeat_rows`, trial k from (0, k). Means carry a Student-t 95 % interval, each claim
    the fraction of runs where it holds with a Wilson 95 % interval. ``repeats``: the rows
    already run (scenario name -> rows), else they are run here (:func:`experiment_rows`).
    """
    return experiments_markdown(experiment_rows(repeats))


def experiments_markdown(rows_of: dict[str, list[dict]]) -> str:
    """The section's Markdown from :func:`experiment_rows`."""
    from vrs_symbolic.campaign.statistics import claim_holds_count, mean_interval

    names = EXPERIMENTS
    n = CLAIM_REPEATS
    lines = [f"The experiments ran each case five times on UWB positions with an IMU; here each is a campaign of "
             f"{n} runs (`vrs campaign NAME --trials {n} --vary ''`: only the seed of the sensor errors and "
             "of the ground changes), on `exp1-sensors` and `exp2-sensors`: exp1 and exp2 with the `[sensors]` model "
             "of those files (UWB sigma, outliers, IMU, latency). The `-kf` cases are the same runs with a "
             "constant-velocity Kalman filter per module (`[sensors] estimator = \"kalman\"`: UWB position and "
             "IMU-aided velocity, a chi-square gate against the outliers), whose position estimate the controller "
             "reads. Means with Student-t 95 % intervals; each claim holds in the fraction of runs "
             "shown, with a Wilson 95 % interval.", "",
             "The *sensed* columns are the error the robots themselves can measure: the position the controllers "
             "read (the UWB reading, or the filter's estimate, one period late) against the desired one "
             "(`mean_pos_err_sensed_m` of metrics.json; the true error is the simulated position against it).", "",
             "| scenario | mean pos err (m) | mean pos err >5 s (m) | sensed pos err (m) | sensed pos err >5 s (m) | "
             "mean speed err (m/s) | claim | holds in | 95 % interval |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        sc = load_scenario(name)
        rows = rows_of[name]

        def mean_ci(key, rows=rows):
            m, (lo, hi) = mean_interval([float(r[key]) for r in rows])
            return f"{m:.4f} [{lo:.4f}, {hi:.4f}]"

        first = True
        for claim in sc.claims:
            if claim.metric is None or claim.compare_to is not None or claim.value is None:
                continue
            k, n_runs, (lo, hi) = claim_holds_count(claim, [float(r[claim.metric]) for r in rows])
            cells = ([f"`{name}`", mean_ci("mean_pos_err_m"), mean_ci("mean_pos_err_after_5s_m"),
                      mean_ci("mean_pos_err_sensed_m"), mean_ci("mean_pos_err_sensed_after_5s_m"),
                      mean_ci("mean_speed_err_mps")] if first else ["", "", "", "", "", ""])
            lines.append("| " + " | ".join(cells + [claim.text, f"{k} of {n_runs}", f"[{lo:.2f}, {hi:.2f}]"]) + " |")
            first = False
    lines.append("")
    for raw in ("exp1-sensors", "exp2-sensors"):  # the filter against the raw readings, run k against run k
        key = "mean_pos_err_after_5s_m"
        diff = [float(a[key]) - float(b[key]) for a, b in zip(rows_of[f"{raw}-kf"], rows_of[raw])]
        m, (lo, hi) = mean_interval(diff)
        better = sum(d < 0 for d in diff)
        lines.append(f"- `{raw}-kf` against `{raw}`, paired by seed: the mean error after 5 s changes by {m:+.4f} m "
                     f"[{lo:+.4f}, {hi:+.4f}]; lower in {better} of {len(diff)} runs.")
    sensed = {name: float(np.mean([float(r["mean_pos_err_sensed_m"]) for r in rows_of[name]])) for name in names}
    true = {name: float(np.mean([float(r["mean_pos_err_m"]) for r in rows_of[name]])) for name in names}
    lines.append("- The paper's 0.022 m (exp1) and 0.053 m (exp2) are below the accuracy of UWB ranging (about 0.1 m), "
                 "so they are most likely the robots' own estimate of their error, not a ground truth. The "
                 "like-for-like figure here is the sensed error: "
                 + "; ".join(f"`{n}` {sensed[n]:.4f} m (true {true[n]:.4f} m)" for n in names) + ". "
                 + _sensed_verdict(sensed, true, {n: 0.022 if n.startswith("exp1") else 0.053 for n in names}))
    return "\n".join(lines)


def _sensed_verdict(sensed: dict, true: dict, paper: dict) -> str:
    """One sentence on the sensed error against the true one and the paper's figure, per case."""
    below_true = [f"`{n}`" for n in sensed if sensed[n] < true[n]]
    above_paper = all(sensed[n] > paper[n] for n in sensed)
    out = (f"The sensed error is above the true one in {len(sensed) - len(below_true)} of {len(sensed)} cases (the "
           "reading errors add to it)" + (f"; below it in {', '.join(below_true)}, where the controllers track "
                                          "their filtered estimate" if below_true else ""))
    return out + (". Even the like-for-like figure stays above the paper's in every case: the gap is not only "
                  "a matter of what is measured." if above_paper else
                  ". The like-for-like figure reaches the paper's in some cases.")
