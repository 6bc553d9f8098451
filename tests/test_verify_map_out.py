"""``vrs verify --map``: ``--out`` is the folder of ``stability_map.png``, ``--file`` the PNG itself,
and an old-style ``--out FILE.png`` still writes that file with a one-line deprecation warning (issue 26)."""

import pytest

from helpers import vrs

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == PNG_MAGIC


@pytest.mark.slow
def test_map_out_is_a_folder_file_names_the_png_and_an_old_out_warns(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = vrs(capsys, "verify", "--map", "--map-scenario", "none", "--out", "maps")
    assert code == 0 and _is_png(tmp_path / "maps" / "stability_map.png"), err
    assert "wrote maps/stability_map.png" in out and "deprecated" not in err

    code, out, err = vrs(capsys, "verify", "--map", "--map-scenario", "none", "--file", "mine.png")
    assert code == 0 and _is_png(tmp_path / "mine.png") and "deprecated" not in err
    assert "wrote mine.png" in out

    code, out, err = vrs(capsys, "verify", "--map", "--map-scenario", "none", "--out", "old.png")
    assert code == 0 and _is_png(tmp_path / "old.png") and not (tmp_path / "old.png").is_dir()
    warning = [ln for ln in err.splitlines() if "deprecated" in ln]
    assert len(warning) == 1 and "--file old.png" in warning[0] and warning[0].startswith("vrs verify --map: warning:")

    code, out, err = vrs(capsys, "verify", "--map", "--map-scenario", "none")  # default: the working folder
    assert code == 0 and _is_png(tmp_path / "stability_map.png")


def test_map_out_and_file_together_and_out_without_map_are_refused(tmp_path, capsys):
    code, out, err = vrs(capsys, "verify", "--map", "--out", tmp_path / "a", "--file", tmp_path / "b.png")
    assert code == 2 and "--file" in err and "not both" in err and out == ""
    code, out, err = vrs(capsys, "verify", "--file", tmp_path / "b.png")
    assert code == 2 and "--file: applies to --map only" in err and out == ""
    code, out, err = vrs(capsys, "verify", "--map", "--file", tmp_path / "b.gif")
    assert code == 2 and "expected a .png file name" in err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b.png").exists()
