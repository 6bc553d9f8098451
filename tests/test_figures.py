"""Every figure renders with constrained layout, panel labels, axis units and no overlapping text."""

import itertools
import re

import matplotlib

matplotlib.use("Agg")
import pytest  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from vrs_symbolic.plots import result_figures  # noqa: E402
from vrs_symbolic.sim import simulate  # noqa: E402


def _texts(fig):
    """(artist, window extent) of every drawn, non-empty text of ``fig``.

    Tick labels count only for ticks inside the view limits (matplotlib keeps labels for
    ticks just outside, but does not draw them).
    """
    renderer = fig.canvas.get_renderer()
    tick_labels, drawn = set(), []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            slack = 1e-9 * max(abs(hi - lo), 1e-300)
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                labels = (tick.label1, tick.label2)
                tick_labels.update(id(label) for label in labels)
                if lo - slack <= tick.get_loc() <= hi + slack:
                    drawn += [label for label in labels if label.get_visible()]
    texts = drawn + [t for t in fig.findobj(Text) if id(t) not in tick_labels and t.get_visible()]
    return [(t, t.get_window_extent(renderer)) for t in texts if t.get_text().strip()]


def overlapping_texts(fig):
    """Pairs of texts of ``fig`` whose drawn boxes overlap (shrunk by half a pixel: touching is fine)."""
    fig.canvas.draw()
    boxes = _texts(fig)
    pairs = []
    for (a, ba), (b, bb) in itertools.combinations(boxes, 2):
        if ba.width == 0 or bb.width == 0:
            continue
        if (min(ba.x1, bb.x1) - max(ba.x0, bb.x0) > 0.5) and (min(ba.y1, bb.y1) - max(ba.y0, bb.y0) > 0.5):
            pairs.append((a.get_text(), b.get_text()))
    return pairs


def _check(fig, name, *, constrained=True):
    if constrained:
        assert "Constrained" in type(fig.get_layout_engine()).__name__, name
    assert overlapping_texts(fig) == [], name
    for ax in fig.axes:
        if not ax.get_visible() or not ax.has_data():
            continue
        title = ax.get_title()
        if title:  # every titled panel carries the paper's (a), (b), ... label
            assert re.match(r"\([a-d]\) ", title), (name, title)
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            if label:  # units in brackets or parentheses
                assert re.search(r"[(\[].+[)\]]|m, m/s", label), (name, label)


@pytest.fixture(scope="module")
def formation_run():
    return simulate("fig10", duration_s=12.0)


def test_overlap_detector_finds_an_overlap():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.text(0.5, 0.5, "one label")
    ax.text(0.5, 0.5, "another label")
    try:
        assert overlapping_texts(fig) == [("one label", "another label")]
    finally:
        plt.close(fig)


def test_fig10_modules_figure_has_no_overlapping_text(formation_run):
    figures = result_figures(formation_run)
    assert set(figures) == {"vrs", "lookahead", "modules", "links"}  # fig10's cross is linked
    try:
        for name, fig in figures.items():
            _check(fig, name)
    finally:
        import matplotlib.pyplot as plt

        for fig in figures.values():
            plt.close(fig)


def test_vrs_only_figures(tmp_path):
    figures = result_figures(simulate("fig8b", duration_s=20.0))
    assert set(figures) == {"vrs", "lookahead"}
    import matplotlib.pyplot as plt

    try:
        for name, fig in figures.items():
            _check(fig, name)
    finally:
        for fig in figures.values():
            plt.close(fig)


@pytest.mark.slow
def test_verify_region_figure_has_no_overlapping_text():
    from vrs_symbolic.verify import verify
    from vrs_symbolic.verify.figure import region_figure

    result = verify("paper", n_samples=20000, n_starts=4, trajectories=False)
    _check(region_figure(result), "verify")


def test_animation_frame_has_no_overlapping_text(formation_run, tmp_path):
    from vrs_symbolic.animate import animation_figure
    from vrs_symbolic.runner import write_outputs

    write_outputs(formation_run, tmp_path, plots=False)
    fig, _ = animation_figure(tmp_path)
    import matplotlib.pyplot as plt

    try:
        _check(fig, "animation", constrained=False)  # laid out by constrained layout once, then fixed
    finally:
        plt.close(fig)


def test_detector_catches_the_old_fig10_overlap(formation_run):
    # without a layout engine (the figure as it was), panel (a)'s x label runs into (c)'s title
    import matplotlib.pyplot as plt

    fig = result_figures(formation_run)["modules"]
    try:
        fig.set_layout_engine("none")  # before the first draw: the default subplot positions
        assert ("x (m)", "(c) velocities") in overlapping_texts(fig)
    finally:
        plt.close("all")
