"""The compiler's optimisation level, chosen by measurement (issue 23 item 3).

    python bench/bench_cflags.py [--repeat N] [--levels -O1,-O2]

For each level, in a fresh interpreter with an empty compile cache (``VRS_CACHE_DIR``) and
``VRS_CC_OPT`` set to it: the build time of fig10's linked step (the largest Function a command
compiles, gcc on its 163 KB of C), then the warm ``simulate("fig10")`` (medians of ``--repeat``).
Prints both as ratios against the first level and checks that the runs agree bit for bit
(the flags carry no -ffast-math: the optimisation level must not change a number).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PROBE = """
import json, statistics, sys, time
import numpy as np
from vrs_symbolic.sim import law_options, plan_loop, simulate
from vrs_symbolic.sim.compiled import compile_function
from vrs_symbolic.sim.linked import LinkedModules
from vrs_symbolic.symbolic.loop import linked_formation_step_function
sc, gs, _, fm = plan_loop("fig10").inputs
links = LinkedModules.of_formation(fm)
f = linked_formation_step_function(fm.n_modules, links.pairs, law_options(sc, gs), sc.plant_substeps,
                                   zero_parameters=links.zero_parameters)
t0 = time.perf_counter(); compile_function(f); build = time.perf_counter() - t0
res = simulate("fig10")
runs = []
for _ in range(int(sys.argv[1])):
    t0 = time.perf_counter(); simulate("fig10"); runs.append(time.perf_counter() - t0)
print(json.dumps({"build": build, "run": statistics.median(runs), "Xhex": float(np.sum(res.modules.X)).hex()}))
"""


def probe(level: str, repeat: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="vrs_cflags_") as cache:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "VRS_CACHE_DIR": cache, "VRS_CC_OPT": level}
        out = subprocess.run([sys.executable, "-c", PROBE, str(repeat)], env=env, cwd=str(ROOT), check=True,
                             capture_output=True, text=True).stdout
        return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3, help="probes per level (each: one cold build, warm runs)")
    ap.add_argument("--levels", default="-O2,-O1")
    args = ap.parse_args(argv)
    levels = args.levels.split(",")
    found = {lv: [] for lv in levels}
    for _ in range(args.repeat):  # interleaved, so that the machine's load falls on every level alike
        for lv in levels:
            found[lv].append(probe(lv, 3))
    ref = levels[0]
    b0 = statistics.median(p["build"] for p in found[ref])
    r0 = statistics.median(p["run"] for p in found[ref])
    print(f"fig10 linked step, medians of {args.repeat} probes; ratios against {ref}")
    for lv in levels:
        b = statistics.median(p["build"] for p in found[lv])
        r = statistics.median(p["run"] for p in found[lv])
        same = {p["Xhex"] for p in found[lv]} == {p["Xhex"] for p in found[ref]}
        print(f"  {lv}: build {b:6.2f} s (ratio {b / b0:5.2f}), warm simulate('fig10') {r:6.3f} s (ratio {r / r0:5.2f}), "
              f"module states bit-identical to {ref}: {same}")


if __name__ == "__main__":
    main()
