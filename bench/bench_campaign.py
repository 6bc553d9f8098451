"""Campaign throughput (issue 14): batching against single runs, and trials/s against workers.

    python bench/bench_campaign.py [--batch 25] [--trials 100] [--workers 1,2] [--scenario fig10] [--links]

* Batching: the same ``--batch`` fig10 trials (issue 14's variations) run one by one with
  ``simulate`` and as one batch (``simulate_trials``: one VRS run; trials x modules as columns
  of the mapped module period, or, linked, the linked step mapped over the trials). Prints
  wall and CPU seconds per trial of both, and their ratio.
* Scaling: a ``--trials`` campaign (checkpointed, no figures) for each worker count, as
  trials/s of wall time and CPU seconds per trial (this process and its workers).

The formation's physical links are off unless ``--links`` is given (fig10 as its scenario
runs it: linked). The machine may be shared: CPU seconds per trial are the figure that does not depend on the
load; wall time is what a user waits for.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time


def _cpu() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    from vrs_symbolic.campaign.runner import run_campaign
    from vrs_symbolic.campaign.trials import DEFAULT_VARY, CampaignSpec, simulate_trials, trial_inputs
    from vrs_symbolic.sim import simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig10")
    ap.add_argument("--batch", type=int, default=25)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--links", action="store_true", help="simulate the formation's links (as the scenario does)")
    args = ap.parse_args()
    links = None if args.links else False
    spec = CampaignSpec(args.scenario, args.batch, vary=DEFAULT_VARY, seed=0, links=links)
    runs = [trial_inputs(spec, k)[:2] for k in range(args.batch)]
    simulate(*runs[0][:1], gains=runs[0][1])  # warm-up (compilation is cached)
    w0, c0 = time.perf_counter(), _cpu()
    for sc, gs in runs:
        simulate(sc, gains=gs)
    single_wall, single_cpu = (time.perf_counter() - w0) / len(runs), (_cpu() - c0) / len(runs)
    w0, c0 = time.perf_counter(), _cpu()
    simulate_trials(runs)
    batch_wall, batch_cpu = (time.perf_counter() - w0) / len(runs), (_cpu() - c0) / len(runs)
    print(f"{args.scenario}, {args.batch} trials: single runs {single_wall:.3f} s wall / {single_cpu:.3f} s CPU per trial; "
          f"batched {batch_wall:.3f} s wall / {batch_cpu:.3f} s CPU per trial; "
          f"CPU ratio single/batched {single_cpu / batch_cpu:.2f}")
    for workers in (int(w) for w in args.workers.split(",")):
        spec = CampaignSpec(args.scenario, args.trials, vary=DEFAULT_VARY, seed=0, links=links)
        with tempfile.TemporaryDirectory() as tmp:
            w0, c0 = time.perf_counter(), _cpu()
            run_campaign(spec, tmp, workers=workers, plots=False, progress=False)
            wall, cpu = time.perf_counter() - w0, _cpu() - c0
        print(f"{args.trials}-trial campaign, {workers} worker(s): {wall:.1f} s wall, {args.trials / wall:.2f} trials/s, "
              f"{cpu / args.trials:.3f} s CPU per trial")


if __name__ == "__main__":
    main()
