"""The ``vrs`` command.

Each sub-command lives in the module that owns it, which provides ``add_arguments(parser)``
and ``run(args) -> int``; this file only dispatches. Exit codes: 0 success, 1 a failed check
(for example ``verify`` finds a violation), 2 bad usage or bad input, with a one-line reason
on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: sub-command -> (module, one-line help)
COMMANDS = {
    "simulate": ("vrs_symbolic.runner", "simulate a scenario; writes metrics.json, trajectory.csv, figures"),
    "reproduce": ("vrs_symbolic.report", "run every scenario of the paper and write reports/"),
    "derive": ("vrs_symbolic.derive", "derive the error model and Lyapunov derivatives; writes derivations/"),
    "verify": ("vrs_symbolic.verify", "check the Lyapunov conditions for a gain set, continuous and at the control rate"),
    "codegen": ("vrs_symbolic.codegen.cli", "generate the C bundle for the module microcontrollers"),
    "tune": ("vrs_symbolic.tune", "tune gains by optimisation over simulated trajectories"),
    "landscape": ("vrs_symbolic.tune.landscape", "the exact metric over a grid of gains: what tuning can reach"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # exit 2 with a one-line reason
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _command_in(argv: list[str]) -> str | None:
    """The sub-command named on the command line (first word that is not an option)."""
    for word in argv:
        if not word.startswith("-"):
            return word
    return None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The ``vrs`` parser. Only the module of the sub-command being run is imported, so a
    problem in one command's module never breaks the others (or ``vrs --help``)."""
    parser = _Parser(prog="vrs", description="vrs-symbolic: virtual-rigid-structure controllers as CasADi expressions")
    from vrs_symbolic import __version__

    parser.add_argument("--version", action="version", version=f"vrs-symbolic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    chosen = _command_in(sys.argv[1:] if argv is None else argv)
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name != chosen:
            continue
        module = importlib.import_module(module_name)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print(f"vrs {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, TypeError, FileNotFoundError) as exc:
        reason = " ".join(str(exc).split())
        print(f"vrs {args.command}: error: {reason}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
