"""``vrs --help`` and ``vrs list`` stay light (issue 23 item 2): they import neither numpy nor casadi.

Timed by ``bench/bench_speed.py`` (as ratios to ``python -c pass``); checked here by what a fresh
interpreter has imported, which does not depend on the machine's load.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from helpers import REPO, checkout_env

PROBE = """
import sys
from vrs_symbolic.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
heavy = sorted(m for m in ("numpy", "casadi", "scipy", "matplotlib") if m in sys.modules)
print("HEAVY:" + ",".join(heavy), file=sys.stderr)
print("MODULES:" + ",".join(sorted(sys.modules)), file=sys.stderr)
"""


@pytest.mark.parametrize("argv", [["--help"], ["list"], ["list", "scenario"], ["list", "gains"]])
def test_light_commands_import_no_numerics(argv):
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, env=checkout_env(),
                          cwd=str(REPO), timeout=120)
    heavy = [line for line in proc.stderr.splitlines() if line.startswith("HEAVY:")]
    assert heavy == ["HEAVY:"], proc.stderr[-2000:]


def test_a_run_without_passages_imports_neither_scipy_nor_the_code_generator(tmp_path):
    """scipy.interpolate (the slot schedule's splines) takes 0.3-1.5 s to import and the code generator
    0.08 s: a run that uses neither does not pay for them."""
    proc = subprocess.run([sys.executable, "-c", PROBE, "simulate", "exp2", "--duration", "1", "--no-plots", "--out",
                           str(tmp_path / "run")], capture_output=True, text=True, env=checkout_env(), cwd=str(REPO),
                          timeout=600)
    modules = next(line for line in proc.stderr.splitlines() if line.startswith("MODULES:"))[8:].split(",")
    assert (tmp_path / "run" / "metrics.json").is_file(), proc.stderr[-2000:]
    assert "scipy" not in modules and "vrs_symbolic.codegen" not in modules


def test_the_listing_finds_the_shipped_files_without_importing_their_packages():
    from vrs_symbolic.catalog import shipped, shipped_folder

    assert "fig10" in shipped("scenario") and "paper" in shipped("gains") and "cross9" in shipped("formation")
    assert (shipped_folder("scenario") / "fig10.toml").is_file()
