"""Your own path: a race-track centre line in the racetrack-database CSV format, one lap.

The file has a comment header ``# x_m,y_m,w_tr_right_m,w_tr_left_m`` and four columns; only x
and y (m) are used. With a path of your own, the run lasts until the VRS has driven one lap
of a closed path (or reached the end of an open one); ``duration_s`` overrides that.
Run ``python examples/own_path.py [OUT_DIR]``.
"""

import math
import sys
from pathlib import Path

import numpy as np

from vrs_symbolic import Path as VrsPath
from vrs_symbolic import simulate, write_outputs

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("example-output") / "own_path"
out.mkdir(parents=True, exist_ok=True)

# 1. A track: a rounded rectangle 120 m x 50 m (straights and two hairpins), 2 m between points.
#    Replace this block by a file of the racetrack database, e.g. tracks/Monza.csv.
track = out / "oval.csv"
s = np.linspace(0.0, 2.0 * math.pi, 180, endpoint=False)
x = 60.0 * np.sign(np.cos(s)) * np.abs(np.cos(s)) ** 0.4
y = 25.0 * np.sign(np.sin(s)) * np.abs(np.sin(s)) ** 0.4
rows = "\n".join(f"{xi:.4f},{yi:.4f},5.0,5.0" for xi, yi in zip(x, y, strict=True))
track.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + rows + "\n")

path = VrsPath.from_csv(track, closed=True)  # vrs simulate SCENARIO --path oval.csv --closed
print(f"{path.name}: {path.length:.1f} m, closed: {path.closed}")

# 2. The VRS alone (Fig. 6's controller at 5 m/s): one lap.
vrs_only = write_outputs(simulate("fig6", path=path), out / "vrs", plots=False)
print(f"VRS only: one lap in {vrs_only['duration_s']:.1f} s (reached the end: {vrs_only['vrs_reached_end']}), "
      f"mean cross-track {vrs_only['vrs_mean_cross_track_after_5s_m']:.3f} m")

# 3. The cross of nine (Fig. 10's case, 1 m/s) on the same track, one lap.
result = simulate("fig10", path=path)
cross = write_outputs(result, out / "cross9")
print(f"cross9: {cross['duration_s']:.1f} s, reached the end: {cross['vrs_reached_end']}, "
      f"mean module error after 5 s {cross['mean_pos_err_after_5s_m']:.3f} m, diverged: {cross['diverged']}")

# 4. A fixed duration instead: half a minute.
short = simulate("fig10", path=path, duration_s=30.0)
print(f"30 s only: {short.t[-1]:.1f} s simulated")
