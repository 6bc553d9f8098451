"""``vrs tune``: module gains by optimisation over simulated trajectories.

::

    vrs tune --scenario fig9 --scenario fig10 --params K_x,K_y,K_th    # writes gains/tuned-fig9.toml
    vrs tune --scenario fig10 --params K_x,K_y,K_th,k_s0,gamma --method cma --seeds 1,2,3 --aggregate max

The method is :mod:`vrs_symbolic.tune`; this module maps the options onto
:class:`~vrs_symbolic.tune.objective.ObjectiveSpec`,
:func:`~vrs_symbolic.tune.tuner.prepare_tuning` and :func:`~vrs_symbolic.tune.tuner.run_tuning`
and prints the outcome. On the command line 0 stands for None where the library takes None
(``--substeps``, ``--sign-width``, ``--sensitivity-window``).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from vrs_symbolic.cli.defaults import add_executor_arguments, defaults_for
from vrs_symbolic.cli.outputs import output_target
from vrs_symbolic.limits import check_count
from vrs_symbolic.params import ModuleGains
from vrs_symbolic.sim.compiled import BACKENDS
from vrs_symbolic.tune.core import BARRIERS, METHODS, STRATEGIES, StopRequest, interrupt_to_stop
from vrs_symbolic.tune.evaluate import DEFAULT_HELDOUT, HELDOUT_CASES, resolve_case, safe_key
from vrs_symbolic.tune.objective import LOSSES, ObjectiveSpec
from vrs_symbolic.tune.tuner import DEFAULT_BOUNDS, DEFAULT_MAX_ITER, check_tuning_budget, prepare_tuning, run_tuning

__all__ = ["add_arguments", "run", "DEFAULT_OUT", "tuned_file_name"]

#: ``--out`` when not given: gains/ of the working folder, where ``--gains NAME`` looks first
DEFAULT_OUT = "gains"


def tuned_file_name(scenario: str, *, admittance: bool = False) -> str:
    """The gain file's name in the ``--out`` folder: ``tuned-<first scenario>.toml``
    (``tuned-admittance-<first scenario>.toml`` for ``--params M_a,B_a``)."""
    if admittance:
        return f"tuned-admittance-{safe_key(scenario)}.toml"
    return f"tuned-{safe_key(resolve_case(scenario).label)}.toml"


class _Given(argparse.Action):
    """Store the value and remember that the option was given."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.given_options = set(getattr(namespace, "given_options", None) or ()) | {self.dest}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs tune``."""
    default = defaults_for("tune")
    parser.add_argument("--scenario", action="append", default=[], metavar="NAME",
                        help="training scenario (repeatable): a coordinated-motion scenario or a held-out case label "
                             f"({', '.join(sorted(HELDOUT_CASES))})")
    parser.add_argument("--params", default=default["--params"], metavar="NAMES",
                        help=f"comma-separated ModuleGains to tune (of {', '.join(ModuleGains.layout())}); "
                             f"default {default['--params']}; or, on a scenario that runs the ref. [4] baseline "
                             "(fig11), its constants (bearing_blend_m, blend_exponent, derivative_filter_s, "
                             "heading_gain_scale: CMA-ES on exact runs, written as the scenario <NAME>-fair.toml)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help=f"folder of the gain file, written as DIR/tuned-<first scenario>.toml (default "
                             f"{DEFAULT_OUT}/ in the working folder, where --gains NAME looks first)")
    parser.add_argument("--file", default=None, metavar="FILE.toml",
                        help="write the gain file to this file instead (a .toml name)")
    parser.add_argument("--gains", default=default["--gains"], metavar="FILE",
                        help="initial gains and everything not tuned (default: the first scenario's gain set)")
    parser.add_argument("--method", default=default["--method"], choices=list(METHODS), action=_Given,
                        help="ipopt with exact sensitivities (default) or the gradient-free CMA-ES baseline "
                             "(--robust: CMA-ES on the exact statistic, the only method)")
    parser.add_argument("--bounds", default=default["--bounds"], metavar="SPEC",
                        help="search box, e.g. 'K_th=0.1:3,K_y=0.5:10' (defaults: "
                             + ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in DEFAULT_BOUNDS.items()) + ")")
    parser.add_argument("--seeds", default=default["--seeds"], metavar="LIST",
                        help="noise seeds for scenarios with noise, e.g. 1,2,3 (default: each scenario's own)")
    parser.add_argument("--aggregate", default=default["--aggregate"], choices=["mean", "max"],
                        help="combine the cases by their mean (default) or worst case")
    parser.add_argument("--normalize", action="store_true",
                        help="divide each case's cost by its value at the start gains (cases of different error "
                             "levels count alike)")
    parser.add_argument("--loss", default=default["--loss"], choices=list(LOSSES),
                        help="tracking loss: guarded squared error (default) or guarded absolute error")
    parser.add_argument("--error-cap", type=float, default=default["--error-cap"], metavar="M",
                        help=f"c of the guarded loss c^2 log(1 + e^2/c^2), m (default {default['--error-cap']:g})")
    parser.add_argument("--w-effort", type=float, default=default["--w-effort"], metavar="W",
                        help=f"weight of the mean |tau/tau_max|^2/2, m^2 (default {default['--w-effort']:g})")
    parser.add_argument("--w-rate", type=float, default=default["--w-rate"], metavar="W",
                        help=f"weight of the mean |dtau/T|^2/(2 tau_max^2), m^2 s^2 (default {default['--w-rate']:g})")
    parser.add_argument("--settle", type=float, default=default["--settle"], metavar="S",
                        help=f"steps before this time are not counted (default {default['--settle']:g}, as the metrics)")
    parser.add_argument("--horizon", type=float, default=default["--horizon"], metavar="S",
                        help="optimise over the first S seconds only (default: the whole scenario)")
    parser.add_argument("--substeps", type=int, default=default["--substeps"], metavar="N",
                        help="plant RK4 substeps per control period in the optimisation "
                             f"(default {default['--substeps']}; 0: the scenario's)")
    parser.add_argument("--sign-width", type=float, default=default["--sign-width"], metavar="W",
                        help=f"tanh(x/W) replaces sgn in the optimisation (default {default['--sign-width']:g}; "
                             "0: exact sgn)")
    parser.add_argument("--sensitivity-window", type=float, default=default["--sensitivity-window"], metavar="S",
                        help="ipopt: restart the forward sensitivities every S seconds, a smoothed gradient for "
                             f"rugged long horizons (default {default['--sensitivity-window']:g}, about twice the "
                             "slowest time constant 1/k_s0 of the paper's loop; 0: the exact gradient)")
    parser.add_argument("--barrier", default=default["--barrier"], choices=list(BARRIERS),
                        help=f"ipopt's barrier strategy (default {default['--barrier']}, ipopt's own)")
    parser.add_argument("--speed-quantile", type=float, default=default["--speed-quantile"], metavar="Q",
                        help="impose stability up to this quantile of the module reference speeds "
                             f"(default {default['--speed-quantile']:g}: the peak)")
    parser.add_argument("--speed-margin", type=float, default=default["--speed-margin"], metavar="F",
                        help=f"... times (1 + F) (default {default['--speed-margin']:g})")
    parser.add_argument("--omega-r-max", type=float, default=default["--omega-r-max"], metavar="W",
                        help="also impose it at reference yaw rates +-min(W, scenario peak), rad/s "
                             f"(default {default['--omega-r-max']:g})")
    parser.add_argument("--max-iter", type=int, default=default["--max-iter"], metavar="N",
                        help="ipopt iterations or CMA-ES generations "
                             f"(default {DEFAULT_MAX_ITER['ipopt']} / {DEFAULT_MAX_ITER['cma']})")
    parser.add_argument("--time-limit", type=float, default=default["--time-limit"], metavar="S",
                        help="optimisation wall-time limit, s")
    parser.add_argument("--starts", type=int, default=default["--starts"], metavar="N",
                        help="ipopt: first evaluate a deterministic design of N points about the start (Halton, "
                             "feasible ones only) and run ipopt from the best; for rugged objectives "
                             f"(default {default['--starts']}: ipopt from the start only)")
    parser.add_argument("--start-radius", type=float, default=default["--start-radius"], metavar="R",
                        help=f"half-width of that design box in log-gain units (default {default['--start-radius']:g})")
    add_executor_arguments(parser, default, runs="the --starts design", workers_default="1: this process")
    parser.add_argument("--cma-sigma", type=float, default=default["--cma-sigma"], metavar="S",
                        help=f"CMA-ES initial step in log-gain units (default {default['--cma-sigma']:g})")
    parser.add_argument("--popsize", type=int, default=default["--popsize"], metavar="N",
                        help="CMA-ES population (default cma's)")
    parser.add_argument("--seed", type=int, default=default["--seed"], help=f"CMA-ES seed (default {default['--seed']})")
    parser.add_argument("--heldout", action="append", default=None, metavar="NAME",
                        help=f"held-out case to report (repeatable; default {', '.join(DEFAULT_HELDOUT)} minus the "
                             "training ones)")
    parser.add_argument("--no-heldout", action="store_true", help="skip the held-out evaluation")
    robust = parser.add_argument_group("robust tuning (--robust: over N drawn plants, common random numbers)")
    robust.add_argument("--robust", action="store_true",
                        help="optimise a statistic of the N trials vrs campaign SCENARIO --vary SPEC --seed S would run "
                             "(the same draws at every iterate, batched, exact simulation; CMA-ES); one --scenario; "
                             "with gamma/eps_v/eps_w tuned the uncertainty check of vrs verify --uncertainty SPEC "
                             "--scenario NAME is a constraint; --horizon S: each trial lasts S s in the optimisation")
    robust.add_argument("--vary", default=default["--vary"], metavar="SPEC|FILE.toml",
                        help=f"with --robust: what varies, in vrs campaign's syntax (default {default['--vary']})")
    robust.add_argument("--trials", type=int, default=default["--trials"], metavar="N",
                        help=f"with --robust: trials 0 .. N-1 of the campaign's stream (default {default['--trials']})")
    robust.add_argument("--trial-seed", type=int, default=default["--trial-seed"], metavar="S",
                        help=f"with --robust: the campaign seed of the draws (default {default['--trial-seed']})")
    robust.add_argument("--quantile", type=float, default=default["--quantile"], metavar="Q",
                        help="with --robust: quantile of the per-trial mean error after 5 s "
                             f"(default {default['--quantile']:g})")
    robust.add_argument("--robust-objective", default=default["--robust-objective"], choices=["p90", "bounded"],
                        help="with --robust: p90, the --quantile of the errors (default), or bounded, the fraction "
                             "of trials not bounded (ties broken by the quantile)")
    robust.add_argument("--threshold", type=float, default=default["--threshold"], metavar="M",
                        help="with --robust: bounded means max error after 5 s below M metres, not diverged, no "
                             f"link broken, as vrs campaign (default {default['--threshold']:g})")
    parser.add_argument("--allow-unverified", action="store_true",
                        help="exit 0 even when vrs verify fails on the tuned set (over the region of each training "
                             "scenario at its control rate, and of each held-out case); the gain file's provenance "
                             "records the verdict either way")
    parser.add_argument("--backend", default=default["--backend"], choices=list(BACKENDS),
                        help="evaluate the unrolled loop compiled to C (default) or on casadi's VM")
    parser.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    parser.add_argument("--w-link-force", type=float, default=default["--w-link-force"], metavar="M",
                        help="with --params M_a,B_a (the admittance eq (9), tuned by CMA-ES on exact linked "
                             "simulations): metres of mean error that an RMS link force of one module weight is worth "
                             f"(default {default['--w-link-force']:g})")


def objective_spec(args: argparse.Namespace) -> ObjectiveSpec:
    """The :class:`ObjectiveSpec` of the options (0 for None where the library takes None)."""
    return ObjectiveSpec(loss=args.loss, error_cap_m=args.error_cap, w_effort=args.w_effort, w_rate=args.w_rate,
                         settle_s=args.settle, horizon_s=args.horizon,
                         substeps=None if args.substeps == 0 else args.substeps,
                         sign_width=None if not args.sign_width else args.sign_width, aggregate=args.aggregate,
                         sensitivity_window_s=None if not args.sensitivity_window else args.sensitivity_window,
                         normalize=args.normalize)


def _number_text(x) -> str:
    try:
        return f"{float(x):.6g}"
    except (TypeError, ValueError):
        return str(x)


def _heldout_cases(args: argparse.Namespace, setup) -> list[str]:
    """The held-out cases to report: as named, or the default ones not trained on."""
    if args.no_heldout:
        return []
    if args.heldout:
        return [resolve_case(h).label for h in args.heldout]
    from vrs_symbolic.scenarios import known_scenarios

    train = set(setup.case_names) | {c.scenario for c in map(resolve_case, args.scenario)}
    return [h for h in DEFAULT_HELDOUT if h not in train and (h in HELDOUT_CASES or h in known_scenarios())]


ADMITTANCE_PARAMS = ("M_a", "B_a")


def _baseline_bounds(text) -> dict[str, tuple[float, float]]:
    """``--bounds NAME=LOW:HIGH,...`` for the baseline's constants (checked by the tuner against their ranges)."""
    items = {}
    for part in str(text or "").split(","):
        part = part.strip()
        if not part:
            continue
        if "=" not in part or ":" not in part.split("=", 1)[1]:
            raise ValueError(f"--bounds: expected NAME=LOW:HIGH entries separated by commas, got {part!r}")
        name, rng = part.split("=", 1)
        lo, hi = rng.split(":", 1)
        try:
            items[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise ValueError(f"--bounds: expected LOW and HIGH to be numbers, got {part!r}") from None
    return items


def run_baseline(args: argparse.Namespace, params: list[str]) -> int:
    """``vrs tune --scenario fig11 --params bearing_blend_m,...``: the ref. [4] baseline's own constants
    (:mod:`vrs_symbolic.tune.baseline`), written as a scenario derived from the one tuned on."""
    from vrs_symbolic.tune.baseline import BASELINE_PARAMS, TRAINING_SEEDS, tune_baseline, write_baseline_scenario
    from vrs_symbolic.tune.parsing import parse_seeds

    bad = sorted(set(params) - set(BASELINE_PARAMS))
    if bad:
        raise ValueError(f"--params: the baseline's constants ({', '.join(BASELINE_PARAMS)}) are tuned on their own, "
                         f"got also {bad}")
    if len(args.scenario) != 1:
        raise ValueError(f"--scenario: the baseline's constants are tuned on one scenario (e.g. fig11), got {args.scenario}")
    if "method" in (getattr(args, "given_options", None) or ()) and args.method != "cma":
        raise ValueError(f"--method: the baseline's constants are tuned by CMA-ES on exact simulations (the unrolled "
                         f"loop runs the paper's controller only); expected cma, got {args.method!r}")
    if args.popsize is not None:
        check_count("--popsize", args.popsize, "tune.popsize")
    base = args.scenario[0]
    out = str(output_target(args.out, args.file, name=f"{safe_key(base)}-fair.toml", suffix=".toml", default_folder=".",
                            command="tune"))
    name = Path(out).stem  # the scenario is named after its file (<scenario>-fair.toml unless --file says)
    seeds = parse_seeds(args.seeds) or list(TRAINING_SEEDS)
    command = "vrs tune " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else "vrs tune"
    print(f"vrs tune: the ref. [4] baseline's constants {params} on {base}, seeds {seeds} (CMA-ES, exact "
          "simulations) ...", file=sys.stderr)
    pid, opt, provenance = tune_baseline(base, params, seeds=seeds, bounds=_baseline_bounds(args.bounds),
                                         max_iter=12 if args.max_iter is None else args.max_iter,
                                         popsize=8 if args.popsize is None else args.popsize, seed=args.seed,
                                         time_limit_s=args.time_limit, progress=not args.no_progress, command=command)
    write_baseline_scenario(out, base, name, pid, provenance)
    print(f"  objective (mean pos err >5 s over the seeds): {_number_text(opt.value0)} m -> "
          f"{_number_text(provenance['objective_tuned_rounded'])} m ({opt.n_evaluations} evaluations, "
          f"{opt.wall_time_s:.0f} s; {opt.status})")
    print("  tuned: " + ", ".join(f"{n} = {getattr(pid, n):.4g}" for n in params))
    print(f"vrs tune: wrote {out}")
    return 0


def run_admittance(args: argparse.Namespace, out: str) -> int:
    """``vrs tune --params M_a,B_a``: the admittance of linked scenarios (:mod:`vrs_symbolic.tune.admittance`)."""
    from vrs_symbolic.params import save_gains
    from vrs_symbolic.tune.admittance import AdmittanceCost, tune_admittance

    from vrs_symbolic.progress import Phases

    cost = AdmittanceCost(link_force_weight_m=args.w_link_force, settle_s=args.settle)
    print(f"vrs tune: admittance M_a, B_a on {args.scenario} (CMA-ES, exact linked simulations) ...", file=sys.stderr)
    phases = Phases(("optimisation", "write gains"), "vrs tune", enabled=not args.no_progress)
    phases.start("optimisation", "cma, exact linked simulations")
    tuned, opt = tune_admittance(args.scenario, gains=args.gains, cost=cost, max_iter=args.max_iter,
                                 popsize=args.popsize, seed=args.seed, progress=not args.no_progress)
    phases.start("write gains", out)
    save_gains(tuned, out)
    phases.close()
    print(f"  objective: {_number_text(opt.value0)} -> {_number_text(opt.value)} ({opt.n_evaluations} simulations of "
          f"each case, {opt.wall_time_s:.1f} s)")
    print(f"  tuned: M_a = {tuned.admittance.M_a:.6g} kg, B_a = {tuned.admittance.B_a:.6g} N s/m")
    print(f"vrs tune: wrote {out}")
    return 0


def _robust_setup(args: argparse.Namespace, spec: ObjectiveSpec, err):
    """``vrs tune --robust``: the options checked, and the robust problem (:mod:`vrs_symbolic.tune.robust`)."""
    import warnings

    from vrs_symbolic.cli.campaign import read_vary
    from vrs_symbolic.tune.robust import RobustSpec, UncoveredUncertaintyWarning, prepare_robust_tuning

    if len(args.scenario) != 1:
        raise ValueError(f"--robust: expected one --scenario (the campaign's), got {args.scenario}")
    if "method" in (getattr(args, "given_options", None) or ()) and args.method != "cma":
        raise ValueError(f"--method: --robust optimises the exact quantile or bounded fraction of the trials with "
                         f"CMA-ES (no smooth surrogate for ipopt); expected cma, got {args.method!r}")
    if args.seeds:
        raise ValueError(f"--seeds: with --robust each trial's noise seed is drawn from --trial-seed and its index, "
                         f"got --seeds {args.seeds!r}")
    try:
        robust = RobustSpec(vary=read_vary(args.vary), trials=args.trials, campaign_seed=args.trial_seed,
                            quantile=args.quantile, objective=args.robust_objective, threshold_m=args.threshold,
                            duration_s=args.horizon)
    except ValueError as exc:  # the spec's argument names, under their options
        reason = str(exc)
        for name, flag in (("vary: ", "--vary: "), ("trials: ", "--trials: "), ("campaign_seed: ", "--trial-seed: "),
                           ("quantile: ", "--quantile: "), ("objective: ", "--robust-objective: "),
                           ("threshold_m: ", "--threshold: "), ("duration_s: ", "--horizon: ")):
            if reason.startswith(name):
                reason = flag + reason[len(name):]
                break
        raise ValueError(reason) from None
    print(f"vrs tune --robust: {args.scenario[0]}, tuning {args.params} with cma on {robust.describe()} ...", file=err)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UncoveredUncertaintyWarning)
        setup = prepare_robust_tuning(args.scenario[0], args.params, robust=robust, gains=args.gains,
                                      bounds=args.bounds, spec=spec, speed_quantile=args.speed_quantile,
                                      speed_margin=args.speed_margin, omega_r_max=args.omega_r_max)
    for w in caught:
        if issubclass(w.category, UncoveredUncertaintyWarning):
            print(f"vrs tune: warning: {w.message}", file=err)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return setup, "cma"


def run(args: argparse.Namespace) -> int:
    """Run ``vrs tune``: 0 on success, 130 when interrupted (the best gains are written), 2 on bad input."""
    if not args.scenario:
        raise ValueError("no scenario given: pass --scenario NAME at least once (coordinated-motion scenarios, "
                         "e.g. fig9, fig10)")
    params = [p.strip() for p in str(args.params).split(",") if p.strip()]
    if set(params) & set(ADMITTANCE_PARAMS):
        if sorted(params) != sorted(ADMITTANCE_PARAMS):
            raise ValueError(f"--params: the admittance is tuned as M_a,B_a on its own (exact linked simulations), "
                             f"got {args.params!r}")
        # before the simulations: a fifo or device where the file goes is refused
        out = str(output_target(args.out, args.file, name=tuned_file_name(args.scenario[0], admittance=True),
                                suffix=".toml", default_folder=DEFAULT_OUT, command="tune"))
        if args.popsize is not None:
            check_count("--popsize", args.popsize, "tune.popsize")
        return run_admittance(args, out)
    from vrs_symbolic.tune.baseline import BASELINE_PARAMS

    if set(params) & set(BASELINE_PARAMS):
        return run_baseline(args, params)
    if args.w_link_force != defaults_for("tune")["--w-link-force"]:
        raise ValueError(f"--w-link-force: weighs the link force of the admittance tuning only (--params M_a,B_a); "
                         f"it does nothing with --params {args.params}")
    if args.popsize is not None:
        check_count("--popsize", args.popsize, "tune.popsize")
    spec = objective_spec(args)
    check_tuning_budget(max_iter=args.max_iter, time_limit_s=args.time_limit, popsize=args.popsize)  # named as flags
    if args.starts < 0 or not args.start_radius > 0:
        raise ValueError(f"--starts: expected N >= 0 and --start-radius > 0, got {args.starts} and {args.start_radius}")
    out = str(output_target(args.out, args.file, name=tuned_file_name(args.scenario[0]), suffix=".toml",
                            default_folder=DEFAULT_OUT, command="tune"))
    stop = StopRequest()
    err = sys.stderr
    method = args.method
    if args.robust:
        setup, method = _robust_setup(args, spec, err)
    else:
        print(f"vrs tune: preparing {len(args.scenario)} scenario(s), tuning {args.params} with {method} ...", file=err)
        setup = prepare_tuning(args.scenario, args.params, gains=args.gains, seeds=args.seeds, bounds=args.bounds,
                               spec=spec, speed_quantile=args.speed_quantile, speed_margin=args.speed_margin,
                               omega_r_max=args.omega_r_max, backend=args.backend, gradients=STRATEGIES[method].gradients)
    for s in setup.stability:
        print(f"  {s.label}: T = {s.dt:g} s, stability imposed up to v_r = {s.v_max * (1 + s.speed_margin):.4g} m/s"
              f" (peak {s.v_max:.4g} m/s), |omega_r| <= {s.omega_max:.3g} rad/s", file=err)
    robust_context = setup.options.get("robust")
    moved = ", then until the uncertainty set is covered" if robust_context is not None and robust_context.constrained else ""
    print(f"  cases {[c.label for c in setup.cases]}; start (initial gains projected into the stable set{moved}): "
          + ", ".join(f"{k}={v:.4g}" for k, v in setup.gains_dict(setup.theta_start).items())
          + f"; set-up {setup.timings['setup_s']:.1f} s (compile {setup.timings['compile_s']:.1f} s)", file=err)
    heldout = _heldout_cases(args, setup)
    # the gain file's provenance records the command that made it
    command = "vrs tune " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else "vrs tune"
    with interrupt_to_stop(stop, stream=err):
        result = run_tuning(setup, method=method, max_iter=args.max_iter, time_limit_s=args.time_limit,
                            progress=not args.no_progress, stop=stop, sigma0=args.cma_sigma, popsize=args.popsize,
                            seed=args.seed, out=out, heldout=heldout, command=command, n_starts=args.starts,
                            start_radius=args.start_radius, barrier=args.barrier, workers=args.workers,
                            dask=args.dask)
    opt, prov = result.optimization, result.gains.provenance
    print(f"vrs tune: {opt.status}; {opt.iterations} iterations, {opt.n_evaluations} evaluations, "
          f"{opt.wall_time_s:.1f} s", file=err)
    print(f"  objective (optimisation model): {_number_text(opt.value0)} -> {_number_text(opt.value)}")
    print(f"  objective{' of the nominal run' if args.robust else ''} (exact re-simulation): start "
          f"{_number_text(prov.get('objective_start_exact'))}, initial gains "
          f"{_number_text(prov.get('objective_initial_gains_exact'))} -> tuned {_number_text(prov.get('objective_after_exact'))}")
    print("  tuned: " + ", ".join(f"{k} = {v:.6g}" for k, v in setup.gains_dict(opt.x).items()))
    for row in result.exact:
        a, b = row["initial"], row["tuned"]
        print(f"  {row['case']}: mean pos err >5 s {_number_text(a['mean_pos_err_after_5s_m'])} m"
              f"{' (diverged)' if a['diverged'] else ''} with the initial gains -> "
              f"{_number_text(b['mean_pos_err_after_5s_m'])} m{' (diverged)' if b['diverged'] else ''} tuned")
    if result.robust is not None:
        rs = setup.options["robust"].spec
        for key in ("initial", "tuned"):
            o = result.robust["outcomes"][key]
            print(f"  robust, {rs.trials} trials at the scenario's duration, {key} gains: {rs.quantile_label} of the mean "
                  f"pos err >5 s {_number_text(o.quantile(rs.quantile))} m, bounded {o.bounded_fraction:.4g} "
                  f"({int(o.bounded.sum())}/{len(o.bounded)}), {int(o.diverged.sum())} diverged")
        check = result.robust["check"]
        print(f"  uncertainty check of the tuned gains (vrs verify --uncertainty {rs.vary.to_text()} --scenario "
              f"{setup.cases[0].scenario.name}): " + ("covered" if check.ok else "runs out: " + ", ".join(
                  f"{ch} (mismatch {check.channels[ch]['residual_mismatch']:.4g}, tolerated "
                  f"{check.channels[ch]['tolerated_mismatch']:.4g})" for ch in check.runs_out)))
    ver = result.verification
    if ver is not None:
        for region, summary in zip(ver.regions, ver.summaries):
            role = "held-out " if region.label in ver.heldout else ""
            print(f"  vrs verify on the tuned gains, {role}{region.label} ({region.rate_hz:g} Hz, v_r up to "
                  f"{region.vr_max_mps:.4g} m/s, |omega_r| up to {region.omega_r_max_radps:.3g} rad/s): "
                  + ("pass" if summary.ok else "FAIL: " + ", ".join(summary.violated_checks)))
    for r in result.heldout_rows:
        print(f"  held-out {r.case}: mean pos err >5 s {_number_text(r.paper)} m{' (diverged)' if r.paper_diverged else ''}"
              f" with the initial gains -> {_number_text(r.tuned)} m{' (diverged)' if r.tuned_diverged else ''} tuned"
              f"{'' if r.no_worse else '  (worse)'}")
    print(f"vrs tune: wrote {out}")
    if stop.requested and not result.interrupted:  # after the optimiser had finished: not swallowed
        print(f"vrs tune: {stop.reason} after the optimisation had finished; the finished result was written",
              file=err)
        return 143 if "SIGTERM" in stop.reason else 130
    if result.interrupted:
        print("vrs tune: interrupted; the best result so far was written (not re-simulated exactly, not verified)",
              file=err)
        return 143 if "SIGTERM" in stop.reason else 130
    if ver is not None and not ver.ok:
        if args.allow_unverified:
            print(f"vrs tune: warning: the tuned set fails vrs verify ({'; '.join(ver.failed)}); exit 0 as "
                  "--allow-unverified asks", file=err)
        else:
            print(f"vrs tune: the tuned set fails vrs verify: {'; '.join(ver.failed)} (the file was written, its "
                  "provenance says so; --allow-unverified to exit 0)", file=err)
            return 1
    return 0
