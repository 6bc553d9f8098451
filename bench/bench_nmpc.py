"""The per-module tracking NMPC (issue 27 item 3): its solve time per control period, and the sweep that chose it.

    python bench/bench_nmpc.py [--scenario fig10] [--duration S] [--repeat R]
    python bench/bench_nmpc.py --sweep [--duration S]
    python bench/bench_nmpc.py --report [--instructions]

Timing (default): the scenario is run with ``law="nmpc"`` (compiled loop), then every module's
controller step of every period is called again, alone, on the very inputs it had in the run
(measured state, reference sample, warm-start state from the run's controller log), with the
compiled NMPC step, and the same for the paper's module step on the paper law's own run. The
replay is checked against the run (the torques it gives are the logged ones). Printed: per
module and per formation (the sum over the modules of one period), median and p99 in ms, and
the NMPC / paper-law ratio of the medians (both timed in this process). Target (issue 27): one
formation period of fig10 (9 modules, 10 Hz) below 100 ms.

``--sweep``: fig10 with the NMPC over a small grid of horizons N and position weights w_pos
(the other weights as in the gain file), on the VM (one build per N), printing the mean
module error after 5 s, the max link force and the time per period: the measurement behind
the ``[nmpc]`` numbers of ``gains/paper.toml``.

``--report``: the REPORT section of :mod:`vrs_symbolic.report.nmpc` (fig9, fig10, exp1, exp2, both laws,
replayed times, M4F footprints; ``--instructions`` adds the qemu-arm instruction count), printed
as Markdown with the time it took.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.report.nmpc import NMPC_CASES, nmpc_markdown, nmpc_results, replay_step_times
from vrs_symbolic.sim import plan_loop, simulate, with_law


def summary(label, times):
    per_module, per_formation = times.ravel() * 1e3, times.sum(axis=1) * 1e3
    print(f"  {label:<9} per module median {np.median(per_module):.3f} ms, p99 {np.percentile(per_module, 99):.3f} ms, "
          f"max {per_module.max():.3f} ms; per formation ({times.shape[1]} modules) median "
          f"{np.median(per_formation):.3f} ms, p99 {np.percentile(per_formation, 99):.3f} ms, max {per_formation.max():.3f} ms")
    return np.median(per_module), np.median(per_formation)


def timing(scenario: str, duration: float | None, repeat: int) -> None:
    runs = {}
    for law in ("vrs_asmc", "nmpc"):
        t0 = time.perf_counter()
        r = simulate(scenario, law=law, duration_s=duration)
        wall = time.perf_counter() - t0
        m = compute_metrics(r)
        runs[law] = r
        print(f"{scenario} --law {law}: mean_pos_err_after_5s_m {m['mean_pos_err_after_5s_m']:.4f}, max after 5 s "
              f"{m['max_pos_err_after_5s_m']:.4f}, link_force_max_n {m['link_force_max_n']}, run wall {wall:.2f} s "
              f"({1e3 * wall / r.modules.k_end:.2f} ms per period, loop and plant included)")
    print(f"controller step replayed on the run's inputs (compiled, best of {repeat}):")
    med = {}
    for law, r in runs.items():
        times, mismatch = replay_step_times(r, repeat)
        med[law] = summary(law, times)
        print(f"            replay torque mismatch against the run: {mismatch:.2e} N m")
    print(f"  ratio nmpc / vrs_asmc: per module {med['nmpc'][0] / med['vrs_asmc'][0]:.0f}x, "
          f"per formation {med['nmpc'][1] / med['vrs_asmc'][1]:.0f}x")


def sweep(duration: float | None) -> None:
    sc, gs, _, _ = plan_loop("fig10").inputs
    sc = with_law(sc, "nmpc")
    print("fig10, NMPC sweep (VM): N, w_pos -> mean err after 5 s, max err after 5 s, link force max, ms per period")
    for horizon in (5, 10, 20):
        for w_pos in (5.0, 20.0, 80.0):
            g = dataclasses.replace(gs, nmpc=gs.nmpc.replace(w_pos=w_pos),
                                    nmpc_options=dataclasses.replace(gs.nmpc_options, horizon=horizon))
            t0 = time.perf_counter()
            r = simulate(sc, gains=g, duration_s=duration, backend="vm")
            wall = time.perf_counter() - t0
            m = compute_metrics(r)
            print(f"  N={horizon:<3} w_pos={w_pos:<5g} {m['mean_pos_err_after_5s_m']:.4f} m  {m['max_pos_err_after_5s_m']:.4f} m  "
                  f"{m['link_force_max_n']:.1f} N  {1e3 * wall / r.modules.k_end:.1f} ms" + ("  DIVERGED" if m["diverged"] else ""),
                  flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig10")
    ap.add_argument("--duration", type=float, default=None, help="simulated time (default: the scenario's)")
    ap.add_argument("--repeat", type=int, default=3, help="calls per replayed step, the fastest kept")
    ap.add_argument("--sweep", action="store_true", help="the horizon / weight sweep on fig10")
    ap.add_argument("--report", action="store_true", help="print the REPORT section (vrs_symbolic.report.nmpc)")
    ap.add_argument("--instructions", action="store_true", help="with --report: count instructions under qemu-arm")
    ap.add_argument("--cases", default=None, help="with --report: comma-separated scenarios (default: NMPC_CASES)")
    ap.add_argument("--save", metavar="FILE.pkl", help="with --report: keep the computed results (pickle)")
    ap.add_argument("--load", metavar="FILE.pkl", help="with --report: format saved results instead of computing them")
    args = ap.parse_args()
    if args.report:
        import pickle

        if args.load:
            with open(args.load, "rb") as fh:
                computed = pickle.load(fh)
        else:
            cases = tuple(args.cases.split(",")) if args.cases else NMPC_CASES
            computed = nmpc_results(cases, repeat=args.repeat, instructions=args.instructions, duration_s=args.duration)
        if args.save:
            with open(args.save, "wb") as fh:
                pickle.dump(computed, fh)
        print(nmpc_markdown(computed))
    elif args.sweep:
        sweep(args.duration)
    else:
        timing(args.scenario, args.duration, args.repeat)


if __name__ == "__main__":
    main()
