"""Will my formation stay together under the spread of a real fleet?

A campaign runs the same scenario many times, each trial with its own draw of the plant (mass,
inertia, ground resistance) and of each module's start pose, and says in how many trials the
formation stays bounded, with a confidence interval. Run
``python examples/robust_for_my_fleet.py [OUT_DIR]``; ``vrs campaign fig10 --trials 40
--duration 12 --seed 1 --out OUT_DIR`` does the same from the shell.
"""

import sys
from pathlib import Path

from vrs_symbolic.campaign.replay import replay_trial
from vrs_symbolic.campaign.runner import run_campaign
from vrs_symbolic.campaign.trials import CampaignSpec

out = Path(sys.argv[1] if len(sys.argv) > 1 else "campaign-fig10")

# 1. The spread: mass, inertia +-30 %, resistance +-40 % (relative), start offsets +-0.3 m and
#    +-0.2 rad per module (absolute). 40 short trials of fig10 (its nine modules linked).
spec = CampaignSpec("fig10", 40, vary="mass=0.3,inertia=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2",
                    seed=1, duration_s=12.0)
# force: a second run of this script replaces the first one's results (only the files that campaign wrote)
summary = run_campaign(spec, out, workers=1, plots=True, progress=False, force=True).summary

# 2. How often it stays bounded (max module error after 5 s below 0.5 m, not diverged), with the
#    Wilson 95 % interval: 40 trials do not tell 90 % from 99 %; --trials 1000 does.
b = summary["bounded_fraction"]
print(f"bounded: {summary['bounded']} of {summary['completed']} = {b['value']:.2f} "
      f"(95 % interval [{b['ci95'][0]:.2f}, {b['ci95'][1]:.2f}])")
p90 = summary["mean_pos_err_after_5s_m"]["p90"]
print(f"mean error after 5 s, 90th percentile: {p90['value']:.3f} m "
      f"(95 % interval [{p90['ci95'][0]:.3f}, {p90['ci95'][1]:.3f}])")

# 3. What drives the failures: the rank correlation of each drawn parameter with the max error.
for name, d in sorted(summary["failure_drivers"].items(), key=lambda kv: -abs(kv[1]["spearman_rho_with_max_err"])):
    print(f"  driver {name}: rho = {d['spearman_rho_with_max_err']:+.2f}")

# 4. The worst trial, replayed alone: the same numbers as its row of trials.csv.
worst = summary["worst_trial"]["trial"]
replay = replay_trial(out, worst)
print(f"worst trial {worst}: max error after 5 s {replay.metrics['max_pos_err_after_5s_m']:.3f} m, "
      f"replay identical: {not replay.mismatches}")
print(f"figures: {', '.join(sorted(p.name for p in (out / 'figures').iterdir()))}")
