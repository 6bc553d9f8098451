"""Verifier timings (targets: 10^6-sample continuous check < 3 s, whole `vrs verify` < 30 s).

    python bench/bench_verify.py [--repeat N]

For each evaluator backend of :class:`vrs_symbolic.verify.ColumnEvaluator` ("compiled": the
function mapped over blocks of columns, compiled C through pre-bound buffers; "numpy": the
CasADi instruction list replayed with numpy ufuncs) it prints, in a fresh process each:

* the 10^6-sample continuous-time W1dot check, next to its peer, CasADi's own ``Function.map``
  on the same samples;
* ``verify_summary`` on the paper's gains at 10 Hz (what each of the seven verifications of
  ``vrs reproduce`` runs: many calls on a few columns);
* a whole default verification (paper gains, 10 Hz), split by stage.

Times are medians of ``--repeat`` runs after one warm-up (compiled blocks are cached).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

_CHILD = r"""
import json, statistics, sys, time
import casadi as ca
import numpy as np
from vrs_symbolic.verify import evaluator
evaluator.ColumnEvaluator.__init__.__defaults__ = (32768, sys.argv[1])  # this process's backend
from vrs_symbolic import derive, verify
from vrs_symbolic.params import ModuleGains, load_gains
from vrs_symbolic.tune.evaluate import verify_summary

repeat = int(sys.argv[2])
def median(fn):
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter(); fn(); times.append(time.perf_counter() - t)
    return statistics.median(times)

g, region, n = ModuleGains(), verify.OperatingRegion(), 10**6
out = {"continuous_1e6_s": median(lambda: verify.continuous_check(g, region, n_samples=n))}
x = region.sample(np.random.default_rng(0), n)
f = derive.w1_dot_function()
args = (ca.DM(x[:3]), ca.DM(x[3:5]), ca.DM(np.repeat(g.kinematic[:, None], n, axis=1)))
out["peer_map_1e6_s"] = median(lambda: f.map(n)(*args))
paper = load_gains("paper")
out["verify_summary_s"] = median(lambda: verify_summary(paper, 10.0, 5.0))
r = verify.verify(None)
t = time.perf_counter(); r = verify.verify(None); out["whole_verify_s"] = time.perf_counter() - t
out["violations"] = len(r.violations)
out["stages_s"] = r.timings_s
print(json.dumps(out))
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    results = {}
    for backend in ("compiled", "numpy"):
        proc = subprocess.run([sys.executable, "-c", _CHILD, backend, str(args.repeat)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"bench_verify: the {backend} run failed:\n{proc.stderr[-2000:]}")
        results[backend] = json.loads(proc.stdout.strip().splitlines()[-1])
    c, p = results["compiled"], results["numpy"]
    print(f"{'':34s} {'compiled':>9s} {'numpy':>9s} {'numpy/compiled':>15s}")
    for key, label in (("continuous_1e6_s", "continuous check, 10^6 samples"),
                       ("verify_summary_s", "verify_summary (report's call)"),
                       ("whole_verify_s", "whole verify (paper, 10 Hz)")):
        print(f"{label:34s} {c[key]:8.3f}s {p[key]:8.3f}s {p[key] / c[key]:14.2f}x")
    print(f"{'peer: casadi Function.map, 10^6':34s} {c['peer_map_1e6_s']:8.3f}s "
          f"(peer / compiled continuous check: {c['peer_map_1e6_s'] / c['continuous_1e6_s']:.1f}x)")
    print(f"targets: continuous < 3 s, whole verify < 30 s; violations found: {c['violations']} (compiled), "
          f"{p['violations']} (numpy)")
    print("stages of the whole verify, compiled:")
    for stage, seconds in c["stages_s"].items():
        print(f"  {stage:28s} : {seconds:6.2f} s")


if __name__ == "__main__":
    main()
