"""The compiled VRS follower (issue 23 item 2) against the Python one, as ratios against the numpy yardstick.

    python bench/bench_follower.py [--repeat N]

Prints, each a median of ``--repeat`` after one warm-up, interleaved where two are compared:

* the numpy yardstick of bench/bench_speed.py (fig10-sized, 1 kHz plant), the reference of every ratio;
* ``simulate_vrs`` on fig10's path and start (64 s at 10 Hz) with ``search="python"`` (the numpy path
  code, one VRS step per call) and ``search="compiled"`` (one compiled call per 64 periods);
* ``simulate("fig10")`` warm, linked, with the VRS on the Python follower and on the compiled one;
* ``simulate("fig10")`` warm, linked and with ``links=False``, the modules stepped one call per
  period (``stretch_periods=1``) and one call per stretch of 64 (the default);
* where the time of the linked run goes: the share of the run inside the compiled calls (the linked
  step and the follower) and the rest (the Python around them, what stepping the formation in
  stretches of periods could at most save).

On the shared 2-core machine absolute times are noise; compare the ratios of one run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_speed import median_time, numpy_fig10  # noqa: E402


def interleaved(cases: dict, repeat: int) -> dict:
    """Medians of ``repeat`` rounds of every case, run one after the other in each round (after a warm-up)."""
    for f in cases.values():
        f()
    times = {k: [] for k in cases}
    for _ in range(repeat):
        for k, f in cases.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    if args.repeat < 1:
        raise ValueError(f"--repeat: expected a positive integer, got {args.repeat!r}")
    import vrs_symbolic.sim.compiled as compiled
    import vrs_symbolic.sim.drive as drive
    from vrs_symbolic.params import GainSet
    from vrs_symbolic.paths import Path as VrsPath
    from vrs_symbolic.sim import simulate
    from vrs_symbolic.sim.vrs import simulate_vrs

    r = args.repeat
    t_np = median_time(numpy_fig10, r, warm=False)
    print(f"numpy yardstick fig10: {t_np:.3f} s (median of {r}); ratio = time / numpy time")
    path = VrsPath.from_spec({"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1})
    gains = GainSet().pursuit

    def vrs(search):
        return lambda: simulate_vrs(path, gains, initial_pose=(2.0, 5.0, 0.0), dt=0.1, duration=64.0, search=search)

    t = interleaved({"python": vrs("python"), "compiled": vrs("compiled")}, r)
    print("simulate_vrs, fig10's path and start, 64 s at 10 Hz:")
    for k, v in t.items():
        print(f"  search={k:<9} {v:7.4f} s   ratio {v / t_np:7.4f}")
    print(f"  compiled / python {t['compiled'] / t['python']:.3f}")

    real = drive.simulate_vrs

    def fig10(search):
        def run():
            drive.simulate_vrs = lambda *a, **k: real(*a, **k, search=search)
            try:
                simulate("fig10")
            finally:
                drive.simulate_vrs = real
        return run

    t = interleaved({"python": fig10("python"), "compiled": fig10("compiled")}, r)
    print('simulate("fig10") warm, linked, the VRS on:')
    for k, v in t.items():
        print(f"  the {k:<9} follower {v:7.4f} s   ratio {v / t_np:7.4f}   [issue 23 target <= 0.025]")

    import vrs_symbolic.sim as sim
    import vrs_symbolic.sim.linked as linked

    real_linked, real_modules = linked.simulate_linked_trials, sim.simulate_modules

    def stepped(S, **run):
        def go():
            linked.simulate_linked_trials = lambda *a, **k: real_linked(*a, **{**k, "stretch_periods": S})
            sim.simulate_modules = lambda *a, **k: real_modules(*a, **{**k, "stretch_periods": S})
            try:
                simulate("fig10", **run)
            finally:
                linked.simulate_linked_trials, sim.simulate_modules = real_linked, real_modules
        return go

    for label, run in (("linked", {}), ("links=False", {"links": False})):
        t = interleaved({1: stepped(1, **run), 64: stepped(64, **run)}, r)
        print(f'simulate("fig10") warm, {label}, the modules stepped:')
        for S, v in t.items():
            print(f"  {S:3d} period(s) per call {v:7.4f} s   ratio {v / t_np:7.4f}")
        print(f"  64 / 1: {t[64] / t[1]:.3f}")

    inside = [0.0]
    call = compiled.FastFunction.__call__

    def timed(self, *a):
        t0 = time.perf_counter()
        try:
            return call(self, *a)
        finally:
            inside[0] += time.perf_counter() - t0

    shares = []
    compiled.FastFunction.__call__ = timed
    try:
        for _ in range(r):
            inside[0] = 0.0
            t0 = time.perf_counter()
            simulate("fig10")
            total = time.perf_counter() - t0
            shares.append((total, inside[0]))
    finally:
        compiled.FastFunction.__call__ = call
    total, inside_s = (statistics.median(x) for x in zip(*shares))
    print(f'where simulate("fig10") spends its time (medians of {r}): {total:.4f} s in all, {inside_s:.4f} s '
          f"({inside_s / total:.1%}) inside the compiled calls (buffers in and out included), "
          f"{total - inside_s:.4f} s ({(total - inside_s) / total:.1%}) around them")


if __name__ == "__main__":
    main()
