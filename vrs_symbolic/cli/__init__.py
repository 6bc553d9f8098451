"""The ``vrs`` command.

Each sub-command has its own module (``vrs_symbolic/cli/<command>.py``) providing
``add_arguments(parser)`` and ``run(args) -> int``; the library modules it calls know nothing of
the command line. Defaults shared with the library are read from it (:mod:`.defaults`). This
file only dispatches. Exit codes: 0 success, 1 a failed check (for example ``verify`` finds a
violation), 2 bad usage or bad input, with a one-line reason on stderr; 130 Ctrl-C, 143
SIGTERM (handled alike); 3 an internal error (see :func:`main`).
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
    "animate": ("vrs_symbolic.cli.animate", "animated GIF of a run folder: path, VRS, slots, modules, links"),
    "plan": ("vrs_symbolic.cli.plan", "plan the formation's change of shape through the narrow passages of a scenario"),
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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is (like Ctrl-C) so that clean-up code runs."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated


#: what is caught as bad input or an unusable environment (exit 2); anything else is a bug
INPUT_ERRORS = (ValueError, TypeError, OSError, OverflowError, MemoryError, RecursionError)


def main(argv: list[str] | None = None) -> int:
    """Run ``vrs``; returns the exit code (usage errors raise SystemExit(2) from argparse).

    0 success; 1 a failed check; 2 bad usage, bad input or an output that cannot be written
    (a one-line reason on stderr); 130 on Ctrl-C and 143 on SIGTERM (both clean up the same
    way); 3 an internal error (one line; ``VRS_TRACEBACK=1`` shows the traceback).
    """
    import signal
    import threading
    import warnings

    previous = None
    if threading.current_thread() is threading.main_thread():  # first: the imports below take a while
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    showwarning = warnings.showwarning
    try:
        return _run_command(argv)
    finally:
        warnings.showwarning = showwarning
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run_command(argv: list[str] | None) -> int:
    import os
    import warnings

    command = _command_in(sys.argv[1:] if argv is None else argv) or ""
    try:
        parser = build_parser(argv)
        args = parser.parse_args(argv)
        command = args.command

        def one_line_warning(message, category, filename, lineno, file=None, line=None):
            print(f"vrs {command}: warning: {_cut(' '.join(str(message).split()))}", file=sys.stderr)

        warnings.showwarning = one_line_warning
        return int(args._run(args) or 0)
    except Terminated:
        print(f"vrs {command}: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"vrs {command}: interrupted", file=sys.stderr)
        return 130
    except INPUT_ERRORS as exc:
        try:
            reason = _reason(exc, command, sys.argv[1:] if argv is None else argv) or type(exc).__name__
        except Exception:  # no option table for this command: the library's own words
            reason = " ".join(str(exc).split()) or type(exc).__name__
        if isinstance(exc, MemoryError):
            reason = f"out of memory ({reason}); a bound on the input size is missing"
        print(f"vrs {command}: error: {_cut(reason)}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: one line, not a traceback that reads like bad input
        if os.environ.get("VRS_TRACEBACK"):
            raise
        print(f"vrs {command}: internal error: {type(exc).__name__}: {_cut(' '.join(str(exc).split()))} "
              "(set VRS_TRACEBACK=1 for the traceback)", file=sys.stderr)
        return 3


def _cut(text: str, limit: int = 500) -> str:
    """One line of at most about ``limit`` characters (a reason never floods the terminal)."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"
