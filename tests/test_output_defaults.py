"""Where the commands write (issue 26, output hygiene): under the working folder unless told,
never into the install or the checkout; ``--out`` is a folder everywhere, ``--file`` a file.

Every test here runs in a temporary working folder (``monkeypatch.chdir``): a default that still
pointed into the checkout would show as a file missing there.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from types import SimpleNamespace

import pytest

from vrs_symbolic.files import REPO_ROOT

from helpers import vrs


def _fake_tuning(monkeypatch, written: list[Path]):
    """``vrs tune`` with the set-up and the optimisation replaced: only where it writes is real."""
    import vrs_symbolic.cli.tune as cli_tune

    setup = SimpleNamespace(stability=[], case_names=["fig9"], cases=[SimpleNamespace(label="fig9")],
                            timings={"setup_s": 0.0, "compile_s": 0.0}, theta_start=[1.0],
                            gains_dict=lambda theta: {"K_x": 1.0}, options={})

    def fake_run_tuning(setup_, *, stop, out, **kwargs):
        opt = SimpleNamespace(status="converged", iterations=1, n_evaluations=1, wall_time_s=0.0, value0=1.0,
                              value=0.5, x=[1.0], interrupted=False)
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text("[module]\n")
        written.append(Path(out))
        return SimpleNamespace(optimization=opt, gains=SimpleNamespace(provenance={}), exact=[], heldout_rows=[],
                               interrupted=False, robust=None, verification=None)

    monkeypatch.setattr(cli_tune, "prepare_tuning", lambda *a, **k: setup)
    monkeypatch.setattr(cli_tune, "run_tuning", fake_run_tuning)


def _every_parser():
    from vrs_symbolic.cli_reference import full_parser

    sub = next(a for a in full_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("command", sorted(_every_parser()))
def test_no_default_names_a_place_in_the_checkout_or_the_install(command):
    """A path default is relative (taken from the working folder), never REPO_ROOT/...."""
    parser = _every_parser()[command]
    for action in parser._actions:
        default = action.default
        if isinstance(default, (str, os.PathLike)) and str(default).strip():
            assert not Path(default).is_absolute(), (command, action.option_strings, default)
            assert str(REPO_ROOT) not in str(default), (command, action.option_strings, default)


def test_tune_writes_gains_of_the_working_folder_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    written: list[Path] = []
    _fake_tuning(monkeypatch, written)
    code, out, err = vrs(capsys, "tune", "--scenario", "fig9", "--no-heldout")
    assert code == 0, err
    assert written == [Path("gains") / "tuned-fig9.toml"] and (tmp_path / "gains" / "tuned-fig9.toml").is_file()
    assert "wrote gains/tuned-fig9.toml" in out
    # --out DIR: DIR/tuned-<first scenario>.toml
    assert vrs(capsys, "tune", "--scenario", "fig9", "--no-heldout", "--out", tmp_path / "mine")[0] == 0
    assert written[-1] == tmp_path / "mine" / "tuned-fig9.toml" and written[-1].is_file()
    # --file FILE: that file
    assert vrs(capsys, "tune", "--scenario", "fig9", "--no-heldout", "--file", tmp_path / "x" / "g.toml")[0] == 0
    assert written[-1] == tmp_path / "x" / "g.toml"
    # the old meaning, --out FILE.toml: still the file, with one deprecation line that names --file
    code, _, err = vrs(capsys, "tune", "--scenario", "fig9", "--no-heldout", "--out", tmp_path / "old.toml")
    assert code == 0 and written[-1] == tmp_path / "old.toml"
    warnings = [ln for ln in err.splitlines() if "warning:" in ln]
    assert len(warnings) == 1 and "deprecated" in warnings[0] and f"--file {tmp_path / 'old.toml'}" in warnings[0]


def test_tune_admittance_writes_gains_of_the_working_folder_by_default(tmp_path, monkeypatch, capsys):
    import vrs_symbolic.cli.tune as cli_tune

    monkeypatch.chdir(tmp_path)
    targets = []
    monkeypatch.setattr(cli_tune, "run_admittance", lambda args, out: targets.append(out) or 0)
    assert vrs(capsys, "tune", "--scenario", "exp1", "--params", "M_a,B_a")[0] == 0
    assert vrs(capsys, "tune", "--scenario", "exp1", "--params", "M_a,B_a", "--out", "o")[0] == 0
    assert targets == [str(Path("gains") / "tuned-admittance-exp1.toml"), str(Path("o") / "tuned-admittance-exp1.toml")]


def test_reproduce_writes_reports_of_the_working_folder_by_default(tmp_path, monkeypatch, capsys):
    import vrs_symbolic.cli.reproduce as cli_reproduce

    monkeypatch.chdir(tmp_path)
    called = []

    def fake_reproduce(out, names, **kwargs):
        called.append(Path(out))
        return Path(out) / "REPORT.md"

    monkeypatch.setattr(cli_reproduce, "reproduce", fake_reproduce)
    code, out, _ = vrs(capsys, "reproduce", "--scenario", "fig6")
    assert code == 0 and called == [Path("reports")]  # relative: reports/ of the checkout when run from its root
    assert "-> reports" in out


def test_derive_writes_derivations_of_the_working_folder_by_default(tmp_path, monkeypatch, capsys):
    from vrs_symbolic import cli

    monkeypatch.setattr(cli, "COMMANDS", {"derive": cli.COMMANDS["derive"]})
    monkeypatch.chdir(tmp_path)
    assert vrs(capsys, "derive", "--samples", "50")[0] == 0
    assert (tmp_path / "derivations" / "README.md").is_file()


def test_the_library_writers_default_to_the_working_folder():
    import inspect

    from vrs_symbolic.derive import write_derivations

    assert inspect.signature(write_derivations).parameters["out_dir"].default == "derivations"
    with pytest.raises(TypeError, match="out_dir: expected a folder name, got None"):
        write_derivations(None)


def test_landscape_writes_its_json_into_the_out_folder_or_the_file(tmp_path, monkeypatch, capsys):
    import vrs_symbolic.cli.landscape as cli_landscape
    from vrs_symbolic.tune.landscape import LandscapeResult

    monkeypatch.chdir(tmp_path)
    fake = LandscapeResult.from_json((REPO_ROOT / "reports" / "evidence" / "fig9-landscape.json").read_text())
    monkeypatch.setattr(cli_landscape, "gain_landscape", lambda *a, **k: fake)
    monkeypatch.setattr(cli_landscape, "landscape_markdown", lambda res, target=None, source=None: f"source={source}")
    code, out, _ = vrs(capsys, "landscape", "--scenario", "fig9")
    assert code == 0 and out.strip() == "source=None" and list(tmp_path.iterdir()) == []  # no JSON unless asked
    code, out, _ = vrs(capsys, "landscape", "--scenario", "fig9", "--out", "evidence")
    assert code == 0 and (tmp_path / "evidence" / "fig9-landscape.json").is_file()
    assert out.strip() == f"source={Path('evidence') / 'fig9-landscape.json'}"
    assert vrs(capsys, "landscape", "--scenario", "fig9", "--file", "mine.json")[0] == 0
    assert (tmp_path / "mine.json").is_file()
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "fig9-landscape.json").mkdir()  # a folder where the JSON goes: refused by name
    code, _, err = vrs(capsys, "landscape", "--scenario", "fig9", "--out", "busy")
    assert code == 2 and "--out" in err and "fig9-landscape.json" in err
