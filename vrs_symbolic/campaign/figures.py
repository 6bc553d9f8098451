"""Figures of a campaign: the ECDF of the module error, and the error against each varied parameter."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic.campaign.statistics import bounded_mask, ecdf, varied_columns

__all__ = ["plot_campaign"]


def plot_campaign(header: list[str], data: np.ndarray, spec, out_dir) -> list[FsPath]:
    """``ecdf_error.png`` and ``error_vs_<parameter>.png`` into ``out_dir`` (atomic writes).

    Diverged trials are drawn at the right edge of the ECDF (their error is unbounded) and as
    crosses at the top of the scatter plots.
    """
    from vrs_symbolic.plots import plt, save_figure

    out = FsPath(out_dir)
    col = {c: i for i, c in enumerate(header)}
    diverged = data[:, col["diverged"]] != 0
    bounded = bounded_mask(header, data, spec.threshold_m)
    written = []
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for key, label in (("mean_pos_err_after_5s_m", "mean after 5 s"), ("max_pos_err_after_5s_m", "max after 5 s")):
        v = data[:, col[key]].copy()
        v[diverged | np.isnan(v)] = np.inf
        x, p = ecdf(v)
        finite = np.isfinite(x)
        ax.step(x[finite], p[finite], where="post", label=f"{label} ({int((~finite).sum())} diverged)")
    ax.axvline(spec.threshold_m, color="k", ls="--", lw=0.8, label=f"bounded threshold {spec.threshold_m:g} m")
    ax.set_xscale("log")
    ax.set_xlabel("module position error (m)")
    ax.set_ylabel("fraction of trials")
    ax.set_title(f"{len(data)} trials: {int(bounded.sum())} bounded")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    save_figure(fig, out / "ecdf_error.png")
    written.append(out / "ecdf_error.png")
    err = data[:, col["max_pos_err_after_5s_m"]].copy()
    top = np.nanmax(np.where(np.isfinite(err) & ~diverged, err, np.nan)) if (~diverged).any() else 1.0
    err_plot = np.where(diverged | ~np.isfinite(err), top * 1.5, err)
    for c in varied_columns(header, spec):
        fig, ax = plt.subplots(figsize=(6.0, 4.0))
        x = data[:, col[c]]
        ax.scatter(x[bounded], err_plot[bounded], s=8, label="bounded")
        ax.scatter(x[~bounded & ~diverged], err_plot[~bounded & ~diverged], s=10, color="tab:orange",
                   label="above threshold")
        ax.scatter(x[diverged], err_plot[diverged], s=18, marker="x", color="tab:red", label="diverged")
        ax.axhline(spec.threshold_m, color="k", ls="--", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel(c)
        ax.set_ylabel("max module position error after 5 s (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        save_figure(fig, out / f"error_vs_{c}.png")
        written.append(out / f"error_vs_{c}.png")
    return written
