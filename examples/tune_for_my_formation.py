"""Tune the kinematic gains for your own formation, under the sampled-loop stability constraint.

The objective is the mean squared module error of the closed loop, unrolled through the same
CasADi Functions the simulator uses; ipopt gets exact gradients. The constraint keeps the
sampled kinematic loop stable at the scenario's control rate and module reference speeds.
A short tuning here (few iterations, a 20 s horizon); ``vrs tune`` takes the same options.
Run ``python examples/tune_for_my_formation.py [OUT_DIR]``.
"""

import sys
from pathlib import Path

from vrs_symbolic import load_gains, simulate
from vrs_symbolic.tune import ObjectiveSpec, tune
from vrs_symbolic.tune.evaluate import EvaluationCase

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("example-output") / "tune_for_my_formation"
out.mkdir(parents=True, exist_ok=True)

# 1. My formation: three modules in a line abreast, 2 m apart.
formation_file = out / "line3.toml"
formation_file.write_text('''\
name = "line3"

[[slot]]
name = "middle"
l = 0.0
theta = 0

[[slot]]
name = "left"
l = 2.0
theta = "pi/2"

[[slot]]
name = "right"
l = 2.0
theta = "-pi/2"
''')

# 2. The case: Fig. 10's figure eight and noise, with my formation.
case = EvaluationCase("line3-fig10", "fig10", formation=str(formation_file))

# 3. Tune K_x, K_y, K_th (ipopt through the simulation), write the gain file with provenance.
result = tune([case], ("K_x", "K_y", "K_th"), spec=ObjectiveSpec(horizon_s=20.0), max_iter=8,
              out=out / "tuned-line3.toml", progress=False)
tuned = result.gains.module
print(f"tuned: K_x={tuned.K_x:.3f} K_y={tuned.K_y:.3f} K_th={tuned.K_th:.3f} "
      f"({result.optimization.iterations} iterations, {result.wall_time_s:.1f} s)")

# 4. Compare paper and tuned gains on the full 64 s run.
for label, gains in (("paper", load_gains("paper")), ("tuned", load_gains(out / "tuned-line3.toml"))):
    from vrs_symbolic import compute_metrics

    m = compute_metrics(simulate("fig10", formation=str(formation_file), gains=gains))
    print(f"{label}: mean module error after 5 s {m['mean_pos_err_after_5s_m']:.4f} m, diverged: {m['diverged']}")
