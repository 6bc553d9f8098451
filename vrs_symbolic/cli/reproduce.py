"""``vrs reproduce``: run every scenario, write figures, metrics and ``reports/REPORT.md``."""

from __future__ import annotations

import argparse

from vrs_symbolic.cli.defaults import defaults_for
from vrs_symbolic.cli.outputs import output_folder
from vrs_symbolic.report import reproduce, selected_scenarios

__all__ = ["add_arguments", "run", "DEFAULT_OUT"]

#: ``--out`` when not given: the library's, relative, so taken from the working folder (never the install's folder)
DEFAULT_OUT = defaults_for("reproduce")["--out"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs reproduce``."""
    default = defaults_for("reproduce")
    parser.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                        help=f"output folder (default {DEFAULT_OUT}/ in the working folder: run from the checkout's "
                             "root, the checkout's own)")
    parser.add_argument("--scenario", action="append", metavar="NAME", default=default["--scenario"],
                        help="run only these scenarios (repeatable); default: all")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--workers", type=int, metavar="K", default=default["--workers"],
                        help="worker processes for the figures and the report sections that need none of the "
                             "runs (tuned gains, rate-aware law); default: 2 on a multi-core machine; 1 = all in "
                             "this process")
    parser.add_argument("--no-cache", action="store_true",
                        help="compute everything, and store nothing, instead of reading what an earlier reproduce "
                             "of the same code and inputs computed (the result cache, in the compile cache's "
                             "folder: keyed by every file of the package, the libraries, the compiler, the VRS_* "
                             "environment and the arguments)")


def run(args: argparse.Namespace) -> int:
    """Run ``vrs reproduce``: every (or each named) scenario, then the report."""
    names = selected_scenarios(args.scenario)  # an unknown name fails here, before any output
    out = output_folder(args.out, files=("REPORT.md", "metrics.csv"))
    print(f"vrs reproduce: {len(names)} scenarios -> {out}")
    path = reproduce(out, names, plots=not args.no_plots, log=print, workers=args.workers,
                     cache=not args.no_cache)
    print(f"vrs reproduce: wrote {path}")
    return 0
