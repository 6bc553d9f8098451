"""``vrs animate``: the GIF of a run folder, its frame bound, and the links coloured by force."""

import numpy as np
import pytest
from PIL import Image

from vrs_symbolic.animate import DPI, _frame_indices, animate_run, animation_figure, legend_labels, read_run
from vrs_symbolic.cli import main
from vrs_symbolic.runner import link_column

from helpers import overlapping_texts


def _write_run(folder, n_rows, *, links=True, names=("m-1", "m-2")):
    """A hand-made run: the VRS drives along x at 1 m/s, two modules 1 m either side."""
    t = np.arange(n_rows) * 0.1
    cols = {"vrs_x": t, "vrs_y": 0 * t, "t": t, "vrs_th": 0 * t}
    for name, side in zip(names, (1.0, -1.0), strict=True):
        cols |= {f"{name}_x": t, f"{name}_y": side + 0 * t, f"{name}_th": 0 * t,
                 f"{name}_x_r": t, f"{name}_y_r": side + 0 * t, f"{name}_pos_err": 0 * t}
    if links:
        cols[link_column(f"{names[0]}-{names[1]}", "force")] = 10.0 * np.sin(t)  # the force, N
        cols[link_column(f"{names[0]}-{names[1]}", "stretch")] = 0 * t  # not the force column
        cols[link_column("nobody-else", "force")] = 0 * t  # names no pair of modules: skipped
    folder.mkdir(parents=True, exist_ok=True)
    data = np.column_stack(list(cols.values()))
    header = ",".join(cols)
    np.savetxt(folder / "trajectory.csv", data, delimiter=",", header=header, comments="", fmt="%.9g")
    return t


def test_reader_finds_links_between_names_with_hyphens(tmp_path):
    t = _write_run(tmp_path, 50)
    run = read_run(tmp_path)
    assert list(run.modules) == ["m-1", "m-2"]
    assert list(run.links) == [("m-1", "m-2")]
    np.testing.assert_allclose(run.links[("m-1", "m-2")], 10.0 * np.sin(t), atol=1e-7)
    assert run.scenario == tmp_path.name  # no metrics.json
    np.testing.assert_allclose(run.path_xy[:, 0], t)  # no path.csv: the VRS trace


def test_reader_without_link_columns(tmp_path):
    _write_run(tmp_path, 20, links=False)
    assert read_run(tmp_path).links == {}


def test_link_colours_follow_the_force(tmp_path):
    t = _write_run(tmp_path, 200)
    fig, draw = animation_figure(tmp_path, max_frames=200)
    import matplotlib.pyplot as plt

    try:
        from matplotlib.collections import LineCollection

        k = 37
        artists = draw(k)
        (links,) = [a for a in artists if isinstance(a, LineCollection) and a.get_array() is not None]
        np.testing.assert_allclose(links.get_array(), [10.0 * np.sin(t[k])], atol=1e-7)
        # the link joins the two modules, drawn relative to the VRS: (0, +1) and (0, -1)
        np.testing.assert_allclose(links.get_segments()[0], [[0.0, 1.0], [0.0, -1.0]], atol=1e-7)
        assert overlapping_texts(fig) == []  # with the colour bar of the link force
        assert any(ax.get_ylabel() == "link force (N)" for ax in fig.axes)
    finally:
        plt.close(fig)


def test_frame_count_is_bounded_for_a_long_run():
    idx = _frame_indices(12001, 300)  # 1200 s at 10 Hz
    assert len(idx) == 300 and idx[0] == 0 and idx[-1] == 12000
    assert np.all(np.diff(idx) > 0)
    assert list(_frame_indices(5, 300)) == [0, 1, 2, 3, 4]


def test_gif_of_a_long_run_has_the_bounded_frames(tmp_path):
    _write_run(tmp_path / "run", 12001)
    gif = animate_run(tmp_path / "run", tmp_path / "a.gif", max_frames=24, fps=12)
    with Image.open(gif) as im:
        assert im.n_frames == 24
        assert im.size == (round(10 * DPI), round(4.6 * DPI))
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp file left


@pytest.mark.slow
def test_simulated_run_animates_from_the_cli(tmp_path, capsys):
    run = tmp_path / "fig10"
    assert main(["simulate", "fig10", "--duration", "3", "--no-plots", "--out", str(run)]) == 0
    assert (run / "path.csv").is_file()
    assert main(["animate", str(run), "--frames", "8"]) == 0
    assert "animation.gif" in capsys.readouterr().out
    with Image.open(run / "animation.gif") as im:
        assert im.n_frames == 8


@pytest.mark.parametrize("argv, word", [
    (["animate", "no-such-folder"], "trajectory.csv"),
    (["animate", ".", "--frames", "1"], "--frames"),
    (["animate", ".", "--file", "x.png"], "--file"),
    (["animate", ".", "--file", "x.gif", "--out", "o"], "--file"),
])
def test_bad_input_exits_2(tmp_path, monkeypatch, capsys, argv, word):
    monkeypatch.chdir(tmp_path)
    _write_run(tmp_path, 5)
    assert main(argv) == 2
    assert word in capsys.readouterr().err


def test_links_of_a_simulated_run_are_found(tmp_path):
    """What ``vrs simulate`` writes is what ``vrs animate`` reads: a linked run's links are drawn."""
    assert main(["simulate", "exp1", "--duration", "8", "--no-plots", "--out", str(tmp_path / "run")]) == 0
    header = (tmp_path / "run" / "trajectory.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    run = read_run(tmp_path / "run")
    assert len(run.modules) == 2 and list(run.links) == [tuple(run.modules)]
    force = np.loadtxt(tmp_path / "run" / "trajectory.csv", delimiter=",", skiprows=1)[:, header.index("link_left-right_force")]
    np.testing.assert_array_equal(run.links[tuple(run.modules)], force)
    assert np.max(np.abs(force)) > 0  # the linked run carries force: the colours have something to show


@pytest.mark.parametrize("links", [True, False])
def test_the_frames_have_a_legend_of_the_modules_and_links(tmp_path, links):
    """The legend below the panels names each module in its colour, and the links when drawn."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba

    _write_run(tmp_path, 30, links=links)
    fig, draw = animation_figure(tmp_path, max_frames=10)
    try:
        assert fig.legends == [draw.legend]
        texts = [t.get_text() for t in draw.legend.get_texts()]
        assert texts == legend_labels(["m-1", "m-2"], links=links)
        assert texts[:3] == ["path", "VRS trace", "VRS"] and {"m-1", "m-2"} <= set(texts)
        assert ("links (colour: force)" in texts) is links
        # each module's entry has the colour of its body in panel (b)
        handles = dict(zip(texts, draw.legend.legend_handles, strict=True))
        bodies = [p for p in fig.axes[1].patches if p.get_animated()][1:]  # the VRS body first
        for name, body in zip(["m-1", "m-2"], bodies, strict=True):
            assert handles[name].get_facecolor() == to_rgba(body.get_facecolor())
        assert overlapping_texts(fig) == []
    finally:
        plt.close(fig)


def test_out_is_a_folder_and_file_a_file(tmp_path, capsys):
    _write_run(tmp_path / "run", 12)
    assert main(["animate", str(tmp_path / "run"), "--out", str(tmp_path / "gifs"), "--frames", "4"]) == 0
    assert (tmp_path / "gifs" / "animation.gif").is_file()
    assert main(["animate", str(tmp_path / "run"), "--file", str(tmp_path / "x" / "mine.gif"), "--frames", "4"]) == 0
    assert (tmp_path / "x" / "mine.gif").is_file()
    assert capsys.readouterr().err == ""
    # the old meaning of --out (a .gif file) still works, with a one-line deprecation warning
    assert main(["animate", str(tmp_path / "run"), "--out", str(tmp_path / "old.gif"), "--frames", "4"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert (tmp_path / "old.gif").is_file() and len(err) == 1
    assert err[0].startswith("vrs animate: warning: --out") and "--file" in err[0]
