"""``vrs simulate``: one scenario, written as ``metrics.json``, ``trajectory.csv`` and figures."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path as FsPath

from vrs_symbolic.cli.defaults import defaults_for
from vrs_symbolic.cli.outputs import output_folder
from vrs_symbolic.runner import write_outputs
from vrs_symbolic.sim import plan_run, run_plan

__all__ = ["add_arguments", "run"]

#: the files of a run folder (vrs_symbolic.runner.write_outputs), checked before the run
RUN_FILES = ("metrics.json", "trajectory.csv", "path.csv")
#: the figures the one-line summary shows
SUMMARY_KEYS = ("mean_pos_err_after_5s_m", "max_pos_err_after_5s_m", "vrs_mean_cross_track_after_5s_m",
                "vrs_max_cross_track_m", "steering_total_variation_rad", "link_force_rms_n", "diverged", "wall_time_s")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs simulate``."""
    default = defaults_for("simulate")
    parser.add_argument("scenario", help="scenario name (see vrs_symbolic/scenarios) or a scenario TOML file")
    parser.add_argument("--path", metavar="FILE.csv", default=default["--path"],
                        help="run the scenario's controller on this waypoint path instead")
    parser.add_argument("--scale", type=float, default=default["--scale"],
                        help=f"scale factor for --path coordinates (default {default['--scale']:g})")
    parser.add_argument("--closed", action="store_true", help="treat --path as a closed loop")
    parser.add_argument("--gains", metavar="FILE.toml", default=default["--gains"],
                        help="gain set (name in gains/ or a TOML file); default: the scenario's")
    parser.add_argument("--formation", metavar="NAME|FILE.toml", default=default["--formation"],
                        help="formation to use instead of the scenario's")
    parser.add_argument("--seed", type=int, default=default["--seed"], help="noise seed (default: the scenario's)")
    parser.add_argument("--rate", type=float, metavar="HZ", default=default["--rate"],
                        help="control rate (default: the scenario's)")
    parser.add_argument("--plant-rate", type=float, metavar="HZ", default=default["--plant-rate"],
                        help="plant integration rate, a whole multiple of the control rate (default: the scenario's "
                             "plant_rate_hz; 1000 is the reference mode)")
    parser.add_argument("--duration", type=float, metavar="S", default=default["--duration"],
                        help="simulated time bound (default: the scenario's; with --path, until the end of the "
                             "path, one lap if --closed: 1.5 x length / speed + 20 s, at most 3600 s)")
    parser.add_argument("--links", choices=("on", "off"), default=default["--links"],
                        help="simulate the formation's physical links (default: on where the formation has links)")
    parser.add_argument("--admittance", choices=("on", "off"), default=default["--admittance"],
                        help="admittance eqs (9)-(10) on the sensed link forces (default: the gain set's)")
    parser.add_argument("--law", choices=("vrs_asmc", "individual_pid", "nmpc"), default=default["--law"],
                        help="module controller instead of the scenario's: vrs_asmc (the paper's eqs (21)-(27)), "
                             "individual_pid (ref. [4] reconstructed) or nmpc (a per-module tracking NMPC over the "
                             "same model, weights and horizon from the gain set's [nmpc]); metrics.json config.readings.controller")
    parser.add_argument("--out", metavar="DIR", default="out", help="output folder (default ./out)")
    parser.add_argument("--campaign", metavar="DIR", default=None,
                        help="replay a trial of the campaign in DIR exactly (with --trial)")
    parser.add_argument("--trial", type=int, metavar="K", default=None, help="the campaign trial to replay")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--controller", choices=("casadi", "c"), default="casadi",
                        help="module controllers: the CasADi Functions (default) or the generated C (software in the "
                             "loop: the bundle of vrs codegen, built once and cached; metrics.json config.controller)")
    parser.add_argument("--precision", choices=("double", "float"), default=None,
                        help="with --controller c: the C bundle's casadi_real (default double)")


def run(args: argparse.Namespace) -> int:
    """Run ``vrs simulate``: simulate, write the outputs, print a one-line summary."""
    from vrs_symbolic.paths import Path

    for name in ("scale", "rate", "plant_rate", "duration"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"--{name.replace('_', '-')}: expected a positive number, got {value!r}")
    if (args.campaign is None) != (args.trial is None):
        raise ValueError("--campaign and --trial go together")
    if args.campaign is not None:
        return _replay(args)
    if args.path is None:
        if args.scale != defaults_for("simulate")["--scale"] or args.closed:
            raise ValueError("--scale and --closed apply to --path only; pass --path FILE.csv with them")
    out = output_folder(args.out, files=RUN_FILES)
    if args.path and not FsPath(args.path).is_file():
        raise ValueError(f"--path: {args.path!r} is {'not a file' if FsPath(args.path).exists() else 'not found'} "
                         "(expected a waypoint .csv file)")
    path = Path.from_csv(args.path, scale=args.scale, closed=args.closed) if args.path else None
    corridor = None
    if args.path:  # issue 21: the file's width columns (width_m, or w_tr_right_m and w_tr_left_m) are the corridor
        from vrs_symbolic.paths.io import read_corridor

        corridor = read_corridor(args.path, scale=args.scale, closed=args.closed)
    switch = {"on": True, "off": False, None: None}
    _refuse_no_op_switches(args, switch)
    controller = getattr(args, "controller", "casadi")
    if controller == "casadi" and getattr(args, "precision", None) is None:
        label = "casadi"  # without importing the code generator (0.08 s of every run, issue 23)
    else:
        from vrs_symbolic.codegen.sil import controller_label

        label = controller_label(controller, getattr(args, "precision", None))
    t0 = time.perf_counter()
    plan = plan_run(args.scenario, gains=args.gains, path=path, formation=args.formation, seed=args.seed,
                    control_rate_hz=args.rate, plant_rate_hz=args.plant_rate, duration_s=args.duration,
                    links=switch[args.links], admittance=switch[args.admittance], corridor=corridor, law=args.law)
    # software in the loop: the generated C of the plan's law (the scenario's, with the gain set's switches)
    sil = {} if controller == "casadi" else {"module_loop": "python",
                                             "module_step": _c_controller(plan, label.split("-", 1)[1])}
    result = run_plan(plan, **sil)
    result.wall_time_s = time.perf_counter() - t0
    result.extra["controller"] = label
    metrics = write_outputs(result, out, plots=not args.no_plots)
    summary = ", ".join(f"{k}={metrics[k]:.4g}" if isinstance(metrics[k], float) else f"{k}={metrics[k]}"
                        for k in SUMMARY_KEYS)
    print(f"{metrics['scenario']}: {summary} -> {args.out}")
    for warning in metrics["run_warnings"]:
        print(f"vrs simulate: warning: {warning}", file=sys.stderr)
    if path is not None and not metrics["vrs_reached_end"] and not metrics["diverged"]:
        print(f"vrs simulate: note: the VRS did not reach the end of {args.path} in {metrics['duration_s']:.4g} s "
              f"(pass a longer --duration)", file=sys.stderr)
    return 0


def _refuse_no_op_switches(args: argparse.Namespace, switch: dict) -> None:
    """``--links on`` without links, ``--admittance`` on a run without links: they would do nothing."""
    if args.links is None and args.admittance is None:
        return
    import warnings

    from vrs_symbolic.sim import links_active, plan_loop

    with warnings.catch_warnings():  # simulate() gives the same warnings once, below
        warnings.simplefilter("ignore")
        plan = plan_loop(args.scenario, gains=args.gains, formation=args.formation)
    sc, fm = plan.scenario, plan.formation
    n_links = 0 if fm is None else fm.n_links
    where = "the scenario has no formation" if fm is None else f"formation {fm.name!r} has no links"
    if args.links == "on" and n_links == 0:
        raise ValueError(f"--links: on, but {where}; the run would be unlinked all the same")
    if args.admittance is not None and not links_active(sc, fm, switch[args.links]):
        reason = "--links off" if args.links == "off" or n_links else where
        raise ValueError(f"--admittance: acts on the sensed link forces, but this run has no links ({reason}); it "
                         "would do nothing")


def _c_controller(plan, precision: str):
    """The generated C module_step for the run plan's law options (the scenario's, with the gain set's switches)."""
    from vrs_symbolic.codegen.sil import c_module_step
    from vrs_symbolic.sim import law_options

    options = plan.law_options if plan.law_options is not None else law_options(plan.scenario, plan.gains)
    return c_module_step(options, precision)


def _replay(args: argparse.Namespace) -> int:
    """``--campaign DIR --trial K``: the trial's run, compared with its row of trials.csv (exit 1 if it differs)."""
    from vrs_symbolic.campaign.replay import replay_trial

    others = [f"--{n.replace('_', '-')}" for n in ("path", "gains", "formation", "seed", "rate", "plant_rate", "duration",
                                                   "links", "admittance", "law") if getattr(args, n) is not None]
    if others:
        raise ValueError(f"--campaign: a replay takes its settings from the campaign, got {', '.join(others)}")
    out = output_folder(args.out, files=RUN_FILES)
    rep = replay_trial(args.campaign, args.trial, scenario=args.scenario)
    write_outputs(rep.result, out, plots=not args.no_plots)
    m = rep.metrics
    head = (f"{m['scenario']} trial {args.trial}: max_pos_err_after_5s_m={m['max_pos_err_after_5s_m']}, "
            f"mean_pos_err_after_5s_m={m['mean_pos_err_after_5s_m']}, diverged={m['diverged']} -> {args.out}")
    if rep.recorded is None:
        print(f"{head}; not in trials.csv yet")
        return 0
    if rep.mismatches:
        print(f"{head}; DIFFERS from trials.csv: " + "; ".join(rep.mismatches))
        return 1
    print(f"{head}; identical to its row of trials.csv")
    return 0
