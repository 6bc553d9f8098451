"""The whole ``vrs`` parser, every sub-command with its options: what the CLI reference page shows.

:func:`vrs_symbolic.cli.build_parser` imports only the module of the command being run; the
documentation needs them all (``docs/cli.rst``, sphinx-argparse).
"""

from __future__ import annotations

import argparse
import re

_RST_SPECIAL = (re.compile(r"([|*`])"), re.compile(r"(\w)_(?=\W|$)"))


def _as_rst_text(text: str | None) -> str | None:
    """Help text as literal reStructuredText: ``|e_x|`` or ``vrs_`` are not markup there."""
    if not text:
        return text
    text = _RST_SPECIAL[0].sub(r"\\\1", text)
    return _RST_SPECIAL[1].sub(r"\1\\_", text)


def full_parser() -> argparse.ArgumentParser:
    """The ``vrs`` parser with the options of every sub-command."""
    from vrs_symbolic.cli import COMMANDS, build_parser

    parser = build_parser(["--help"])
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, (module_name, _) in COMMANDS.items():
        import importlib

        importlib.import_module(module_name).add_arguments(sub.choices[name])
    for p in (parser, *sub.choices.values()):
        p.description = _as_rst_text(p.description)
        for action in p._actions:
            if action.help not in (None, argparse.SUPPRESS):
                action.help = _as_rst_text(action.help)
    for choice in sub._choices_actions:
        choice.help = _as_rst_text(choice.help)
    return parser
