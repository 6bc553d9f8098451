"""Benchmark: gradient-based tuning (ipopt through the unrolled loop) against CMA-ES, same objective.

Both methods run on one :class:`vrs_symbolic.tune.tuner.TuningSetup` (same cases, compiled
unrolled objective, stability constraints, bounds and projected start), one after the other.
ipopt runs to its own stopping rule; its final objective value (``--rel-tol`` relative slack)
is the target. CMA-ES runs once per seed to its own stopping rule (or the time budget), and
its wall time to the target is read from its best-so-far history. Reported side by side:
wall time to the target, total wall time, evaluations, objective reached, and the ratio
CMA-ES / ipopt (median over the CMA-ES seeds). The gains found are then re-simulated with the
exact laws.

``--sweep`` repeats the ipopt side for sensitivity windows {exact, 5, 10, 20, 40 s} and both
barrier strategies against the same CMA-ES runs, so that the default settings are seen in
context rather than alone.

Usage::

    python bench/bench_tune.py                       # fig9 + fig10, K_x, K_y, K_th, CMA-ES seeds 0, 1, 2
    python bench/bench_tune.py --scenario fig10 --scenario exp1
    python bench/bench_tune.py --sweep --no-exact
    python bench/bench_tune.py --sensitivity-window 0   # the exact gradient
    python bench/bench_tune.py --json bench/tune.json
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time

SWEEP_WINDOWS = (None, 5.0, 10.0, 20.0, 40.0)
SWEEP_BARRIERS = ("adaptive", "monotone")


def _ratios(t_ip, cma_runs, target):
    """CMA-ES / ipopt wall time to ``target`` per CMA-ES run (a run that ended, by its stopping
    rule or the budget, without reaching it counts with its whole wall time: a lower bound,
    marked '>')."""
    out = []
    for cm in cma_runs:
        t = cm.time_to_reach(target)
        out.append((cm.wall_time_s / t_ip, True) if t is None else (t / t_ip, False))
    return out


def _ratio_text(ratios) -> str:
    med = statistics.median(r for r, _ in ratios)
    each = ", ".join(f"{'>' if lower else ''}{r:.2f}" for r, lower in ratios)
    return f"median {med:.2f}x (each: {each})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", action="append", metavar="NAME", help="training scenario (repeatable); default fig9, fig10")
    p.add_argument("--params", default="K_x,K_y,K_th")
    p.add_argument("--rel-tol", type=float, default=1e-3, help="CMA-ES reaches ipopt's value when within this relative slack")
    p.add_argument("--cma-budget", type=float, default=60.0, metavar="S", help="CMA-ES wall-time budget per seed, s (default 60)")
    p.add_argument("--cma-seeds", default="0,1,2", metavar="LIST", help="CMA-ES seeds (default 0,1,2)")
    p.add_argument("--loss", default="squared")
    p.add_argument("--no-normalize", action="store_true", help="do not divide each case's cost by its value at the start")
    p.add_argument("--sensitivity-window", type=float, default=20.0, metavar="S",
                   help="ipopt: sensitivities restarted every S seconds (default 20, as vrs tune; 0: exact gradient)")
    p.add_argument("--barrier", default="adaptive", choices=["adaptive", "monotone"], help="ipopt's barrier strategy")
    p.add_argument("--ipopt-starts", type=int, default=0, metavar="N",
                   help="ipopt: evaluate a deterministic design of N points about the start first and run ipopt from "
                        "the best (its time counts; default 0: ipopt from the start only)")
    p.add_argument("--start-radius", type=float, default=0.3, metavar="R",
                   help="half-width of the design box in log-gain units (default 0.3, about CMA-ES's sigma0)")
    p.add_argument("--sweep", action="store_true", help="also the ipopt side over sensitivity windows and barriers")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    p.add_argument("--no-exact", action="store_true", help="skip the exact re-simulation of the gains found")
    args = p.parse_args(argv)

    from vrs_symbolic.tune import core
    from vrs_symbolic.tune.objective import ObjectiveSpec, exact_case_cost
    from vrs_symbolic.tune.tuner import prepare_tuning

    scenarios = args.scenario or ["fig9", "fig10"]
    cma_seeds = [int(s) for s in args.cma_seeds.split(",") if s.strip()]
    window = args.sensitivity_window or None
    spec = ObjectiveSpec(loss=args.loss, normalize=not args.no_normalize, sensitivity_window_s=window)
    t0 = time.perf_counter()
    setup = prepare_tuning(scenarios, args.params, spec=spec)
    t_setup = time.perf_counter() - t0
    print(f"setup: {len(setup.cases)} case(s) {setup.case_names}, {setup.timings['setup_s']:.2f} s "
          f"(compile {setup.timings['compile_s']:.2f} s, shared by both methods)")
    print(f"start (initial gains projected into the stable set): {setup.gains_dict(setup.theta_start)}")

    def run_ipopt(barrier):
        return core.minimize(setup.problem, setup.theta_start,
                             core.Ipopt(max_iter=100, tol=1e-8, n_starts=args.ipopt_starts,
                                        start_radius=args.start_radius, barrier=barrier),
                             stall_iterations=10)

    def set_window(w):
        for ev in setup.evaluators:  # same compiled loop; only the sensitivity windows change
            ev.set_sensitivity_window(w)

    ip = run_ipopt(args.barrier)
    cms = [core.minimize(setup.problem, setup.theta_start, core.Cma(max_iter=10**6, tol=1e-12, seed=s),
                         time_limit_s=args.cma_budget, stall_iterations=30) for s in cma_seeds]
    target = ip.value * (1 + args.rel_tol)
    t_ip = ip.time_to_reach(target)

    def row(name, r, t_reach):
        return dict(method=name, objective=r.value, objective_start=r.value0, time_to_target_s=t_reach,
                    wall_s=r.wall_time_s, evaluations=r.n_evaluations, sensitivity_sweeps=r.n_gradients,
                    iterations=r.iterations, status=r.status, gains=setup.gains_dict(r.x),
                    evaluations_to_target=r.evaluations_to_reach(target))

    ip_name = (f"ipopt ({'exact gradient' if window is None else f'sensitivity window {window:g} s'}, GN, "
               f"{args.barrier})" + (f" + {args.ipopt_starts}-pt design" if args.ipopt_starts else ""))
    rows = [row(ip_name, ip, t_ip)] + [row(f"CMA-ES (cma, seed {s})", cm, cm.time_to_reach(target))
                                       for s, cm in zip(cma_seeds, cms)]
    print()
    print(f"target: ipopt's objective {ip.value:.6g} (+{args.rel_tol:g} relative) = {target:.6g}")
    print(f"{'method':58s} {'objective':>10s} {'t->target s':>12s} {'wall s':>7s} {'evals':>6s} {'sweeps':>6s}  gains")
    for r in rows:
        tt = "not reached" if r["time_to_target_s"] is None else f"{r['time_to_target_s']:.2f}"
        gains = ", ".join(f"{k}={v:.4g}" for k, v in r["gains"].items())
        print(f"{r['method']:58s} {r['objective']:10.5g} {tt:>12s} {r['wall_s']:7.2f} {r['evaluations']:6d} "
              f"{r['sensitivity_sweeps']:6d}  {gains}")
    ratios = _ratios(t_ip, cms, target)
    print(f"\nratio CMA-ES / ipopt, wall time to the same objective value: {_ratio_text(ratios)}")
    print(f"ipopt total including set-up: {t_setup + ip.wall_time_s:.2f} s")

    sweep = []
    if args.sweep:
        print(f"\nsweep of the ipopt side against the same CMA-ES runs (seeds {cma_seeds}):")
        print(f"{'window':>8s} {'barrier':>9s} {'objective':>10s} {'t->own s':>9s} {'wall s':>7s}  ratio CMA-ES / ipopt")
        for w in SWEEP_WINDOWS:
            set_window(w)
            for b in SWEEP_BARRIERS:
                r = run_ipopt(b)
                tgt = r.value * (1 + args.rel_tol)
                t_r = r.time_to_reach(tgt)
                rr = _ratios(t_r, cms, tgt)
                sweep.append(dict(window_s=w, barrier=b, objective=r.value, time_to_target_s=t_r, wall_s=r.wall_time_s,
                                  ratios=[x for x, _ in rr], lower_bounds=[lb for _, lb in rr],
                                  median_ratio=statistics.median(x for x, _ in rr)))
                print(f"{'exact' if w is None else f'{w:g} s':>8s} {b:>9s} {r.value:10.5g} {t_r:9.2f} "
                      f"{r.wall_time_s:7.2f}  {_ratio_text(rr)}")
        set_window(window)
        meds = [s["median_ratio"] for s in sweep]
        print(f"sweep: {sum(m >= 3 for m in meds)} of {len(meds)} settings reach a median ratio >= 3")

    exact = []
    if not args.no_exact:
        from vrs_symbolic.metrics import compute_metrics
        from vrs_symbolic.sim import simulate

        print("\nexact re-simulation (scenario's own rates, exact laws):")
        for name, res in [("ipopt", ip)] + [(f"cma-{s}", cm) for s, cm in zip(cma_seeds, cms)]:
            gs = setup.gain_set(res.x)
            for case in setup.cases:
                sim = simulate(case.scenario, gains=gs, path=case.path_override, formation=case.formation_override,
                               seed=case.seed)
                m = compute_metrics(sim)
                J = exact_case_cost(sim, case, setup.spec)["J"]
                exact.append(dict(method=name, case=case.label, J=J,
                                  mean_pos_err_after_5s_m=m["mean_pos_err_after_5s_m"], diverged=m["diverged"]))
                print(f"  {name:7s} {case.label:16s} J={J:.6g}  mean pos err >5 s {m['mean_pos_err_after_5s_m']:.4f} m"
                      f"  diverged {m['diverged']}")
    if args.json:
        from vrs_symbolic.params import atomic_write_text

        atomic_write_text(args.json, json.dumps(dict(
            scenarios=scenarios, params=args.params, target=target, sensitivity_window_s=window, barrier=args.barrier,
            ratios=[r for r, _ in ratios], median_ratio=statistics.median(r for r, _ in ratios), rows=rows,
            sweep=sweep, exact=exact, setup_s=t_setup), indent=2, default=str))
    return 0 if math.isfinite(ip.value) else 1


if __name__ == "__main__":
    sys.exit(main())
