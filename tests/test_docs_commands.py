"""Every command the docs print with an exit code (``vrs ...  # exit N``) gives that exit code."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import checkout_env

ROOT = Path(__file__).resolve().parent.parent
_EXIT = re.compile(r"^\s*(vrs [^#\n]+?)\s+# exit (\d+)\s*$", re.MULTILINE)


def _documented_exit_codes() -> list[tuple[str, str, int]]:
    found = []
    for page in sorted([*(ROOT / "docs").rglob("*.rst"), ROOT / "README.md"]):
        for m in _EXIT.finditer(page.read_text(encoding="utf-8")):
            found.append((str(page.relative_to(ROOT)), m[1], int(m[2])))
    return found


def test_the_docs_print_exit_codes():
    pages = {page for page, _, _ in _documented_exit_codes()}
    assert "docs/tutorials/stability.rst" in pages


@pytest.mark.slow
@pytest.mark.parametrize(("page", "command", "code"), _documented_exit_codes(),
                         ids=[f"{p}:{c}" for p, c, _ in _documented_exit_codes()])
def test_documented_command_gives_its_exit_code(page, command, code, tmp_path):
    args = [sys.executable, "-m", "vrs_symbolic.cli", *shlex.split(command)[1:]]
    proc = subprocess.run(args, cwd=tmp_path, env=checkout_env(MPLBACKEND="Agg"), capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == code, f"{page}: `{command}` exited {proc.returncode}, the page says {code}\n{proc.stderr[-2000:]}"


_BLOCK = re.compile(r"^( *)\.\. code-block:: (?:bash|console|shell)\n\n((?:\1   .*\n|[ \t]*\n)+)", re.MULTILINE)
_FENCE = re.compile(r"```(?:bash|console|shell)\n(.*?)```", re.DOTALL)


def _shell_commands() -> list[tuple[str, str]]:
    """``(page, command)`` for every ``vrs ...`` line of a shell block of the docs and the README."""
    found = []
    for page in sorted([*(ROOT / "docs").rglob("*.rst"), ROOT / "README.md"]):
        text = page.read_text(encoding="utf-8")
        blocks = [m[2] for m in _BLOCK.finditer(text)] + [m[1] for m in _FENCE.finditer(text)]
        for block in blocks:
            for line in block.replace("\\\n", " ").splitlines():
                for part in re.split(r"&&|;", line.split(" #")[0]):
                    if part.strip().startswith("vrs "):
                        found.append((str(page.relative_to(ROOT)), part.strip()))
    return found


def test_every_command_the_docs_print_parses(capsys):
    """Each ``vrs ...`` line in a shell block of the docs names options the parser has (issue 26:
    ``--out`` became a folder for tune and animate; a page left with an old option fails here)."""
    from vrs_symbolic.cli_reference import full_parser

    commands = _shell_commands()
    assert any(c.startswith("vrs tune ") for _, c in commands) and any(c.startswith("vrs animate ") for _, c in commands)
    parser = full_parser()
    refused = []
    for page, command in commands:
        try:
            parser.parse_args(shlex.split(command)[1:])
        except SystemExit as exc:
            if exc.code:
                refused.append((page, command, capsys.readouterr().err.strip().splitlines()[-1:]))
    assert refused == []
