"""``vrs plan``: the slot schedule of a scenario's formation through its narrow passages."""

from __future__ import annotations

import argparse
import json
import sys

from vrs_symbolic.cli.defaults import defaults_for
from vrs_symbolic.cli.outputs import output_file, output_target

__all__ = ["add_arguments", "run", "schedule_file_name"]


def schedule_file_name(scenario: str) -> str:
    """The schedule's name in the ``--out`` folder: ``<scenario>-slots.toml`` (the scenario's name,
    or the stem of its .toml or .csv file)."""
    from pathlib import Path

    from vrs_symbolic.tune.evaluate import safe_key

    stem = Path(scenario).stem if Path(scenario).suffix in (".toml", ".csv") else scenario
    return f"{safe_key(stem)}-slots.toml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs plan``."""
    default = defaults_for("plan")
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario name or .toml with [[passage]] tables (or a csv "
                        "path with widths)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="folder of the slot schedule, written as DIR/<scenario>-slots.toml (default: the working "
                             "folder)")
    parser.add_argument("--file", metavar="FILE.toml", default=None, help="write the slot schedule to this file instead")
    parser.add_argument("--evidence", metavar="FILE.json", default=None,
                        help="where the planner's answer goes (default: next to the schedule, its name with "
                             ".plan.json for .toml)")
    parser.add_argument("--path", metavar="FILE.csv", default=None,
                        help="waypoint CSV with width columns (width_m, or w_tr_right_m and w_tr_left_m) instead of "
                             "the scenario's path and passages")
    parser.add_argument("--scale", type=float, default=1.0, help="with --path: factor on coordinates and widths")
    parser.add_argument("--closed", action="store_true", help="with --path: the path is a loop")
    parser.add_argument("--gains", metavar="NAME|FILE.toml", default=None, help="gain set (default: the scenario's)")
    parser.add_argument("--formation", metavar="NAME|FILE.toml", default=None, help="formation (default: the scenario's)")
    parser.add_argument("--export-c", metavar="DIR", default=None,
                        help="also write the C of the schedule interpolation (scheduled_slot_k<K>.c and the schedule "
                             "data) into DIR and check its parity against the CasADi Function")
    parser.add_argument("--margin", type=float, default=default["--margin"],
                        help=f"clearance between a footprint and a wall, m (default {default['--margin']:g})")
    parser.add_argument("--station-ds", type=float, default=default["--station-ds"],
                        help=f"spacing of the planner's stations, m (default {default['--station-ds']:g})")
    parser.add_argument("--transition", type=float, default=default["--transition"],
                        help=f"length over which the shape changes, m (default {default['--transition']:g})")


def run(args: argparse.Namespace) -> int:
    """Run ``vrs plan``: write the schedule (exit 0) or the reason it is infeasible (exit 1)."""
    from vrs_symbolic.params import atomic_write_text
    from vrs_symbolic.schedule.planner import PlannerSettings
    from vrs_symbolic.sim.scenario_plan import plan_scenario

    out = output_target(args.out, args.file, name=schedule_file_name(args.scenario), suffix=".toml",
                        default_folder=".", command="plan")
    evidence = output_file(args.evidence if args.evidence is not None else out.with_suffix(".plan.json"), "--evidence",
                           suffix=".json")
    c_dir = None
    if args.export_c is not None:
        from vrs_symbolic.cli.outputs import output_folder

        c_dir = output_folder(args.export_c, "--export-c")
    settings = PlannerSettings(margin_m=args.margin, station_ds_m=args.station_ds, transition_m=args.transition)
    path = corridor = None
    if args.path is not None:
        from vrs_symbolic.paths import Path
        from vrs_symbolic.paths.io import read_corridor

        path = Path.from_csv(args.path, scale=args.scale, closed=args.closed)
        corridor = read_corridor(args.path, scale=args.scale, closed=args.closed)
        if corridor is None:
            raise ValueError(f"--path: {args.path} has no width column (width_m, or w_tr_right_m and w_tr_left_m)")
    elif args.scale != 1.0 or args.closed:
        raise ValueError("--scale and --closed apply to --path only")
    result, _ = plan_scenario(args.scenario, gains=args.gains, path=path, formation=args.formation, corridor=corridor,
                              settings=settings)
    atomic_write_text(evidence, json.dumps(result.evidence(), indent=2) + "\n")
    if not result.feasible:
        print(f"vrs plan: infeasible: {result.message} (evidence: {evidence})", file=sys.stderr)
        return 1
    result.schedule.save(out)
    print(f"{result.message} -> {out}")
    if result.warning:
        print(f"vrs plan: warning: {result.warning}", file=sys.stderr)
    if args.export_c is not None and result.schedule.windows:
        from vrs_symbolic.codegen.schedule_export import export_schedule_c, schedule_parity

        files = export_schedule_c(result.schedule, c_dir)
        worst = schedule_parity(result.schedule, c_dir)
        print(f"wrote {len(files)} C files to {c_dir}; max |C - CasADi| = {worst:.3g}")
        if worst > 1e-12:
            print(f"vrs plan: the generated C differs from the CasADi Function by {worst:.3g}", file=sys.stderr)
            return 1
    return 0
