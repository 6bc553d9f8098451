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
"""


@pytest.mark.parametrize("argv", [["--help"], ["list"], ["list", "scenario"], ["list", "gains"]])
def test_light_commands_import_no_numerics(argv):
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, env=checkout_env(),
                          cwd=str(REPO), timeout=120)
    heavy = [line for line in proc.stderr.splitlines() if line.startswith("HEAVY:")]
    assert heavy == ["HEAVY:"], proc.stderr[-2000:]


def test_the_listing_finds_the_shipped_files_without_importing_their_packages():
    from vrs_symbolic.catalog import shipped, shipped_folder

    assert "fig10" in shipped("scenario") and "paper" in shipped("gains") and "cross9" in shipped("formation")
    assert (shipped_folder("scenario") / "fig10.toml").is_file()
