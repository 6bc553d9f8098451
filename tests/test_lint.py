"""``ruff check`` (configured in pyproject.toml) finds nothing in the package, the tests, bench/ and examples/."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _ruff_command():
    if shutil.which("ruff"):
        return ["ruff"]
    try:
        import ruff  # noqa: F401  (the wheel ships the binary; `python -m ruff` runs it)
    except ImportError:
        return None
    return [sys.executable, "-m", "ruff"]


def test_ruff_check_is_clean():
    command = _ruff_command()
    if command is None:
        pytest.skip("ruff not installed (pip install -e '.[test]')")
    proc = subprocess.run([*command, "check", "--no-cache", "--output-format", "concise",
                           "vrs_symbolic", "tests", "bench", "examples"],
                          capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 0, f"ruff check found problems:\n{proc.stdout[-4000:]}{proc.stderr[-2000:]}"


def test_ruff_check_reports_a_finding(tmp_path):
    # the check above can fail: the same configuration flags an unused import
    command = _ruff_command()
    if command is None:
        pytest.skip("ruff not installed (pip install -e '.[test]')")
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n")
    proc = subprocess.run([*command, "check", "--no-cache", "--config", str(ROOT / "pyproject.toml"), str(bad)],
                          capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 1 and "F401" in proc.stdout, proc.stdout + proc.stderr


#: No module of the package is longer than this (issue 22, item 4: one job per file).
MAX_MODULE_LINES = 600
#: Modules still over the limit; the set may only shrink (a module that is short enough must leave
#: it, so the list stays exact). Empty: none is over.
OVER_THE_LIMIT: frozenset[str] = frozenset()


def test_no_module_over_the_line_limit():
    lengths = {path.relative_to(ROOT).as_posix(): len(path.read_text(encoding="utf-8").splitlines())
               for path in sorted((ROOT / "vrs_symbolic").rglob("*.py"))}
    over = {name for name, n in lengths.items() if n > MAX_MODULE_LINES}
    new = sorted(over - OVER_THE_LIMIT)
    assert not new, f"module(s) over {MAX_MODULE_LINES} lines: {[(n, lengths[n]) for n in new]}; split by job"
    gone = sorted(OVER_THE_LIMIT - over)
    assert not gone, f"module(s) now within {MAX_MODULE_LINES} lines, remove them from OVER_THE_LIMIT: {gone}"
