"""The ``vrs list`` command: the gain sets, scenarios and formations that ship (package data)."""

from __future__ import annotations

import argparse

from vrs_symbolic.catalog import KINDS, describe_shipped, shipped

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``vrs list`` to ``parser``."""
    parser.add_argument("kind", nargs="?", choices=sorted([*KINDS, "limits"]),
                        help="list only this kind, one name per line (default: everything, with folders); limits: "
                             "every numeric bound of the CLI and the API (vrs_symbolic/limits.py)")


def run(args: argparse.Namespace) -> int:
    """Print what ships; names load by name from any folder (``--gains NAME``, ``vrs simulate NAME``)."""
    if args.kind == "limits":
        from vrs_symbolic.limits import describe_limits

        print(describe_limits())
        return 0
    print("\n".join(shipped(args.kind)) if args.kind else describe_shipped())
    return 0
