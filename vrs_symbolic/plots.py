"""Figures in the spirit of the paper's Figs. 6-11 (matplotlib, Agg backend, atomic writes)."""

from __future__ import annotations

from pathlib import Path as FsPath

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vrs_symbolic.params import atomic_output  # noqa: E402


def save_figure(fig, path) -> None:
    """Save a figure atomically (:func:`vrs_symbolic.params.atomic_output`: temp file, then rename), then close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or path-like
        The PNG file; its folder is created.
    """
    path = FsPath(path)
    try:
        with atomic_output(path) as tmp:
            # constrained layout sets the margins: no second, "tight" draw
            fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)


def _path_xy(path, n=3000):
    s = np.linspace(0.0, path.length, n)
    return np.array([path.point_at(si) for si in s])


def run_label(result) -> str:
    """The name of a run for its figures' titles and files: the scenario's, plus what replaced its own.

    ``fig10`` for the scenario as it ships; ``fig10-diamond4`` with a formation of one's own,
    ``fig10-diamond4-Monza`` with a path of one's own too (``simulate(formation=..., path=...)``).
    """
    label = result.scenario.name
    extra = getattr(result, "extra", None) or {}
    fm = result.formation
    if extra.get("custom_formation") and fm is not None and fm.name != result.scenario.formation:
        label += f"-{fm.name}"
    if extra.get("custom_path"):
        label += f"-{getattr(result.path, 'name', 'path')}"
    return label


def vrs_figures(result) -> dict[str, "matplotlib.figure.Figure"]:
    """The VRS figures of a run, not yet saved.

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        ``"vrs"``: Fig. 6, (a) the path and the VRS trajectory, (b) speed and steering;
        ``"lookahead"``: Fig. 7, (a) look-ahead distance and curvature, (b) the VRS
        cross-track error (not in the paper).
    """
    v = result.vrs
    n = result.n_steps
    t = v["t"][:n]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), layout="constrained")
    xy = _path_xy(result.path)
    axes[0].plot(xy[:, 0], xy[:, 1], "r--", lw=1.2, label="desired path")
    axes[0].plot(v["x"][:n], v["y"][:n], "b-", lw=1.0, label="VRS")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].set(xlabel="x (m)", ylabel="y (m)")
    axes[0].legend(loc="best")
    axes[0].set_title(f"(a) {run_label(result)}: path-tracking trajectory of the VRS")
    ax = axes[1]
    ax.plot(t, v["v"][:n], "b-", label="v_F (m/s)")
    ax.plot(t, v["v_set"][:n], "c:", label="v_F^d (m/s)")
    ax.set(xlabel="t (s)", ylabel="speed (m/s)")
    ax2 = ax.twinx()
    ax2.plot(t, v["delta"][:n], "m-", lw=0.8, label="delta_F (rad)")
    ax2.set_ylabel("steering angle (rad)")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [line.get_label() for line in lines], loc="lower right")
    ax.set_title("(b) speed and steering angle")
    figures = {"vrs": fig}
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), layout="constrained")
    # one unit per axis: L_d on the left, the path curvature that shortens it on the right
    axes[0].plot(t, v["L_d"][:n], "k-", label="L_d (m)")
    axes[0].set(xlabel="t (s)", ylabel="look-ahead distance L_d (m)", title="(a) look-ahead distance and curvature")
    ax_kappa = axes[0].twinx()
    ax_kappa.plot(t, v["kappa"][:n], "g-", lw=0.8, label="kappa (1/m)")
    ax_kappa.set_ylabel("path curvature kappa (1/m)")
    lines = axes[0].get_lines() + ax_kappa.get_lines()
    axes[0].legend(lines, [line.get_label() for line in lines], loc="best")
    axes[1].plot(t, np.abs(v["cross_track"][:n]), "b-")
    axes[1].set(yscale="log", xlabel="t (s)", ylabel="|cross-track| (m)")
    axes[1].set_title("(b) VRS cross-track error")
    figures["lookahead"] = fig
    return figures


def formation_figure(result) -> "matplotlib.figure.Figure":
    """Figs. 9-10 of a run: (a) trajectories, (b) position errors, (c) velocities, (d) velocity errors.

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run with a formation.

    Returns
    -------
    matplotlib.figure.Figure
        Not yet saved.
    """
    m, v = result.modules, result.vrs
    n = result.n_steps
    t = v["t"][:n]
    names = result.formation.names
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), layout="constrained")
    ax = axes[0, 0]
    xy = _path_xy(result.path)
    ax.plot(xy[:, 0], xy[:, 1], "r--", lw=1.0, label="path")
    ax.plot(v["x"][:n], v["y"][:n], "k-", lw=1.4, label="VRS")
    for i, name in enumerate(names):
        ax.plot(m.X[:, i, 0], m.X[:, i, 1], lw=0.8, label=name)
    ax.set(xlabel="x (m)", ylabel="y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"(a) {run_label(result)}: trajectories")
    ax.legend(fontsize=7, ncol=2, loc="best")
    pe, ve = m.position_error, m.speed_error
    ax = axes[0, 1]
    for i, name in enumerate(names):
        ax.plot(t, pe[:, i], lw=0.8, label=name)
    ax.set(yscale="log")
    ax.set_ylim(bottom=max(1e-4, float(np.nanmin(pe[pe > 0])) if np.any(pe > 0) else 1e-4))
    ax.set(xlabel="t (s)", ylabel="|p_i - p_i^d| (m)", title="(b) tracking errors")
    ax = axes[1, 0]
    ax.plot(t, v["v"][:n], "k-", lw=1.4, label="VRS")
    for i, name in enumerate(names):
        ax.plot(t, m.X[:, i, 3], lw=0.8, label=name)
    ax.set(xlabel="t (s)", ylabel="v (m/s)", title="(c) velocities")
    ax = axes[1, 1]
    for i, name in enumerate(names):
        ax.plot(t, ve[:, i], lw=0.8, label=name)
    ax.set(xlabel="t (s)", ylabel="v_i - v_r,i (m/s)", title="(d) velocity errors")
    if result.diverged:
        fig.suptitle(f"{run_label(result)}: DIVERGED at t = {t[-1]:.1f} s", color="red")
    return fig


def result_figures(result) -> dict[str, "matplotlib.figure.Figure"]:
    """Every figure of a run, by file suffix (``vrs``, ``lookahead``; ``modules`` with a formation,
    ``links`` with links, ``passage`` with a corridor).

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Not yet saved; :func:`plot_result` saves them as ``PREFIX_SUFFIX.png``.
    """
    figures = vrs_figures(result)
    if result.modules is not None:
        figures["modules"] = formation_figure(result)
        if result.modules.links is not None:
            figures["links"] = links_figure(result)
        if result.extra.get("corridor") is not None and result.extra["corridor"].bounded:
            figures["passage"] = passage_figure(result)
    return figures


def passage_figure(result, max_shapes: int = 14) -> "matplotlib.figure.Figure":
    """The shape of the formation along its narrow passages (issue 21): walls, footprints, links.

    One panel per bounded stretch of the corridor (at most three): the path, its walls (the
    corridor's left and right bounds off the path), the module footprints (discs of the
    formation's ``footprint_radius_m``) and the links at up to ``max_shapes`` instants from the
    approach to the exit, darker with time (:func:`draw_passage`).
    """
    spans = result.extra["corridor"].bounded_spans()[:3]
    fig, axes = plt.subplots(1, len(spans), figsize=(6.5 * len(spans), 5.2), layout="constrained", squeeze=False)
    for ax, (a, b) in zip(axes[0], spans):
        draw_passage(ax, result, (a, b), max_shapes)
        ax.set_title(f"{result.scenario.name}: passage s = {a:g}..{b:g} m")
    return fig


def draw_passage(ax, result, span, max_shapes: int = 14) -> list[float]:
    """Draw one passage of a run on ``ax``: path, walls, footprints and links at several stations.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    result : SimResult
        A run with a corridor (``result.extra["corridor"]``) and modules.
    span : (float, float)
        The bounded stretch ``(s_a, s_b)`` of the corridor, m of arc length; the panel reaches a
        formation length and 4 m beyond it on both sides.
    max_shapes : int
        At most this many shapes (instants about a formation length apart along the path).

    Returns
    -------
    list of float
        The VRS arc lengths (m) of the shapes drawn, in order.
    """
    from matplotlib.patches import Circle

    corridor, path, fm, m, v = result.extra["corridor"], result.path, result.formation, result.modules, result.vrs
    n = m.k_end
    r = fm.footprint_radius_m
    reach = float(np.max(np.hypot(*fm.slot_positions().T))) + r
    a, b = span
    lo, hi = a - reach - 4.0, b + reach + 4.0
    if not path.closed:
        lo, hi = max(lo, 0.0), min(hi, path.length)
    s = np.linspace(lo, hi, 600)
    xy = path.point_at(s)
    tangent = np.gradient(xy, axis=0)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) / np.linalg.norm(tangent, axis=1)[:, None]
    ax.plot(xy[:, 0], xy[:, 1], "r--", lw=0.8, label="path")
    for side, sign in ((corridor.left_at(s), 1.0), (corridor.right_at(s), -1.0)):
        wall = np.where(np.isfinite(side), side, np.nan)
        ax.plot(xy[:, 0] + sign * wall * normal[:, 0], xy[:, 1] + sign * wall * normal[:, 1], "k-", lw=2.0)
    ks = np.flatnonzero((v["s"][:n] >= lo) & (v["s"][:n] <= hi))
    # shapes about one formation length apart along the path (at most max_shapes)
    spacing = max((hi - lo) / max_shapes, 1.2 * reach)
    picks, last = [], -np.inf
    for k in ks:
        if v["s"][k] - last >= spacing:
            picks.append(k)
            last = v["s"][k]
    for j, k in enumerate(picks):
        shade = plt.cm.viridis(j / max(len(picks) - 1, 1))
        pos = m.X[k, :, :2]
        for link in fm.links:
            ia, ib = fm.names.index(link.a), fm.names.index(link.b)
            ax.plot(pos[[ia, ib], 0], pos[[ia, ib], 1], "-", color=shade, lw=0.8)
        for p in pos:
            ax.add_patch(Circle(p, r, fill=False, ec=shade, lw=0.8))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x (m)", ylabel="y (m)")
    ax.legend(loc="best", fontsize=8)
    return [float(v["s"][k]) for k in picks]


def links_figure(result) -> "matplotlib.figure.Figure":
    """Link forces over time of a linked run: (a) |F| per connector, (b) its elongation.

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run with links.

    Returns
    -------
    matplotlib.figure.Figure
        Not yet saved.
    """
    links = result.modules.links
    t = result.vrs["t"][: result.n_steps]
    fig, axes = plt.subplots(2, 1, figsize=(12, 6.5), sharex=True, layout="constrained")
    force, stretch = links.force_magnitude, links.stretch
    for j, label in enumerate(links.labels):
        axes[0].plot(t, force[:, j], lw=0.8, label=label)
        axes[1].plot(t, 1e3 * stretch[:, j], lw=0.8, label=label)
    info = result.extra.get("links", {})
    state = "admittance on" if info.get("admittance") else "admittance off"
    axes[0].set(ylabel="|F| (N)",
                title=f"(a) {run_label(result)}: connector forces ({state}, eq (9) reading {info.get('eq9_reading')})")
    axes[0].legend(fontsize=7, ncol=4, loc="best")
    axes[1].set(xlabel="t (s)", ylabel="elongation (mm)", title="(b) connector elongation")
    return fig


def plot_result(result, out_dir, prefix: str | None = None) -> list[FsPath]:
    """Draw and save the figures of a run as ``OUT_DIR/PREFIX_{vrs,lookahead,modules,links}.png``.

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run.
    out_dir : str or path-like
        Folder of the PNG files (created if missing).
    prefix : str, optional
        File name prefix; default :func:`run_label` (the scenario's name, plus the formation's
        and the path's where they are one's own).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    prefix = prefix or run_label(result)
    files = []
    for suffix, fig in result_figures(result).items():
        files.append(FsPath(out_dir) / f"{prefix}_{suffix}.png")
        save_figure(fig, files[-1])
    return files
