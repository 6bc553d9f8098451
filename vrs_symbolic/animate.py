"""An animated GIF of a run folder: the path, the VRS, its slots, the modules and their links.

Reads what ``vrs simulate`` wrote (``trajectory.csv``, and ``metrics.json`` and ``path.csv``
when present), so any run can be animated later without simulating again. Two panels: (a) the
whole path with the VRS trace, (b) a window that follows the VRS, with the slots (the
references x_r, y_r), the modules as oriented tracked bodies and, where the trajectory has
per-link force columns (``link_<a>-<b>_force``, :func:`vrs_symbolic.runner.link_column`), the links coloured by their force.
A legend below the panels names each module in its colour (and the path, the VRS, the slots and
the links).

The frame count is bounded (``max_frames``): a 1200 s run at 10 Hz is 12000 control instants,
drawn as at most ``max_frames`` evenly spaced ones, so the GIF stays a few MB.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import PillowWriter  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from vrs_symbolic.runner import link_column  # noqa: E402

__all__ = ["RunData", "read_run", "animation_figure", "legend_labels", "animate_run", "MAX_FRAMES", "FPS", "DPI"]

MAX_FRAMES = 300  # frames of the GIF at most, whatever the run's length
FPS = 15  # frames per second of the GIF
DPI = 72  # resolution of the GIF's frames (the figure is 10 x 4.6 inches)
_MODULE_STATE = ("x", "y", "th")


@dataclass
class RunData:
    """What the animation needs from a run folder.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Control instants, s.
    vrs : ndarray, shape (K, 3)
        VRS pose (x, y, th), m and rad.
    modules : dict of str to ndarray, shape (K, 3)
        Pose of each module, by name (empty for a VRS-only run).
    slots : dict of str to ndarray, shape (K, 2)
        Position reference of each module (its slot of the VRS), by name.
    links : dict of (str, str) to ndarray, shape (K,)
        Force of each link (a, b), N; empty when the run has no link force columns.
    path_xy : ndarray, shape (M, 2)
        The desired path (``path.csv``), or the VRS trace when the folder has none.
    scenario : str
        Scenario name (``metrics.json``), or the folder's name.
    """

    t: np.ndarray
    vrs: np.ndarray
    modules: dict[str, np.ndarray] = field(default_factory=dict)
    slots: dict[str, np.ndarray] = field(default_factory=dict)
    links: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    path_xy: np.ndarray | None = None
    scenario: str = ""
    walls: tuple | None = None  # (left (n, 2), right (n, 2)) of corridor.csv, NaN where unbounded


def _link_columns(columns, names) -> dict[tuple[str, str], str]:
    """The per-link force-magnitude columns that ``vrs simulate`` writes, by module pair.

    The column is :func:`vrs_symbolic.runner.link_column` of the link label ``a-b`` and
    ``"force"``. Module names may hold hyphens, so the label is split where both halves are
    names; a column that cannot be split so is skipped.
    """
    prefix, suffix = "link_", "_force"  # a quick filter; the writer's own name decides below
    found = {}
    for col in columns:
        if not (col.startswith(prefix) and col.endswith(suffix)):
            continue
        middle = col[len(prefix): -len(suffix)]
        for i in range(1, len(middle)):
            a, sep, b = middle[:i], middle[i], middle[i + 1:]
            if sep == "-" and a in names and b in names and link_column(f"{a}-{b}", "force") == col:
                found[(a, b)] = col
                break
    return found


def read_run(run_dir: str | os.PathLike) -> RunData:
    """Read a run folder written by ``vrs simulate`` (:func:`vrs_symbolic.runner.write_outputs`).

    Parameters
    ----------
    run_dir : str or path-like
        Folder with ``trajectory.csv`` (required), ``metrics.json`` and ``path.csv``
        (optional).

    Returns
    -------
    RunData
        The trajectories the animation draws.

    Raises
    ------
    FileNotFoundError
        ``run_dir`` has no ``trajectory.csv``.
    ValueError
        ``trajectory.csv`` has no rows or lacks the VRS columns.
    """
    run = FsPath(run_dir)
    csv = run / "trajectory.csv"
    if not csv.is_file():
        raise FileNotFoundError(f"run_dir: {str(run)!r} has no trajectory.csv (write one with vrs simulate --out DIR)")
    with open(csv, encoding="utf-8") as fh:
        columns = fh.readline().strip().split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[0] == 0 or data.shape[1] != len(columns):
        raise ValueError(f"run_dir: {str(csv)!r} has {data.shape[0]} rows of {data.shape[1]} values "
                         f"for {len(columns)} columns; expected at least one full row")
    col = {name: data[:, j] for j, name in enumerate(columns)}
    missing = [c for c in ("t", "vrs_x", "vrs_y", "vrs_th") if c not in col]
    if missing:
        raise ValueError(f"run_dir: {str(csv)!r} lacks the columns {missing}; expected a trajectory.csv of vrs simulate")
    names = [c[: -len("_pos_err")] for c in columns if c.endswith("_pos_err")]
    modules = {n: np.column_stack([col[f"{n}_{c}"] for c in _MODULE_STATE]) for n in names}
    slots = {n: np.column_stack([col[f"{n}_x_r"], col[f"{n}_y_r"]]) for n in names}
    links = {pair: col[c] for pair, c in _link_columns(columns, set(names)).items()}
    vrs = np.column_stack([col["vrs_x"], col["vrs_y"], col["vrs_th"]])
    path_csv = run / "path.csv"
    if path_csv.is_file():
        from vrs_symbolic.paths import Path

        path_xy = Path.from_csv(path_csv).points
    else:
        path_xy = vrs[:, :2]
    scenario = run.resolve().name
    if (run / "metrics.json").is_file():
        scenario = json.loads((run / "metrics.json").read_text(encoding="utf-8")).get("scenario", scenario)
    walls = None
    if (run / "corridor.csv").is_file():  # issue 21: the corridor's walls
        w = np.atleast_2d(np.genfromtxt(run / "corridor.csv", delimiter=",", skip_header=1))
        if w.ndim == 2 and w.shape[1] == 4:
            walls = (w[:, :2], w[:, 2:])
    return RunData(col["t"], vrs, modules, slots, links, path_xy, scenario, walls)


def _frame_indices(n: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` evenly spaced instants of ``n``, always the first and the last."""
    if n <= max_frames:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(int))


def _body_size(run: RunData) -> float:
    """Length of a drawn module: a third of the closest slot spacing (1 m without modules)."""
    if len(run.slots) < 2:
        return 1.0
    first = np.array([s[0] for s in run.slots.values()])
    gaps = [np.hypot(*(first[i] - first[j])) for i in range(len(first)) for j in range(i)]
    gaps = [g for g in gaps if g > 1e-6]
    return max(0.2, min(gaps) / 3.0) if gaps else 1.0


def _body(x: float, y: float, th: float, length: float) -> np.ndarray:
    """Outline of a tracked module at (x, y) heading th: a rectangle with a pointed front."""
    w = 0.6 * length
    shape = np.array([[-0.5, -0.5], [0.3, -0.5], [0.5, 0.0], [0.3, 0.5], [-0.5, 0.5]]) * [length, w]
    c, s = math.cos(th), math.sin(th)
    return shape @ np.array([[c, s], [-s, c]]) + [x, y]


_LEGEND_COLUMNS = 8  # entries per row of the legend below the panels


def legend_labels(names, *, links: bool) -> list[str]:
    """The entries of the animation's legend, in order: what is drawn, and each module by name."""
    return ["path", "VRS trace", "VRS", *(["slots"] if names else []), *names,
            *(["links (colour: force)"] if links else [])]


def _legend_handles(names, link_lines) -> list:
    """Stand-ins for the legend (the drawn artists are animated, so not drawn into it)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    labels = iter(legend_labels(names, links=link_lines is not None))
    handles = [Line2D([], [], color="r", ls="--", lw=0.9, label=next(labels)),
               Line2D([], [], color="k", lw=1.2, label=next(labels)),
               Patch(fc="none", ec="k", lw=1.5, label=next(labels))]
    if names:
        handles.append(Line2D([], [], ls="none", marker="o", mfc="none", mec="0.35", ms=7, label=next(labels)))
    handles += [Patch(fc=f"C{i % 10}", ec="k", lw=0.5, alpha=0.9, label=next(labels)) for i, _ in enumerate(names)]
    if link_lines is not None:
        handles.append(Line2D([], [], color=link_lines.get_cmap()(0.9), lw=2.5, label=next(labels)))
    return handles


def animation_figure(run_dir: str | os.PathLike, *, max_frames: int = MAX_FRAMES):
    """The animation's figure and its frame function, for a run folder.

    Panel (b) is drawn in coordinates relative to the VRS (world axes, origin on the VRS), so
    its limits and ticks stay fixed: only the moving artists change from frame to frame, and
    they are marked ``animated`` (drawn over a cached background, see :func:`animate_run`).

    Parameters
    ----------
    run_dir : str or path-like
        A folder written by ``vrs simulate`` (see :func:`read_run`).
    max_frames : int, default MAX_FRAMES
        Most frames drawn (>= 2).

    Returns
    -------
    fig : matplotlib.figure.Figure
        Laid out once (constrained layout, then fixed), showing the first frame.
    draw : callable
        ``draw(k)`` moves the artists to frame ``k`` (``0 <= k < draw.n_frames``) and returns
        them; ``draw.n_frames`` is the number of frames; ``draw.legend`` is the figure's legend
        below the panels (:func:`legend_labels`: the path, the VRS, the slots, every module by
        name in its colour, and the links when the run has them).
    """
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 2:
        raise ValueError(f"max_frames: expected an integer >= 2, got {max_frames!r}")
    run = read_run(run_dir)
    frames = _frame_indices(len(run.t), max_frames)
    size = _body_size(run)
    names = list(run.modules)
    offsets = [run.slots[n] - run.vrs[:, :2] for n in names]
    # limits from the finite positions only: a diverged run ends in inf or NaN rows
    distances = np.concatenate([np.hypot(*o.T) for o in offsets] + [np.zeros(1)])
    reach = float(np.max(distances[np.isfinite(distances)])) + 3.0 * size
    xy = np.vstack([run.path_xy, run.vrs[:, :2]])
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if not len(xy):
        raise ValueError(f"run_dir: {str(run_dir)!r} has no finite VRS or path position to draw")
    fig, (ax_all, ax_near) = plt.subplots(1, 2, figsize=(10, 4.6), layout="constrained",
                                          gridspec_kw={"width_ratios": [1.25, 1.0]})
    ax_all.plot(run.path_xy[:, 0], run.path_xy[:, 1], "r--", lw=0.9, label="path")
    if run.walls is not None:
        for wall in run.walls:
            ax_all.plot(wall[:, 0], wall[:, 1], "k-", lw=1.5)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = max(float(np.max(hi - lo)), 1.0)
    # at least 0.4 x the larger extent either way: a straight path still gets a readable panel
    half = np.maximum(0.5 * (hi - lo), 0.2 * span) + 0.05 * span
    centre = 0.5 * (lo + hi)
    ax_all.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax_all.set_ylim(centre[1] - half[1], centre[1] + half[1])
    ax_all.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title=f"(a) {run.scenario}: path and VRS")
    ax_near.set(xlim=(-reach, reach), ylim=(-reach, reach), aspect="equal", xlabel="x - x_F (m)",
                ylabel="y - y_F (m)", title="(b) VRS, slots and modules")
    trace, = ax_all.plot([], [], "k-", lw=1.2, label="VRS", animated=True)
    here, = ax_all.plot([], [], "ko", ms=5, animated=True)
    near_path, = ax_near.plot([], [], "r--", lw=0.9, animated=True)
    near_walls = [ax_near.plot([], [], "k-", lw=1.5, animated=True)[0] for _ in (run.walls or ())]
    near_trace, = ax_near.plot([], [], "k-", lw=0.8, animated=True)
    spokes = LineCollection([], colors="0.6", linestyles=":", linewidths=0.8, animated=True)
    ax_near.add_collection(spokes)
    slots, = ax_near.plot([], [], "o", mfc="none", mec="0.35", ms=9, label="slots", animated=True)
    vrs_body = Polygon(_body(0, 0, 0, 1.2 * size), closed=True, fc="none", ec="k", lw=1.5, label="VRS", animated=True)
    ax_near.add_patch(vrs_body)
    bodies = [Polygon(_body(0, 0, 0, size), closed=True, fc=f"C{i % 10}", ec="k", lw=0.5, alpha=0.9, animated=True)
              for i, _ in enumerate(names)]
    for body in bodies:
        ax_near.add_patch(body)
    link_lines, pairs = None, list(run.links)
    if pairs:
        f_max = max(float(np.nanmax(np.abs(f))) for f in run.links.values()) or 1.0
        link_lines = LineCollection([], cmap="coolwarm", norm=Normalize(-f_max, f_max), linewidths=2.5, zorder=3,
                                    animated=True)
        ax_near.add_collection(link_lines)
        fig.colorbar(link_lines, ax=ax_near, label="link force (N)", shrink=0.8)
    legend = fig.legend(handles=_legend_handles(names, link_lines), loc="outside lower center", fontsize=7,
                        ncol=_LEGEND_COLUMNS, frameon=False)
    clock = ax_all.text(0.02, 0.03, "", transform=ax_all.transAxes, fontsize=9, animated=True)
    moving = [trace, here, near_path, near_trace, spokes, slots, vrs_body, *bodies, clock, *near_walls]
    moving += [link_lines] if link_lines is not None else []

    def draw(frame: int):
        k = int(frames[frame])
        x, y, th = run.vrs[k]
        trace.set_data(run.vrs[: k + 1, 0], run.vrs[: k + 1, 1])
        here.set_data([x], [y])
        near = np.all(np.abs(run.path_xy - (x, y)) < 1.5 * reach, axis=1)
        near_path.set_data(run.path_xy[near, 0] - x, run.path_xy[near, 1] - y)
        for line, wall in zip(near_walls, run.walls or ()):
            close = np.all(np.abs(wall - (x, y)) < 1.5 * reach, axis=1)  # NaN rows drop out
            line.set_data(np.where(close, wall[:, 0] - x, np.nan), np.where(close, wall[:, 1] - y, np.nan))
        since = max(0, k - 600)  # the last minute of the trace at 10 Hz is enough near the VRS
        near_trace.set_data(run.vrs[since: k + 1, 0] - x, run.vrs[since: k + 1, 1] - y)
        vrs_body.set_xy(_body(0.0, 0.0, th, 1.2 * size))
        slot_xy = np.array([run.slots[n][k] for n in names]).reshape(-1, 2) - (x, y)
        slots.set_data(slot_xy[:, 0], slot_xy[:, 1])
        spokes.set_segments([[(0.0, 0.0), tuple(p)] for p in slot_xy])
        for body, name in zip(bodies, names, strict=True):
            mx, my, mth = run.modules[name][k]
            body.set_xy(_body(mx - x, my - y, mth, size))
        if link_lines is not None:
            link_lines.set_segments([[run.modules[a][k, :2] - (x, y), run.modules[b][k, :2] - (x, y)]
                                     for a, b in pairs])
            link_lines.set_array(np.array([run.links[p][k] for p in pairs]))
        clock.set_text(f"t = {run.t[k]:.1f} s")
        return moving

    draw.n_frames = len(frames)
    draw.legend = legend
    draw.colormap = link_lines.get_cmap() if link_lines is not None else None
    draw(0)
    fig.canvas.draw()
    fig.set_layout_engine("none")  # keep the layout: the limits never change
    return fig, draw


class _BlitPillowWriter(PillowWriter):
    """Pillow GIF writer that takes each frame from the canvas as it stands, on one palette.

    :meth:`grab_frame` of :class:`~matplotlib.animation.PillowWriter` saves the whole figure
    again, and Pillow then picks an adaptive palette per frame (most of the render time);
    here the caller restores the cached background and draws only the moving artists, and
    every frame is mapped onto the palette of the first one (plus the link colour map), which
    keeps the colours steady from frame to frame too.
    """

    def __init__(self, *args, colormap=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._colormap = colormap
        self._palette = None

    def grab_frame(self, **savefig_kwargs):
        from PIL import Image

        canvas = self.fig.canvas
        frame = Image.frombuffer("RGBA", canvas.get_width_height(), bytes(canvas.buffer_rgba()),
                                 "raw", "RGBA", 0, 1).convert("RGB")
        if self._palette is None:
            sample = frame.copy()
            if self._colormap is not None:  # the link colours appear later in the run
                strip = (np.asarray(self._colormap(np.linspace(0.0, 1.0, sample.width)))[:, :3] * 255).astype(np.uint8)
                sample.paste(Image.fromarray(np.repeat(strip[None], 6, axis=0)), (0, 0))
            self._palette = sample.quantize(colors=255)
        self._frames.append(frame.quantize(palette=self._palette, dither=Image.Dither.NONE))

    def finish(self):
        # the format by name: the atomic writer's temporary file does not end in .gif
        self._frames[0].save(self.outfile, format="GIF", save_all=True, append_images=self._frames[1:],
                             duration=int(1000 / self.fps), loop=0)


def animate_run(run_dir: str | os.PathLike, out: str | os.PathLike | None = None, *, max_frames: int = MAX_FRAMES,
                fps: float = FPS, dpi: float = DPI) -> FsPath:
    """Write an animated GIF of a run folder (matplotlib.animation with Pillow).

    Parameters
    ----------
    run_dir : str or path-like
        A folder written by ``vrs simulate`` (``trajectory.csv``, optionally ``metrics.json``
        and ``path.csv``).
    out : str or path-like, optional
        The GIF; default ``RUN_DIR/animation.gif``. Written to a temporary file in the same
        folder, then renamed.
    max_frames : int, default MAX_FRAMES
        Most frames (evenly spaced instants of the run, first and last included).
    fps : float, default FPS
        Frames per second of the GIF (> 0).
    dpi : float, default DPI
        Resolution of the frames (> 0); the figure is 10 x 4.6 inches.

    Returns
    -------
    pathlib.Path
        The GIF written.

    Examples
    --------
    >>> from vrs_symbolic import animate_run, simulate, write_outputs
    >>> write_outputs(simulate("fig10", duration_s=10.0), "runs/fig10", plots=False)  # doctest: +SKIP
    >>> animate_run("runs/fig10")  # doctest: +SKIP
    PosixPath('runs/fig10/animation.gif')
    """
    from vrs_symbolic.limits import check_count, check_range

    for name, value in (("fps", fps), ("dpi", dpi)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: expected a positive number, got {value!r}")
    check_range("fps", fps, "animate.fps")
    check_range("dpi", dpi, "animate.dpi")  # the frames are (10 x 4.6 in x dpi)^2 pixels each
    check_count("max_frames", max_frames, "animate.frames")
    target = FsPath(out) if out is not None else FsPath(run_dir) / "animation.gif"
    if target.suffix.lower() != ".gif":
        raise ValueError(f"out: expected a .gif file name, got {str(target)!r}")
    if target.is_dir() or (target.exists() and not target.is_file()):  # a fifo or device is never replaced
        raise ValueError(f"out: {str(target)!r} exists and is not a regular file")
    fig, draw = animation_figure(run_dir, max_frames=max_frames)
    try:
        _write_gif(fig, draw, target, fps, dpi)
    finally:
        plt.close(fig)
    return target


def _write_gif(fig, draw, target: FsPath, fps: float, dpi: float) -> None:
    """The frames of ``draw`` into ``target``, atomically (the shared writer: the file's mode follows the umask)."""
    from vrs_symbolic.params import atomic_output

    with atomic_output(target) as tmp:
        fig.set_dpi(dpi)
        canvas = fig.canvas
        canvas.draw()  # everything that does not move, once
        background = canvas.copy_from_bbox(fig.bbox)
        writer = _BlitPillowWriter(fps=fps, colormap=draw.colormap)
        with writer.saving(fig, tmp, dpi):
            for frame in range(draw.n_frames):
                canvas.restore_region(background)
                for artist in draw(frame):
                    fig.draw_artist(artist)
                writer.grab_frame()
