"""Figures in the spirit of the paper's Figs. 6-11 (matplotlib, Agg backend, atomic writes)."""

from __future__ import annotations

from pathlib import Path as FsPath

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vrs_symbolic.params import atomic_output  # noqa: E402


def save_figure(fig, path) -> None:
    """Save atomically (:func:`vrs_symbolic.params.atomic_output`: temp file, then rename), then close."""
    path = FsPath(path)
    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)


def _path_xy(path, n=3000):
    s = np.linspace(0.0, path.length, n)
    return np.array([path.point_at(si) for si in s])


def plot_vrs(result, out_dir, prefix: str) -> list[FsPath]:
    """Fig. 6 (path and VRS trajectory; speed and steering) and Fig. 7 (L_d vs speed and curvature)."""
    v = result.vrs
    n = result.n_steps
    t = v["t"][:n]
    files = []
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    xy = _path_xy(result.path)
    axes[0].plot(xy[:, 0], xy[:, 1], "r--", lw=1.2, label="desired path")
    axes[0].plot(v["x"][:n], v["y"][:n], "b-", lw=1.0, label="VRS")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].set_xlabel("x (m)"); axes[0].set_ylabel("y (m)"); axes[0].legend(loc="best")
    axes[0].set_title(f"{result.scenario.name}: path tracking")
    ax = axes[1]
    ax.plot(t, v["v"][:n], "b-", label="v_F (m/s)")
    ax.plot(t, v["v_set"][:n], "c:", label="v_F^d (m/s)")
    ax.set_xlabel("t (s)"); ax.set_ylabel("speed (m/s)")
    ax2 = ax.twinx()
    ax2.plot(t, v["delta"][:n], "m-", lw=0.8, label="delta_F (rad)")
    ax2.set_ylabel("steering (rad)")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [l.get_label() for l in lines], loc="lower right")
    ax.set_title("speed and steering")
    files.append(FsPath(out_dir) / f"{prefix}_vrs.png")
    save_figure(fig, files[-1])
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    axes[0].plot(t, v["L_d"][:n], "k-", label="L_d (m)")
    axes[0].plot(t, v["v"][:n], "b-", lw=0.8, label="v_F (m/s)")
    axes[0].plot(t, 10 * v["kappa"][:n], "g-", lw=0.8, label="10 kappa (1/m)")
    axes[0].set_xlabel("t (s)"); axes[0].legend(loc="best"); axes[0].set_title("look-ahead, speed, curvature")
    axes[1].plot(t, np.abs(v["cross_track"][:n]), "b-")
    axes[1].set_yscale("log"); axes[1].set_xlabel("t (s)"); axes[1].set_ylabel("|cross-track| (m)")
    axes[1].set_title("VRS cross-track error")
    files.append(FsPath(out_dir) / f"{prefix}_lookahead.png")
    save_figure(fig, files[-1])
    return files


def plot_formation(result, out_dir, prefix: str) -> list[FsPath]:
    """Figs. 9-10: (a) trajectories, (b) position errors, (c) velocities, (d) velocity errors."""
    m, v = result.modules, result.vrs
    n = result.n_steps
    t = v["t"][:n]
    names = result.formation.names
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    ax = axes[0, 0]
    xy = _path_xy(result.path)
    ax.plot(xy[:, 0], xy[:, 1], "r--", lw=1.0, label="path")
    ax.plot(v["x"][:n], v["y"][:n], "k-", lw=1.4, label="VRS")
    for i, name in enumerate(names):
        ax.plot(m.X[:, i, 0], m.X[:, i, 1], lw=0.8, label=name)
    ax.set_aspect("equal", adjustable="datalim"); ax.set_xlabel("x (m)"); ax.set_ylabel("y (m)")
    ax.set_title(f"(a) {result.scenario.name}: trajectories"); ax.legend(fontsize=7, ncol=2, loc="best")
    pe, ve = m.position_error, m.speed_error
    ax = axes[0, 1]
    for i, name in enumerate(names):
        ax.plot(t, pe[:, i], lw=0.8, label=name)
    ax.set_yscale("log"); ax.set_ylim(bottom=max(1e-4, float(np.nanmin(pe[pe > 0])) if np.any(pe > 0) else 1e-4))
    ax.set_xlabel("t (s)"); ax.set_ylabel("|p_i - p_i^d| (m)"); ax.set_title("(b) tracking errors")
    ax = axes[1, 0]
    ax.plot(t, v["v"][:n], "k-", lw=1.4, label="VRS")
    for i, name in enumerate(names):
        ax.plot(t, m.X[:, i, 3], lw=0.8, label=name)
    ax.set_xlabel("t (s)"); ax.set_ylabel("v (m/s)"); ax.set_title("(c) velocities")
    ax = axes[1, 1]
    for i, name in enumerate(names):
        ax.plot(t, ve[:, i], lw=0.8, label=name)
    ax.set_xlabel("t (s)"); ax.set_ylabel("v_i - v_r,i (m/s)"); ax.set_title("(d) velocity errors")
    if result.diverged:
        fig.suptitle(f"{result.scenario.name}: DIVERGED at t = {t[-1]:.1f} s", color="red")
    path = FsPath(out_dir) / f"{prefix}_modules.png"
    save_figure(fig, path)
    return [path]


def plot_result(result, out_dir, prefix: str | None = None) -> list[FsPath]:
    prefix = prefix or result.scenario.name
    files = plot_vrs(result, out_dir, prefix)
    if result.modules is not None:
        files += plot_formation(result, out_dir, prefix)
    return files
