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
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # exit 2 with a one-line reason
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vrs", description="vrs-symbolic: virtual-rigid-structure controllers as CasADi expressions")
    from vrs_symbolic import __version__

    parser.add_argument("--version", action="version", version=f"vrs-symbolic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            p.set_defaults(_missing=module_name)
            continue
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_missing", None):
        print(f"vrs {args.command}: not available in this build ({args._missing} missing)", file=sys.stderr)
        return 2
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
