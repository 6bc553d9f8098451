"""How far a coarser plant moves each shipped scenario from the 1 kHz reference mode (issue 23 item 1).

    python bench/bench_plant_rate.py [SCENARIO ...] [--divisors 2,4,5,10] [--tolerance 1e-6] [--repeat N]

For every shipped scenario with a formation (or those named): :func:`vrs_symbolic.campaign.plant_rate.
choose_plant_rate`, i.e. the run at the reference plant rate (1000 Hz, every shipped scenario's
``plant_rate_hz``) and at that rate divided by each of ``--divisors``. Prints per rate the largest
module position deviation over the run, the largest deviation of a metric in metres (which one),
the wall-time ratio to the reference (medians of ``--repeat``, same process, warm compile cache),
and the lowest rate of the ladder within ``--tolerance``. "inf" marks a run of another length than
the reference's (one of them diverged at another instant).
"""

from __future__ import annotations

import argparse
import statistics
import time

from vrs_symbolic.catalog import shipped
from vrs_symbolic.scenarios import load_scenario
from vrs_symbolic.sim import simulate
from vrs_symbolic.campaign.plant_rate import choose_plant_rate


def median_time(name: str, rate: float, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(name, plant_rate_hz=rate)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenarios", nargs="*")
    ap.add_argument("--divisors", default="2,4,5,10")
    ap.add_argument("--tolerance", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    divisors = tuple(int(d) for d in args.divisors.split(","))
    for name in args.scenarios or shipped("scenario"):
        if not load_scenario(name).is_formation:
            print(f"{name}: no formation (the plant rate is not used)")
            continue
        choice = choose_plant_rate(name, tolerance_m=args.tolerance, divisors=divisors)
        t_ref = median_time(name, choice.reference_hz, args.repeat)
        for d in choice.deviations:
            t = median_time(name, d.rate_hz, args.repeat)
            print(f"{name:24s} {d.rate_hz:6g} Hz: time ratio {t / t_ref:5.2f}; module position {d.position_m:9.3g} m; "
                  f"worst metric in m {d.metric_m:9.3g} ({d.metric})", flush=True)
        print(f"{name:24s} lowest rate within {args.tolerance:g} m: {choice.rate_hz:g} Hz", flush=True)


if __name__ == "__main__":
    main()
