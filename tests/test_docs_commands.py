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
