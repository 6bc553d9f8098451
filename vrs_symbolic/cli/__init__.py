"""The ``vrs`` command.

Each sub-command has its own module (``vrs_symbolic/cli/<command>.py``) providing
``add_arguments(parser)`` and ``run(args) -> int``; the library modules it calls know nothing of
the command line. Defaults shared with the library are read from it (:mod:`.defaults`). This
file only dispatches. Exit codes: 0 success, 1 a failed check (for example ``verify`` finds a
violation), 2 bad usage or bad input, with a one-line reason on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: sub-command -> (module, one-line help)
COMMANDS = {
    "simulate": ("vrs_symbolic.cli.simulate", "simulate a scenario; writes metrics.json, trajectory.csv, figures"),
    "reproduce": ("vrs_symbolic.cli.reproduce", "run every scenario of the paper and write reports/"),
    "derive": ("vrs_symbolic.cli.derive", "derive the error model and Lyapunov derivatives; writes derivations/"),
    "verify": ("vrs_symbolic.cli.verify", "check the Lyapunov conditions for a gain set, continuous and at the control rate"),
    "codegen": ("vrs_symbolic.cli.codegen", "generate the C bundle for the module microcontrollers"),
    "tune": ("vrs_symbolic.cli.tune", "tune gains by optimisation over simulated trajectories"),
    "landscape": ("vrs_symbolic.cli.landscape", "the exact metric over a grid of gains: what tuning can reach"),
    "campaign": ("vrs_symbolic.cli.campaign", "robustness campaign: many trials under drawn variations, with intervals"),
    "list": ("vrs_symbolic.cli.list", "list the gain sets, scenarios and formations that ship"),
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
    """The ``vrs`` parser.

    Only the module of the sub-command being run is imported, so a problem in one command's
    module never breaks the others (or ``vrs --help``).

    Parameters
    ----------
    argv : list of str, optional
        The command line without the program name (default ``sys.argv[1:]``); only used to
        find the sub-command.
    """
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


def _given(flag: str, argv: list[str]) -> bool:
    return any(word == flag or word.startswith(flag + "=") for word in argv)


def _reason(exc: BaseException, command: str, argv: list[str]) -> str:
    """One line of the error; where the library named its argument and the user gave the
    option that sets it, the option is named instead (``settle_s: ...`` -> ``--settle: ...``).

    An option not on the command line is not named: the value then came from elsewhere (a
    scenario's own gain set, say), and the argument's name is the truthful one.
    """
    from vrs_symbolic.cli.defaults import argument_flags

    reason = " ".join(str(exc).split())
    argument, colon, rest = reason.partition(":")
    flag = argument_flags(command).get(argument) if colon else None
    return f"{flag}:{rest}" if flag and _given(flag, argv) else reason


def main(argv: list[str] | None = None) -> int:
    """Run ``vrs``; returns the exit code (usage errors raise SystemExit(2) from argparse)."""
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print(f"vrs {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, TypeError, FileNotFoundError) as exc:
        reason = _reason(exc, args.command, sys.argv[1:] if argv is None else argv)
        print(f"vrs {args.command}: error: {reason}", file=sys.stderr)
        return 2
