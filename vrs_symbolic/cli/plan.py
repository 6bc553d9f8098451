"""``vrs plan``: the slot schedule of a scenario's formation through its narrow passages."""

from __future__ import annotations

import argparse
import json
import sys

from vrs_symbolic.cli.defaults import defaults_for
from vrs_symbolic.cli.outputs import output_file

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs plan``."""
    default = defaults_for("plan")
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario name or .toml with [[passage]] tables (or a csv "
                        "path with widths)")
    parser.add_argument("--out", metavar="FILE.toml", required=True, help="the slot schedule to write")
    parser.add_argument("--evidence", metavar="FILE.json", default=None,
                        help="where the planner's answer goes (default: FILE.plan.json next to --out)")
    parser.add_argument("--gains", metavar="NAME|FILE.toml", default=None, help="gain set (default: the scenario's)")
    parser.add_argument("--formation", metavar="NAME|FILE.toml", default=None, help="formation (default: the scenario's)")
    parser.add_argument("--margin", type=float, default=default["--margin"],
                        help=f"clearance between a footprint and a wall, m (default {default['--margin']:g})")
    parser.add_argument("--station-ds", type=float, default=default["--station-ds"],
                        help=f"spacing of the planner's stations, m (default {default['--station-ds']:g})")
    parser.add_argument("--transition", type=float, default=default["--transition"],
                        help=f"length over which the shape changes, m (default {default['--transition']:g})")


def run(args: argparse.Namespace) -> int:
    """Run ``vrs plan``: write the schedule (exit 0) or the reason it is infeasible (exit 1)."""
    from vrs_symbolic.params import atomic_write_text
    from vrs_symbolic.schedule.planner import PlannerSettings, plan_scenario

    out = output_file(args.out, "--out", suffix=".toml")
    evidence = output_file(args.evidence if args.evidence is not None else out.with_suffix(".plan.json"), "--evidence",
                           suffix=".json")
    settings = PlannerSettings(margin_m=args.margin, station_ds_m=args.station_ds, transition_m=args.transition)
    result, _ = plan_scenario(args.scenario, gains=args.gains, formation=args.formation, settings=settings)
    atomic_write_text(evidence, json.dumps(result.evidence(), indent=2) + "\n")
    if not result.feasible:
        print(f"vrs plan: infeasible: {result.message} (evidence: {evidence})", file=sys.stderr)
        return 1
    result.schedule.save(out)
    print(f"{result.message} -> {out}")
    return 0
