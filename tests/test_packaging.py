"""What ships: package data in the wheel, the catalogue, and ``vrs list``."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest

from vrs_symbolic.catalog import KINDS, find_toml, shipped, shipped_folder
from vrs_symbolic.params import REPO_ROOT, ParamError

pytestmark = pytest.mark.filterwarnings("ignore")


def test_shipped_names_and_lookup(tmp_path, monkeypatch):
    assert "paper" in shipped("gains") and "fig10" in shipped("scenario") and "cross9" in shipped("formation")
    assert find_toml("gains", "paper") == shipped_folder("gains") / "paper.toml"
    own = tmp_path / "gains"
    own.mkdir()
    (own / "mine.toml").write_text("[module]\nK_x = 1.0\n")
    monkeypatch.chdir(tmp_path)
    assert find_toml("gains", "mine").resolve() == (own / "mine.toml").resolve()
    assert find_toml("gains", own / "mine.toml") == own / "mine.toml"  # a user file by path
    with pytest.raises(ParamError, match=r"unknown gain set 'nope'.*'mine'.*'paper'"):
        find_toml("gains", "nope")
    with pytest.raises(ValueError, match="not a file"):
        find_toml("scenario", tmp_path)
    with pytest.raises(ValueError, match="kind"):
        find_toml("gain", "paper")


def test_vrs_list(capsys):
    from vrs_symbolic.cli import main

    assert main(["list", "formation"]) == 0
    assert capsys.readouterr().out.split() == shipped("formation")
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(KINDS[k].what in out for k in KINDS)


@pytest.mark.slow
def test_wheel_ships_gains_scenarios_formations_and_templates(tmp_path):
    """A non-editable install must load the paper's gains by name: they must be in the wheel."""
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(REPO_ROOT)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"pip wheel could not build here: {proc.stderr.strip()[-300:]}")
    (wheel,) = tmp_path.glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for kind, package in (("gains", "vrs_symbolic/gains"), ("scenario", "vrs_symbolic/scenarios"),
                          ("formation", "vrs_symbolic/formations")):
        for name in shipped(kind):
            assert f"{package}/{name}.toml" in names, (kind, name)
    assert "vrs_symbolic/scenarios/exp1_path.csv" in names
    assert any(n.startswith("vrs_symbolic/codegen/templates/") for n in names)
    assert "vrs_symbolic/paths/geometry.py" in names and "vrs_symbolic/cli/verify.py" in names
