"""How far a coarser plant moves each shipped scenario from the 1 kHz reference mode (issue 23 item 1).

    python bench/bench_plant_rate.py [SCENARIO ...] [--divisors 2,4,5,10] [--tolerance 1e-6]

For every shipped scenario with a formation (or those named), the run at the reference plant
rate (the scenario's ``plant_rate_hz``: 1000 Hz in all of them) and at that rate divided by each
of ``--divisors`` (where it stays a whole multiple of the control rate). Prints per rate the
largest module position deviation over the run, the largest deviation of a metric in metres
(which one), of a metric in newtons, the time ratio to the reference, and the lowest rate whose
metres stay within ``--tolerance``. A run of another length than the reference (one diverged
at another instant) is reported as such.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from vrs_symbolic.catalog import shipped
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.scenarios import load_scenario
from vrs_symbolic.sim import simulate


def figures(metrics: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in metrics.items():
        if isinstance(value, dict):
            out.update(figures(value, f"{prefix}{key}."))
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    out.update(figures(item, f"{prefix}{key}[{i}]."))
        elif isinstance(value, float) and math.isfinite(value) and "wall_time" not in key:
            out[prefix + key] = value
    return out


def worst(m: dict, ref: dict, unit: str):
    devs = {k: abs(m[k] - ref[k]) for k in ref if k in m and k.endswith(unit)}
    return max(devs.items(), key=lambda kv: kv[1]) if devs else ("-", 0.0)


def timed(name, **kw):
    t0 = time.perf_counter()
    out = simulate(name, **kw)
    return out, time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenarios", nargs="*")
    ap.add_argument("--divisors", default="2,4,5,10")
    ap.add_argument("--tolerance", type=float, default=1e-6)
    args = ap.parse_args(argv)
    divisors = [int(d) for d in args.divisors.split(",")]
    for name in args.scenarios or shipped("scenario"):
        sc = load_scenario(name)
        if not sc.is_formation:
            print(f"{name}: no formation (the plant rate is not used)")
            continue
        n0 = sc.plant_substeps
        simulate(name)  # warm: the builds are cached
        ref, t_ref = timed(name)
        m_ref = figures(compute_metrics(ref))
        within, ok = sc.plant_rate_hz, True
        for n in sorted({max(1, n0 // d) for d in divisors}, reverse=True):
            rate = n * sc.control_rate_hz
            simulate(name, plant_rate_hz=rate)
            res, t = timed(name, plant_rate_hz=rate)
            m = figures(compute_metrics(res))
            K = min(len(res.modules.X), len(ref.modules.X))
            dpos = float(np.nanmax(np.abs(res.modules.X[:K, :, :2] - ref.modules.X[:K, :, :2])))
            km, dm = worst(m, m_ref, "_m")
            kn, dn = worst(m, m_ref, "_n")
            length = "" if len(res.modules.X) == len(ref.modules.X) else (
                f"; run length {len(res.modules.X)} vs {len(ref.modules.X)} periods")
            print(f"{name:24s} {rate:6g} Hz: time ratio {t / t_ref:5.2f}; module position {dpos:9.3g} m; "
                  f"worst metric in m {dm:9.3g} ({km}); in N {dn:9.3g} ({kn}){length}", flush=True)
            ok = ok and dm <= args.tolerance and dpos <= args.tolerance and not length  # this rate and every higher one
            if ok:
                within = rate
        print(f"{name:24s} lowest rate of the ladder within {args.tolerance:g} m: {within:g} Hz", flush=True)


if __name__ == "__main__":
    main()
