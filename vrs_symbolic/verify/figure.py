"""The region figure of ``vrs verify`` (matplotlib): the only part of the verifier that draws.

Imported on demand (``vrs verify --no-figure`` and the library never load matplotlib).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from vrs_symbolic.params import atomic_output, display_path

if TYPE_CHECKING:
    from vrs_symbolic.verify.results import VerificationResult

__all__ = ["region_figure", "write_region_figure", "write_stability_map"]


def _save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG atomically (:func:`vrs_symbolic.params.atomic_output`)."""
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


def write_stability_map(data: dict, path: str | os.PathLike, runs: list[dict] | None = None) -> Path:
    """``vrs verify --map``: spectral radius over (control rate, v_r), one panel per law and inner loop.

    Colour: the spectral radius of the one-period map raised to 0.1 s / T (the map over 0.1 s,
    so rates compare); the black contour is spectral radius 1, the dashed red line the analytic boundary of the
    paper's law for straight motion with ideal tracking (``data["analytic_condition"]``, from
    :func:`~vrs_symbolic.verify.discrete.analytic_straight_line_condition`); ``runs``
    (:func:`vrs_symbolic.verify.stability_map.simulated_runs`) are drawn at (rate, largest
    module v_r): x diverged, o not. Written atomically as PNG.
    """
    laws = data["laws"]
    fig = Figure(figsize=(6 * 2, 4.6 * len(laws)), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = np.atleast_2d(fig.subplots(len(laws), 2, squeeze=False))
    rates, v = data["rates_hz"], data["vr_mps"]
    lo, hi = 0.8, 1.3
    levels = np.unique(np.concatenate([np.linspace(lo, 1.0, 9), np.linspace(1.0, hi, 11)]))
    titles = {"paper": "paper's law eq (21)", "rate_aware": "rate-aware law of the gain set"}
    for row, (name, by_loop) in enumerate(laws.items()):
        for col, (il, rho) in enumerate(by_loop.items()):
            ax = axes[row, col]
            R, Vv = np.meshgrid(rates, v, indexing="ij")
            # rho of the map composed over 0.1 s (rho^(0.1 f)): comparable across rates; 1 stays 1
            rho01 = rho ** (0.1 * R)
            cs = ax.contourf(R, Vv, np.clip(rho01, lo, hi), levels=levels, cmap="coolwarm",
                             norm=TwoSlopeNorm(vmin=lo, vcenter=1.0, vmax=hi))
            if np.nanmin(rho) < 1 < np.nanmax(rho):
                ax.contour(R, Vv, rho, levels=[1.0], colors="k", linewidths=1.5)
            ax.plot(rates, data["analytic_vr_bound_mps"], "r--", lw=1.5,
                    label=f"{data['analytic_condition']} (paper, ideal)")
            for run in [r for r in runs or [] if r.get("law", name) == name]:
                ax.plot(run["rate_hz"], run["vr_max_mps"], "kx" if run["diverged"] else "ko", ms=9, mfc="none",
                        mew=2)
            ax.set(xscale="log", xlabel="control rate (Hz)", ylabel="reference speed v_r (m/s)",
                   ylim=(0, v[-1]), xlim=(rates[0], rates[-1]),
                   title=f"{titles.get(name, name)}\n{il} inner loop, |omega_r| <= {data['omega_r_max']:g} rad/s")
            fig.colorbar(cs, ax=ax, label="spectral radius per 0.1 s, rho^(0.1 s / T) (max over omega_r)",
                         format="%.2f")
            if row == 0 and col == 0:
                if runs:
                    ax.plot([], [], "kx", mew=2, label="simulated run, diverged (largest module v_r)")
                    ax.plot([], [], "ko", mfc="none", mew=2, label="simulated run, not diverged")
                ax.legend(loc="upper left", fontsize=8)
    K = data["K"]
    fig.suptitle(f"vrs verify --map: {display_path(data['source'])}, K = ({K[0]:g}, {K[1]:g}, {K[2]:g}); "
                 "black: spectral radius 1")
    return _save(fig, Path(path))


def write_region_figure(result: VerificationResult, path: str | os.PathLike) -> Path:
    """The region figure (:func:`~vrs_symbolic.verify.figure.region_figure`), written atomically as PNG (matplotlib Agg).

    Parameters
    ----------
    result : VerificationResult
        From :func:`~vrs_symbolic.verify.checks.verify` (its ``figure_data`` holds the maps).
    path : str or path-like
        PNG file; its folder is created. Written to a temporary file in the same folder and
        renamed, so a reader never sees half a figure.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return _save(region_figure(result), Path(path))


def region_figure(result: VerificationResult) -> Figure:
    """Four panels over the operating region (constrained layout, not pyplot-managed).

    (a) max sampled W1dot over (e_x, e_th); (b) spectral radius vs v_r at the control rate;
    (c) largest relative W1 growth per step over (e_y, e_th); (d) stability map in (v_r, omega_r).

    Parameters
    ----------
    result : VerificationResult
        From :func:`~vrs_symbolic.verify.checks.verify` (its ``figure_data`` holds the maps).

    Returns
    -------
    matplotlib.figure.Figure
        With an Agg canvas, ready to save or draw.
    """
    r, fd, d = result.region, result.figure_data, result.to_dict()
    fig = Figure(figsize=(12, 9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2)
    ext_x = [-r.e_xy_max, r.e_xy_max, -r.e_th_max, r.e_th_max]
    ax = axes[0, 0]
    wb = fd.get("w1dot_binned")
    if wb is not None:
        im = ax.imshow(np.where(np.isfinite(wb), wb, np.nan), origin="lower", aspect="auto", extent=ext_x, cmap="viridis")
        fig.colorbar(im, ax=ax, label="max sampled W1dot (m^2/s)")
    at = d["continuous_max_w1dot_at"]
    ax.plot([at["e_x"]], [at["e_th"]], "r*", ms=12, label=f"max {d['continuous_max_w1dot']:.2g}")
    ax.set(xlabel="e_x (m)", ylabel="e_th (rad)", title=f"(a) W1dot, law {result.law} ({d['definiteness']})")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[0, 1]
    for i, w in enumerate(fd["omegas"]):
        if i in (0, len(fd["omegas"]) // 2, len(fd["omegas"]) - 1):
            ax.plot(fd["vr_grid"], fd["rho_map"][i], label=f"omega_r = {w:+.2g} rad/s")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axvline(d["discrete_analytic_straight_vr_bound_mps"], color="C3", ls="--",
               label=f"analytic straight bound {d['discrete_analytic_straight_vr_bound_mps']:.3g} m/s")
    ax.axvspan(r.vr_min, r.vr_max, color="0.9", zorder=0, label="region v_r")
    rho_lo, rho_hi = float(np.min(fd["rho_map"])), float(np.max(fd["rho_map"]))
    ax.set(xlabel="v_r (m/s)", ylabel="spectral radius", title=f"(b) linearised sampled loop at {result.rate_hz:g} Hz",
           ylim=(max(0.0, rho_lo - 0.02), min(2.0, max(1.05, rho_hi + 0.02))))
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    sb = fd.get("w1_step_binned")
    if sb is not None:
        im = ax.imshow(np.where(np.isfinite(sb), sb, np.nan), origin="lower", aspect="auto",
                       extent=[-r.e_xy_max, r.e_xy_max, -r.e_th_max, r.e_th_max], cmap="magma")
        fig.colorbar(im, ax=ax, label="max relative W1 change per step")
    ax.set(xlabel="e_y (m)", ylabel="e_th (rad)", title=f"(c) W1(k+1)/W1(k) - 1 at {result.rate_hz:g} Hz")
    ax = axes[1, 1]
    V, W = np.meshgrid(fd["vr_grid"], fd["omegas"])
    hi = max(1.05, min(2.0, rho_hi))
    lo = min(0.95, rho_lo)
    levels = np.unique(np.concatenate([np.linspace(lo, 1.0, 11), np.linspace(1.0, hi, 11)]))
    cs = ax.contourf(V, W, np.clip(fd["rho_map"], lo, hi), levels=levels, cmap="coolwarm",
                     norm=TwoSlopeNorm(vmin=lo, vcenter=1.0, vmax=hi))
    ax.contour(V, W, fd["rho_map"], levels=[1.0], colors="k")
    fig.colorbar(cs, ax=ax, label="spectral radius", format="%.2f")
    ax.add_patch(Rectangle(
        (r.vr_min, -r.omega_r_max), r.vr_max - r.vr_min, 2 * r.omega_r_max, fill=False, ec="g", lw=2, label="region"))
    ax.set(xlabel="v_r (m/s)", ylabel="omega_r (rad/s)",
           title=f"(d) stable where < 1: v_r < {d['discrete_max_stable_vr_mps']:.3g} m/s over the region")
    ax.legend(loc="upper right", fontsize=8)
    for ax in axes.flat:  # clear of the top tick label (the maps run to the panel edge)
        ax.set_title(ax.get_title(), pad=10)
    fig.suptitle(f"vrs verify: {display_path(result.gains.source)}, K = ({result.gains.module.K_x:g}, {result.gains.module.K_y:g}, "
                 f"{result.gains.module.K_th:g}), {'OK' if result.ok else f'{len(result.violations)} violation(s)'}")
    return fig
