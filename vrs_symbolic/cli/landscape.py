"""``vrs landscape``: the exact figure of merit over a grid of gains -- what tuning *can* reach.

::

    vrs landscape --scenario fig9 --params K_x,K_y,K_th --points 12 --out reports/evidence  # fig9-landscape.json

The method is :func:`vrs_symbolic.tune.landscape.gain_landscape`; this module maps the options
onto its arguments and prints :func:`~vrs_symbolic.tune.landscape.landscape_markdown`.
"""

from __future__ import annotations

import argparse
import math

from vrs_symbolic.cli.defaults import add_executor_arguments, defaults_for
from vrs_symbolic.cli.outputs import output_target
from vrs_symbolic.limits import LIMITS, check_count
from vrs_symbolic.params import atomic_write_text
from vrs_symbolic.tune.landscape import gain_landscape, landscape_markdown

__all__ = ["add_arguments", "run", "landscape_file_name"]


def landscape_file_name(scenario: str) -> str:
    """The JSON's name in the ``--out`` folder: ``<scenario>-landscape.json``."""
    from vrs_symbolic.tune.evaluate import safe_key

    return f"{safe_key(scenario)}-landscape.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs landscape``."""
    default = defaults_for("landscape")
    parser.add_argument("--scenario", required=True, metavar="NAME", help="coordinated-motion scenario or held-out case")
    parser.add_argument("--params", default=default["--params"], metavar="NAMES",
                        help=f"gains that vary (default {default['--params']})")
    parser.add_argument("--gains", default=default["--gains"], metavar="FILE", help="base gains (default: the scenario's)")
    parser.add_argument("--points", type=int, default=default["--points"], metavar="N",
                        help=f"grid values per gain (default {default['--points']})")
    parser.add_argument("--span", type=float, default=default["--span"], metavar="F",
                        help=f"grid over [base/F, base*F] (default {default['--span']:g})")
    parser.add_argument("--bounds", default=default["--bounds"], metavar="SPEC", help="as vrs tune --bounds")
    parser.add_argument("--refine-evals", type=int, default=default["--refine-evals"], metavar="N",
                        help=f"exact simulations per local CMA-ES search (default {default['--refine-evals']}; 0: none)")
    parser.add_argument("--refine-starts", type=int, default=default["--refine-starts"], metavar="N",
                        help=f"local searches per variant, from the best grid points (default {default['--refine-starts']})")
    parser.add_argument("--scan-points", type=int, default=default["--scan-points"], metavar="N",
                        help="points per one-gain scan through the best feasible point "
                             f"(default {default['--scan-points']}; 0: none)")
    parser.add_argument("--scan-step", type=float, default=default["--scan-step"], metavar="R",
                        help=f"relative scan step (default {default['--scan-step']:g})")
    parser.add_argument("--metric", default=default["--metric"],
                        help=f"metrics.json key to minimise (default {default['--metric']})")
    parser.add_argument("--target", type=float, default=default["--target"], metavar="V",
                        help="report whether the metric reaches V")
    add_executor_arguments(parser, default, runs="the simulations", workers_default="the CPUs")
    parser.add_argument("--seed", type=int, default=default["--seed"], help=f"CMA-ES seed (default {default['--seed']})")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="also write the result as JSON, DIR/<scenario>-landscape.json (the name REPORT.md "
                             "reads from reports/evidence/)")
    parser.add_argument("--file", default=None, metavar="FILE.json", help="write the JSON to this file instead")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    """Run ``vrs landscape``; prints the summary table."""
    out = None  # no JSON unless --out or --file
    if args.out is not None or args.file is not None:
        out = str(output_target(args.out, args.file, name=landscape_file_name(args.scenario), suffix=".json",
                                default_folder=".", command="landscape"))
    # below 2 the library's own message; above, the bound of one gain's values and of the whole grid
    points = args.points if args.points < 2 else check_count("--points", args.points, "landscape.points")
    n_gains = len([p for p in str(args.params).split(",") if p.strip()])
    grid = LIMITS["landscape.grid_points"]
    if n_gains and points >= 2 and points ** n_gains > grid.maximum:
        raise ValueError(f"--points: {points} values for each of {n_gains} gains is a grid of {points ** n_gains} points, "
                         f"outside {grid.text()} (vrs list limits)")
    if args.target is not None and not math.isfinite(args.target):
        raise ValueError(f"--target: expected a finite number, got {args.target!r}")
    res = gain_landscape(args.scenario, args.params, gains=args.gains, points=args.points, span=args.span,
                         bounds=args.bounds, refine_evals=args.refine_evals, refine_starts=args.refine_starts,
                         scan_points=args.scan_points, scan_step=args.scan_step, metric=args.metric,
                         workers=args.workers, dask=args.dask, seed=args.seed, progress=not args.no_progress)
    if args.target is not None:
        res.settings["target"] = float(args.target)
    if out:
        atomic_write_text(out, res.to_json())
    print(landscape_markdown(res, target=args.target, source=out))
    return 0
