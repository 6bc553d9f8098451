"""Benchmark: gradient-based tuning (ipopt, exact sensitivities) against CMA-ES, same objective.

Both methods run on one :class:`vrs_symbolic.tune.tuner.TuningSetup` (same cases, compiled
unrolled objective, stability constraints, bounds and projected start), one after the other.
ipopt runs to its own stopping rule; CMA-ES then runs with ipopt's final objective value as
its target (``--rel-tol`` relative slack) and a time budget. Reported side by side: wall time
to reach that value (from each run's best-so-far history), total wall time, evaluations,
objective reached, and the ratio CMA-ES / ipopt. Every figure of the gains found is then
re-simulated with the exact laws.

Usage::

    python bench/bench_tune.py                       # fig9 + fig10, K_x, K_y, K_th
    python bench/bench_tune.py --scenario fig10 --scenario exp1
    python bench/bench_tune.py --json bench/tune.json
    python bench/bench_tune.py --normalize --ipopt-starts 48   # ipopt after a 48-point start design
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", action="append", metavar="NAME", help="training scenario (repeatable); default fig9, fig10")
    p.add_argument("--params", default="K_x,K_y,K_th")
    p.add_argument("--rel-tol", type=float, default=1e-3, help="CMA-ES reaches ipopt's value when within this relative slack")
    p.add_argument("--cma-budget", type=float, default=None, metavar="S",
                   help="CMA-ES wall-time budget, s (default: max(60, 10 x ipopt's time))")
    p.add_argument("--cma-seed", type=int, default=0)
    p.add_argument("--loss", default="squared")
    p.add_argument("--normalize", action="store_true", help="divide each case's cost by its value at the start")
    p.add_argument("--ipopt-starts", type=int, default=0, metavar="N",
                   help="ipopt: evaluate a deterministic design of N points about the start first and run ipopt from "
                        "the best (its time counts; default 0: ipopt from the start only)")
    p.add_argument("--start-radius", type=float, default=0.3, metavar="R",
                   help="half-width of the design box in log-gain units (default 0.3, about CMA-ES's sigma0)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    p.add_argument("--no-exact", action="store_true", help="skip the exact re-simulation of the gains found")
    args = p.parse_args(argv)

    from vrs_symbolic.tune import core
    from vrs_symbolic.tune.objective import ObjectiveSpec, exact_case_cost
    from vrs_symbolic.tune.tuner import prepare_tuning

    scenarios = args.scenario or ["fig9", "fig10"]
    t0 = time.perf_counter()
    setup = prepare_tuning(scenarios, args.params, spec=ObjectiveSpec(loss=args.loss, normalize=args.normalize))
    t_setup = time.perf_counter() - t0
    print(f"setup: {len(setup.cases)} case(s) {setup.case_names}, {setup.timings['setup_s']:.2f} s "
          f"(compile {setup.timings['compile_s']:.2f} s, shared by both methods)")
    print(f"start (initial gains projected into the stable set): {setup.gains_dict(setup.theta_start)}")

    ip = core.minimize(setup.problem, setup.theta_start, method="ipopt", max_iter=100, tol=1e-8,
                       stall_iterations=10, n_starts=args.ipopt_starts, start_radius=args.start_radius)
    target = ip.value * (1 + args.rel_tol)
    t_ip = ip.time_to_reach(target)
    budget = args.cma_budget if args.cma_budget is not None else max(60.0, 10 * ip.wall_time_s)
    cm = core.minimize(setup.problem, setup.theta_start, method="cma", max_iter=10**6, tol=1e-12, target=target,
                       time_limit_s=budget, seed=args.cma_seed, stall_iterations=None)
    t_cm = cm.time_to_reach(target)

    def row(name, r, t_reach):
        return dict(method=name, objective=r.value, objective_start=r.value0, time_to_target_s=t_reach,
                    wall_s=r.wall_time_s, evaluations=r.n_evaluations, sensitivity_sweeps=r.n_gradients,
                    iterations=r.iterations, status=r.status, gains=setup.gains_dict(r.x),
                    evaluations_to_target=r.evaluations_to_reach(target))

    ip_name = "ipopt (exact sensitivities, Gauss-Newton)" + (f" + {args.ipopt_starts}-pt design" if args.ipopt_starts else "")
    rows = [row(ip_name, ip, t_ip), row("CMA-ES (cma)", cm, t_cm)]
    print()
    print(f"target: ipopt's objective {ip.value:.6g} (+{args.rel_tol:g} relative) = {target:.6g}")
    print(f"{'method':60s} {'objective':>11s} {'t->target s':>12s} {'wall s':>8s} {'evals':>6s} {'sweeps':>6s}  gains")
    for r in rows:
        tt = "not reached" if r["time_to_target_s"] is None else f"{r['time_to_target_s']:.2f}"
        gains = ", ".join(f"{k}={v:.4g}" for k, v in r["gains"].items())
        print(f"{r['method']:60s} {r['objective']:11.6g} {tt:>12s} {r['wall_s']:8.2f} {r['evaluations']:6d} "
              f"{r['sensitivity_sweeps']:6d}  {gains}")
    if t_ip and t_cm:
        ratio = t_cm / t_ip
        print(f"\nratio CMA-ES / ipopt, wall time to the same objective value: {ratio:.2f}x")
    elif t_ip and t_cm is None:
        ratio = cm.wall_time_s / t_ip
        print(f"\nCMA-ES did not reach ipopt's value within {cm.wall_time_s:.1f} s (best {cm.value:.6g}): "
              f"ratio > {ratio:.2f}x")
    else:
        ratio = math.nan
    print(f"ratio CMA-ES / ipopt, total optimisation wall time: {cm.wall_time_s / ip.wall_time_s:.2f}x")
    print(f"ipopt total including set-up: {t_setup + ip.wall_time_s:.2f} s")

    exact = []
    if not args.no_exact:
        from vrs_symbolic.metrics import compute_metrics
        from vrs_symbolic.sim import simulate

        print("\nexact re-simulation (scenario's own rates, exact laws):")
        for r, res in (("ipopt", ip), ("cma", cm)):
            gs = setup.gain_set(res.x)
            js = []
            for case in setup.cases:
                sim = simulate(case.scenario, gains=gs, path=case.path_override, formation=case.formation_override,
                               seed=case.seed)
                m = compute_metrics(sim)
                J = exact_case_cost(sim, case, setup.spec)["J"]
                js.append(J)
                exact.append(dict(method=r, case=case.label, J=J, mean_pos_err_after_5s_m=m["mean_pos_err_after_5s_m"],
                                  diverged=m["diverged"]))
                print(f"  {r:6s} {case.label:16s} J={J:.6g}  mean pos err >5 s {m['mean_pos_err_after_5s_m']:.4f} m"
                      f"  diverged {m['diverged']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(scenarios=scenarios, params=args.params, target=target, ratio_time_to_target=ratio,
                           rows=rows, exact=exact, setup_s=t_setup), fh, indent=2, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main())
