"""Helpers shared by several test modules (imported as ``helpers``: tests/ is on sys.path).

Independent references written out with numpy, and the set-up steps several tests repeat.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

#: The checkout under test (the folder that holds tests/ and vrs_symbolic/).
REPO = Path(__file__).resolve().parent.parent


def checkout_env(**extra: str) -> dict[str, str]:
    """The environment of a child process that runs the checkout under test, not an installed
    copy: this ``PYTHONPATH`` first, then the caller's; ``extra`` variables on top."""
    paths = [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths), **extra}


def numpy_tracking_error(q_read, q_r):
    """eq (17) written out: the body-frame position error and the wrapped heading error (the
    logged e_th is eq (17) as printed, not wrapped: wrap it before comparing where headings wrap)."""
    dx, dy = q_r[..., 0] - q_read[..., 0], q_r[..., 1] - q_read[..., 1]
    c, s = np.cos(q_read[..., 2]), np.sin(q_read[..., 2])
    e_th = np.angle(np.exp(1j * (q_r[..., 2] - q_read[..., 2])))
    return np.stack([c * dx + s * dy, -s * dx + c * dy, e_th], axis=-1)


def drawn_noise(sc):
    """The (K, N, 5) measurement noise a run of scenario ``sc`` draws (speed noise, sensor errors)."""
    from vrs_symbolic.sim import module_drive, plan_loop, vrs_motion

    sc_, gs, path, fm = plan_loop(sc).inputs
    vrs, q_F0 = vrs_motion(sc_, gs, path, fm)
    return module_drive(sc_, fm, vrs, q_F0).noise


LINK_LOG_FIELDS = ("force", "separation", "measured", "rest_length", "lateral_velocity")


def assert_same_run(batched, single) -> None:
    """A run of a batch (campaign trials) is its single run bit for bit: divergence and its
    period, states, controller states, logs, link logs and so the metrics (NaN equals NaN)."""
    from vrs_symbolic.metrics import compute_metrics

    b, s = batched.modules, single.modules
    assert batched.diverged == single.diverged and b.k_end == s.k_end
    for name in ("X", "C", "X_end"):
        assert np.array_equal(getattr(b, name), getattr(s, name), equal_nan=True), name
    assert set(b.logs) == set(s.logs)
    for key, value in s.logs.items():
        assert np.array_equal(b.logs[key], value, equal_nan=True), key
    assert (b.links is None) == (s.links is None)
    if s.links is not None:
        for field in LINK_LOG_FIELDS:
            assert np.array_equal(getattr(b.links, field), getattr(s.links, field), equal_nan=True), field
    # the reductions see the same memory order
    mb, ms = compute_metrics(batched), compute_metrics(single)
    assert {k: v for k, v in mb.items() if k != "wall_time_s"} == {k: v for k, v in ms.items() if k != "wall_time_s"}


def drawn_texts(fig):
    """(artist, window extent) of every drawn, non-empty text of ``fig``.

    Tick labels count only for ticks inside the view limits (matplotlib keeps labels for
    ticks just outside, but does not draw them).
    """
    from matplotlib.text import Text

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
    import itertools

    fig.canvas.draw()
    boxes = drawn_texts(fig)
    pairs = []
    for (a, ba), (b, bb) in itertools.combinations(boxes, 2):
        if ba.width == 0 or bb.width == 0:
            continue
        if (min(ba.x1, bb.x1) - max(ba.x0, bb.x0) > 0.5) and (min(ba.y1, bb.y1) - max(ba.y0, bb.y0) > 0.5):
            pairs.append((a.get_text(), b.get_text()))
    return pairs


def vrs(capsys, *argv) -> tuple[int, str, str]:
    """``vrs ARGV`` in this process: (exit code, stdout, stderr)."""
    try:
        from vrs_symbolic.cli import main

        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err
