"""Every figure renders with constrained layout, panel labels, axis units and no overlapping text."""

import re

import matplotlib

matplotlib.use("Agg")
import pytest  # noqa: E402

from vrs_symbolic.plots import result_figures  # noqa: E402
from vrs_symbolic.sim import simulate  # noqa: E402

from helpers import overlapping_texts  # noqa: E402


#: Axis labels of pure numbers (no unit to show).
DIMENSIONLESS = {"spectral radius", "max relative W1 change per step"}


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
            if label:  # one unit style: one unit, in parentheses, at the end (or a pure number)
                assert re.search(r"\([^,()\[\]]+\)$", label) or label in DIMENSIONLESS, (name, label)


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


@pytest.mark.slow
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


@pytest.mark.slow
def test_figures_are_named_after_the_run(tmp_path):
    """A formation of one's own names the figures (files and titles), not the scenario alone."""
    from vrs_symbolic.formation import Formation
    from vrs_symbolic.plots import plot_result, run_label

    pair = Formation(names=("p", "q"), l=(1.0, 1.0), theta=(1.5707963267948966, -1.5707963267948966), name="mypair")
    own = simulate("fig10", formation=pair, duration_s=3.0)
    assert run_label(own) == "fig10-mypair"
    files = plot_result(own, tmp_path)
    assert sorted(f.name for f in files) == ["fig10-mypair_lookahead.png", "fig10-mypair_modules.png", "fig10-mypair_vrs.png"]
    assert run_label(simulate("fig10", duration_s=3.0)) == "fig10"  # the scenario as it ships keeps its name
    import matplotlib.pyplot as plt

    figs = result_figures(own)
    try:
        assert figs["modules"].axes[0].get_title() == "(a) fig10-mypair: trajectories"
    finally:
        for fig in figs.values():
            plt.close(fig)
