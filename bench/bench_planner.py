"""Deformation planner time (issue 21): cross9 through a passage of 60 % of its width over 15 m.

    python bench/bench_planner.py [--scenario passage-cross9] [--repeats 3]

Plans the scenario's slot schedule ``--repeats`` times and prints wall and CPU seconds per plan
(the issue's target: 10 s on 2 cores), the ipopt iterations, and the ratio of the planner's CPU
time to the CPU time of simulating the same scenario (how much the plan adds to a run). The
machine may be shared: CPU seconds are the figure that does not depend on the load.
"""

from __future__ import annotations

import argparse
import resource
import time


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    return own.ru_utime + own.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="passage-cross9")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from vrs_symbolic.sim.scenario_plan import plan_scenario
    from vrs_symbolic.sim import simulate

    walls, cpus = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), _cpu()
        result, _ = plan_scenario(args.scenario)
        walls.append(time.perf_counter() - t0)
        cpus.append(_cpu() - c0)
        if not result.feasible:
            raise SystemExit(f"infeasible: {result.message}")
    iters = [w.get("iterations") for w in result.windows]
    print(f"{args.scenario}: plan {min(walls):.2f} s wall (best of {args.repeats}), {min(cpus):.2f} s CPU; "
          f"ipopt iterations per window {iters}")
    c0 = _cpu()
    simulate(args.scenario)  # plans again inside (plan = true): subtract one plan
    sim_cpu = _cpu() - c0 - min(cpus)
    print(f"simulation without the plan: {sim_cpu:.2f} s CPU; plan / simulation = {min(cpus) / max(sim_cpu, 1e-9):.2f}")


if __name__ == "__main__":
    main()
