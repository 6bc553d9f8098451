"""Your own formation: four modules in a diamond, on the paper's figure eight (Fig. 10's case).

A formation is a TOML file of slots: each module's distance ``l`` (m) from the VRS centre and
its polar angle ``theta`` (rad) in the VRS frame (eq (1)). Angles may be written as
expressions of ``pi``. ``[[link]]`` tables join modules physically. Run ``python examples/own_formation.py [OUT_DIR]``.
"""

import sys
from pathlib import Path

from vrs_symbolic import animate_run, load_formation, simulate, write_outputs

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("example-output") / "own_formation"
out.mkdir(parents=True, exist_ok=True)

# 1. The formation: a diamond, 1.5 m from the centre, front / left / rear / right.
formation_file = out / "diamond4.toml"
formation_file.write_text('''\
name = "diamond4"
description = "Diamond of 4 modules, 1.5 m from the VRS centre"

[[slot]]
name = "front"
l = 1.5
theta = 0

[[slot]]
name = "left"
l = 1.5
theta = "pi/2"

[[slot]]
name = "rear"
l = 1.5
theta = "pi"

[[slot]]
name = "right"
l = 1.5
theta = "-pi/2"

# The modules are joined in a ring: a connector between neighbours (rest length: the slots'
# distance), a free revolute joint at each end. Stiffness and damping as parallel2's.
[[link]]
a = "front"
b = "left"
stiffness_n_per_m = 20000.0
damping_ns_per_m = 800.0

[[link]]
a = "left"
b = "rear"
stiffness_n_per_m = 20000.0
damping_ns_per_m = 800.0

[[link]]
a = "rear"
b = "right"
stiffness_n_per_m = 20000.0
damping_ns_per_m = 800.0

[[link]]
a = "right"
b = "front"
stiffness_n_per_m = 20000.0
damping_ns_per_m = 800.0
''')
diamond = load_formation(formation_file)
print(f"{diamond.name}: {diamond.n_modules} modules {diamond.names}, {len(diamond.links)} links")

# 2. The Fig. 10 scenario (figure eight at 1 m/s, speed noise, paper gains, 10 Hz) with it.
#    A formation of one's own starts with every module in its slot.
result = simulate("fig10", formation=diamond)
metrics = write_outputs(result, out / "run")  # metrics.json, trajectory.csv, path.csv, figures
print(f"mean module error after 5 s: {metrics['mean_pos_err_after_5s_m']:.3f} m, "
      f"max {metrics['max_pos_err_after_5s_m']:.3f} m, diverged: {metrics['diverged']}")
for module in metrics["per_module"]:
    print(f"  {module['name']:6s} mean error after 5 s {module['mean_pos_err_after_5s_m']:.3f} m")
print(f"link force: rms {metrics['link_force_rms_n']:.0f} N, max {metrics['link_force_max_n']:.0f} N; "
      f"largest stretch {1000 * metrics['link_stretch_max_m']:.2f} mm")

# 3. See it move: an animated GIF of the run folder (vrs animate RUN_DIR does the same), the
#    links coloured by their force.
gif = animate_run(out / "run", max_frames=80)
print(f"animation: {gif} ({gif.stat().st_size / 1e6:.2f} MB)")
