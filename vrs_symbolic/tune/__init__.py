"""``vrs tune``: module gains by optimisation over simulated trajectories.

::

    vrs tune --scenario fig9 --scenario fig10 --params K_x,K_y,K_th --out gains/tuned-fig9.toml
    vrs tune --scenario fig10 --params K_x,K_y,K_th,k_s0,gamma --method cma --seeds 1,2,3 --aggregate max

How it works (details in the submodules):

* :mod:`.objective` -- each training case (scenario x noise seed) is the formation's closed
  loop (the toolkit's ``module_step`` and ``plant_step``, mapped over the modules) unrolled
  over the scenario with ``mapaccum``; the VRS motion and the module references do not depend
  on the module gains and are data. The cost is the mean squared module position error
  (guarded so that a diverging trajectory stays finite) plus weights on torque and torque
  rate, averaged over the steps after the settling time; the cases combine by their mean or
  their maximum. One sweep of forward sensitivities through the loop gives the gradient (exact,
  or with the sensitivities restarted every few seconds: smoother on rugged horizons) and a
  Gauss-Newton Hessian.
* :mod:`.stability` -- the gains are constrained to keep the sampled kinematic loop stable at
  each scenario's control rate up to its largest module reference speed (Jury's conditions on
  the exact linearisation of ``vrs verify``), plus discrete sliding-mode conditions when those
  gains are tuned. Bounds that exclude every stable gain are an error before optimising.
* :mod:`.core` -- ipopt (exact derivatives) or CMA-ES (``--method cma``) on the same
  objective; progress on one line of stderr; Ctrl-C ends the run after the current iteration
  and keeps the best point.
* :mod:`.evaluate` -- every reported figure re-simulates with the exact laws and the
  scenario's own rates; ``tuning_report_rows`` compares paper and tuned gains on training and
  held-out cases; ``report_section`` is the REPORT.md section.

The optimisation may use a coarser plant (``--substeps``, default 10 RK4 steps per control
period instead of the scenario's), smooth sgn (``--sign-width``) and, for ipopt, sensitivities
restarted every ``--sensitivity-window`` seconds (default 20; 0 for the exact gradient; see
:mod:`.objective`); the exact re-simulation is the judge, and the gain file records both
figures. ``vrs landscape`` (:mod:`.landscape`) maps what the gains can reach at all.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from vrs_symbolic.tune.core import (InfeasibleBoundsError, OptimizationResult, Problem, StopRequest, interrupt_to_stop,
                                    minimize, project_into_feasible)
from vrs_symbolic.tune.evaluate import (DEFAULT_HELDOUT, HELDOUT_CASES, EvaluationCase, format_rows_markdown,
                                        report_section, resolve_case, tuning_report_rows)
from vrs_symbolic.tune.objective import ObjectiveSpec, TuningCase, build_case
from vrs_symbolic.tune.tuner import (DEFAULT_BOUNDS, TuneResult, TuningSetup, parse_bounds, parse_params, prepare_tuning,
                                     run_tuning, tune)

__all__ = [
    "add_arguments",
    "run",
    "tune",
    "prepare_tuning",
    "run_tuning",
    "TuneResult",
    "TuningSetup",
    "ObjectiveSpec",
    "TuningCase",
    "build_case",
    "Problem",
    "minimize",
    "project_into_feasible",
    "OptimizationResult",
    "StopRequest",
    "interrupt_to_stop",
    "InfeasibleBoundsError",
    "DEFAULT_BOUNDS",
    "parse_params",
    "parse_bounds",
    "EvaluationCase",
    "HELDOUT_CASES",
    "DEFAULT_HELDOUT",
    "resolve_case",
    "tuning_report_rows",
    "format_rows_markdown",
    "report_section",
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs tune``."""
    from vrs_symbolic.params import ModuleGains

    parser.add_argument("--scenario", action="append", default=[], metavar="NAME",
                        help="training scenario (repeatable): a coordinated-motion scenario or a held-out case label "
                             f"({', '.join(sorted(HELDOUT_CASES))})")
    parser.add_argument("--params", default="K_x,K_y,K_th", metavar="NAMES",
                        help=f"comma-separated ModuleGains to tune (of {', '.join(ModuleGains.layout())}); "
                             "default K_x,K_y,K_th")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="gain file to write (default gains/tuned-<first scenario>.toml of the checkout)")
    parser.add_argument("--gains", default=None, metavar="FILE",
                        help="initial gains and everything not tuned (default: the first scenario's gain set)")
    parser.add_argument("--method", default="ipopt", choices=["ipopt", "cma"],
                        help="ipopt with exact sensitivities (default) or the gradient-free CMA-ES baseline")
    parser.add_argument("--bounds", default=None, metavar="SPEC",
                        help="search box, e.g. 'K_th=0.1:3,K_y=0.5:10' (defaults: "
                             + ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in DEFAULT_BOUNDS.items()) + ")")
    parser.add_argument("--seeds", default=None, metavar="LIST",
                        help="noise seeds for scenarios with noise, e.g. 1,2,3 (default: each scenario's own)")
    parser.add_argument("--aggregate", default="mean", choices=["mean", "max"],
                        help="combine the cases by their mean (default) or worst case")
    parser.add_argument("--normalize", action="store_true",
                        help="divide each case's cost by its value at the start gains (cases of different error "
                             "levels count alike)")
    parser.add_argument("--loss", default="squared", choices=["squared", "abs"],
                        help="tracking loss: guarded squared error (default) or guarded absolute error")
    parser.add_argument("--error-cap", type=float, default=1.0, metavar="M",
                        help="c of the guarded loss c^2 log(1 + e^2/c^2), m (default 1)")
    parser.add_argument("--w-effort", type=float, default=ObjectiveSpec.w_effort, metavar="W",
                        help=f"weight of the mean |tau/tau_max|^2/2, m^2 (default {ObjectiveSpec.w_effort:g})")
    parser.add_argument("--w-rate", type=float, default=ObjectiveSpec.w_rate, metavar="W",
                        help=f"weight of the mean |dtau/T|^2/(2 tau_max^2), m^2 s^2 (default {ObjectiveSpec.w_rate:g})")
    parser.add_argument("--settle", type=float, default=5.0, metavar="S",
                        help="steps before this time are not counted (default 5, as the metrics)")
    parser.add_argument("--horizon", type=float, default=None, metavar="S",
                        help="optimise over the first S seconds only (default: the whole scenario)")
    parser.add_argument("--substeps", type=int, default=10, metavar="N",
                        help="plant RK4 substeps per control period in the optimisation (default 10; 0: the scenario's)")
    parser.add_argument("--sign-width", type=float, default=0.02, metavar="W",
                        help="tanh(x/W) replaces sgn in the optimisation (default 0.02; 0: exact sgn)")
    parser.add_argument("--sensitivity-window", type=float, default=20.0, metavar="S",
                        help="ipopt: restart the forward sensitivities every S seconds, a smoothed gradient for "
                             "rugged long horizons (default 20, about twice the slowest time constant 1/k_s0 of the "
                             "paper's loop; 0: the exact gradient)")
    parser.add_argument("--barrier", default="adaptive", choices=["adaptive", "monotone"],
                        help="ipopt's barrier strategy (default adaptive, ipopt's own)")
    parser.add_argument("--speed-quantile", type=float, default=1.0, metavar="Q",
                        help="impose stability up to this quantile of the module reference speeds (default 1: the peak)")
    parser.add_argument("--speed-margin", type=float, default=0.02, metavar="F",
                        help="... times (1 + F) (default 0.02)")
    parser.add_argument("--omega-r-max", type=float, default=1.0, metavar="W",
                        help="also impose it at reference yaw rates +-min(W, scenario peak), rad/s (default 1)")
    parser.add_argument("--max-iter", type=int, default=None, metavar="N",
                        help="ipopt iterations or CMA-ES generations (default 100 / 300)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S", help="optimisation wall-time limit, s")
    parser.add_argument("--starts", type=int, default=0, metavar="N",
                        help="ipopt: first evaluate a deterministic design of N points about the start (Halton, "
                             "feasible ones only) and run ipopt from the best; for rugged objectives (default 0: "
                             "ipopt from the start only)")
    parser.add_argument("--start-radius", type=float, default=0.3, metavar="R",
                        help="half-width of that design box in log-gain units (default 0.3)")
    parser.add_argument("--cma-sigma", type=float, default=0.3, metavar="S",
                        help="CMA-ES initial step in log-gain units (default 0.3)")
    parser.add_argument("--popsize", type=int, default=None, metavar="N", help="CMA-ES population (default cma's)")
    parser.add_argument("--seed", type=int, default=0, help="CMA-ES seed (default 0)")
    parser.add_argument("--heldout", action="append", default=None, metavar="NAME",
                        help=f"held-out case to report (repeatable; default {', '.join(DEFAULT_HELDOUT)} minus the training ones)")
    parser.add_argument("--no-heldout", action="store_true", help="skip the held-out evaluation")
    parser.add_argument("--backend", default="compiled", choices=["compiled", "vm"],
                        help="evaluate the unrolled loop compiled to C (default) or on casadi's VM")
    parser.add_argument("--no-progress", action="store_true", help="no progress line on stderr")


def _spec_from_args(args) -> ObjectiveSpec:
    return ObjectiveSpec(loss=args.loss, error_cap_m=args.error_cap, w_effort=args.w_effort, w_rate=args.w_rate,
                         settle_s=args.settle, horizon_s=args.horizon,
                         substeps=None if args.substeps == 0 else args.substeps,
                         sign_width=None if not args.sign_width else args.sign_width, aggregate=args.aggregate,
                         sensitivity_window_s=None if not args.sensitivity_window else args.sensitivity_window,
                         normalize=args.normalize)


def _fmt(x) -> str:
    try:
        return f"{float(x):.6g}"
    except (TypeError, ValueError):
        return str(x)


def run(args) -> int:
    """Run ``vrs tune``: 0 on success, 130 when interrupted (the best gains are written), 2 on bad input."""
    from vrs_symbolic.params import REPO_ROOT
    from vrs_symbolic.tune.evaluate import safe_key

    if not args.scenario:
        raise ValueError("no scenario given: pass --scenario NAME at least once (coordinated-motion scenarios, "
                         "e.g. fig9, fig10)")
    spec = _spec_from_args(args)
    if args.starts < 0 or not args.start_radius > 0:
        raise ValueError(f"--starts: expected N >= 0 and --start-radius > 0, got {args.starts} and {args.start_radius}")
    out = args.out or str(REPO_ROOT / "gains" / f"tuned-{safe_key(resolve_case(args.scenario[0]).label)}.toml")
    if not str(out).endswith(".toml"):
        raise ValueError(f"--out: expected a .toml file name, got {out!r}")
    stop = StopRequest()
    err = sys.stderr
    print(f"vrs tune: preparing {len(args.scenario)} scenario(s), tuning {args.params} with {args.method} ...", file=err)
    setup = prepare_tuning(args.scenario, args.params, gains=args.gains, seeds=args.seeds, bounds=args.bounds, spec=spec,
                           speed_quantile=args.speed_quantile, speed_margin=args.speed_margin,
                           omega_r_max=args.omega_r_max, backend=args.backend, gradients=(args.method == "ipopt"))
    for s in setup.stability:
        print(f"  {s.label}: T = {s.dt:g} s, stability imposed up to v_r = {s.v_max * (1 + s.speed_margin):.4g} m/s"
              f" (peak {s.v_max:.4g} m/s), |omega_r| <= {s.omega_max:.3g} rad/s", file=err)
    print(f"  cases {[c.label for c in setup.cases]}; start (initial gains projected into the stable set): "
          + ", ".join(f"{k}={v:.4g}" for k, v in setup.gains_dict(setup.theta_start).items())
          + f"; set-up {setup.timings['setup_s']:.1f} s (compile {setup.timings['compile_s']:.1f} s)", file=err)
    train = set(setup.case_names) | {c.scenario for c in map(resolve_case, args.scenario)}
    if args.no_heldout:
        heldout = []
    elif args.heldout:
        heldout = [resolve_case(h).label for h in args.heldout]
    else:
        from vrs_symbolic.scenarios import known_scenarios

        heldout = [h for h in DEFAULT_HELDOUT if h not in train and (h in HELDOUT_CASES or h in known_scenarios())]
    command = "vrs tune " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else "vrs tune"
    with interrupt_to_stop(stop, stream=err):
        result = run_tuning(setup, method=args.method, max_iter=args.max_iter, time_limit_s=args.time_limit,
                            progress=not args.no_progress, stop=stop, sigma0=args.cma_sigma, popsize=args.popsize,
                            seed=args.seed, out=out, heldout=heldout, command=command, n_starts=args.starts,
                            start_radius=args.start_radius, barrier=args.barrier)
    opt, prov = result.optimization, result.gains.provenance
    print(f"vrs tune: {opt.status}; {opt.iterations} iterations, {opt.n_evaluations} evaluations, "
          f"{opt.wall_time_s:.1f} s", file=err)
    print(f"  objective (optimisation model): {_fmt(opt.value0)} -> {_fmt(opt.value)}")
    print(f"  objective (exact re-simulation): start {_fmt(prov.get('objective_start_exact'))}, initial gains "
          f"{_fmt(prov.get('objective_initial_gains_exact'))} -> tuned {_fmt(prov.get('objective_after_exact'))}")
    print("  tuned: " + ", ".join(f"{k} = {v:.6g}" for k, v in setup.gains_dict(opt.x).items()))
    for row in result.exact:
        a, b = row["initial"], row["tuned"]
        print(f"  {row['case']}: mean pos err >5 s {_fmt(a['mean_pos_err_after_5s_m'])} m"
              f"{' (diverged)' if a['diverged'] else ''} with the initial gains -> "
              f"{_fmt(b['mean_pos_err_after_5s_m'])} m{' (diverged)' if b['diverged'] else ''} tuned")
    ver = prov.get("verify", {})
    if ver:
        print("  vrs verify on the tuned gains: " + ", ".join(f"{k} = {v}" for k, v in ver.items() if "violation_" not in k))
    for r in result.heldout_rows:
        print(f"  held-out {r['case']}: mean pos err >5 s {_fmt(r['paper'])} m{' (diverged)' if r['paper_diverged'] else ''}"
              f" with the initial gains -> {_fmt(r['tuned'])} m{' (diverged)' if r['tuned_diverged'] else ''} tuned"
              f"{'' if r['no_worse'] else '  (worse)'}")
    print(f"vrs tune: wrote {out}")
    if result.interrupted:
        print("vrs tune: interrupted; the best result so far was written", file=err)
        return 130
    return 0
