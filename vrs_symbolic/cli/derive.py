"""``vrs derive``: regenerate ``derivations/`` and print each item's deviation from its closed form."""

from __future__ import annotations

import argparse

from vrs_symbolic.cli.defaults import defaults_for
from vrs_symbolic.cli.outputs import output_folder
from vrs_symbolic.derive import derivation_items, deviation_bound, write_derivations

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs derive``."""
    default = defaults_for("derive")
    parser.add_argument("--out", metavar="DIR", default=default["--out"],
                        help=f"output folder (default {default['--out']}/ in the working folder: run from the checkout's root, "
                             "the checkout's own)")
    parser.add_argument("--samples", type=int, default=default["--samples"],
                        help=f"random samples per item for the deviation check (default {default['--samples']})")
    parser.add_argument("--seed", type=int, default=default["--seed"], help="sampling seed (default fixed)")


def run(args: argparse.Namespace) -> int:
    """Run ``vrs derive``: write the derivation documents and print the deviations."""
    output_folder(args.out, files=("README.md",))  # before the derivation work
    items = derivation_items(args.seed, args.samples)  # refuses --samples < 1 (n_samples)
    paths = write_derivations(args.out, items=items)
    for item in items:
        print(f"{item.key:16s} {item.equations:34s} max |derived - closed form| = {deviation_bound(item.max_abs_dev)}")
    print(f"wrote {len(paths)} files to {paths[-1].parent}")
    return 0
