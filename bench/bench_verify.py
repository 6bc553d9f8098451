"""Verifier timings (targets: 10^6-sample continuous check < 3 s, whole `vrs verify` < 30 s).

    python bench/bench_verify.py

Prints the time of the 10^6-sample continuous-time W1dot check (numpy replay of the CasADi
instruction list, :class:`vrs_symbolic.verify.ColumnEvaluator`) next to its peer, CasADi's own
``Function.map`` on the same samples, and the time of a whole default verification
(paper gains, 10 Hz), split by stage.
"""

import time

import casadi as ca
import numpy as np

from vrs_symbolic import derive, verify
from vrs_symbolic.params import ModuleGains


def main():
    g = ModuleGains()
    region = verify.OperatingRegion()
    n = 10**6
    verify.continuous_check(g, region, n_samples=1000)  # build and cache the Function once
    t = time.perf_counter()
    c = verify.continuous_check(g, region, n_samples=n)
    t_ours = time.perf_counter() - t
    x = region.sample(np.random.default_rng(0), n)
    f = derive.w1_dot_function()
    t = time.perf_counter()
    f.map(n)(ca.DM(x[:3]), ca.DM(x[3:5]), ca.DM(np.repeat(g.kinematic[:, None], n, axis=1)))
    t_peer = time.perf_counter() - t
    print(f"continuous check, 10^6 samples : {t_ours:6.2f} s  (target < 3 s; max W1dot {c['max_w1dot']:.2e})")
    print(f"  peer: casadi Function.map     : {t_peer:6.2f} s  (ratio peer/ours {t_peer / t_ours:.1f}x)")
    t = time.perf_counter()
    r = verify.verify(None)
    t_all = time.perf_counter() - t
    print(f"whole verify (paper, 10 Hz)    : {t_all:6.2f} s  (target < 30 s; {len(r.violations)} violation(s))")
    for stage, seconds in r.timings_s.items():
        print(f"  {stage:28s} : {seconds:6.2f} s")


if __name__ == "__main__":
    main()
