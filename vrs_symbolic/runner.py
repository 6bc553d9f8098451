"""One simulated scenario written as ``metrics.json``, ``trajectory.csv`` and figures (``vrs simulate``)."""

from __future__ import annotations

import io
import json
from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import atomic_write_text

#: Components of each link's columns in ``trajectory.csv``: force vector (N), its magnitude (N), stretch (m).
LINK_COLUMN_COMPONENTS = ("fx", "fy", "force", "stretch")


def link_column(label: str, component: str) -> str:
    """The ``trajectory.csv`` column of one link quantity: ``link_<a>-<b>_<component>``.

    ``label`` is the link's ``a-b`` label (:attr:`vrs_symbolic.formation.Link.label`); the one
    place that names these columns (``vrs animate`` reads them back through it).
    """
    return f"link_{label}_{component}"


def trajectory_table(result) -> tuple[list[str], np.ndarray]:
    """Columns and rows of ``trajectory.csv``.

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run.

    Returns
    -------
    columns : list of str
        The header.
    rows : ndarray, shape (K, len(columns))
        One row per control instant.

    Notes
    -----
    The first two columns are the VRS x and y, so the file is itself a waypoint CSV that
    :meth:`vrs_symbolic.paths.Path.from_csv` reads. Then time, the VRS state and commands,
    and per module its state, its reference (x_r, y_r, th_r, v_r, omega_r), its position error
    and torques; with links, per module the sensed F_ext and phi, and per link ``a-b`` the
    connector force on module a (``_fx``, ``_fy`` world frame, N; ``_force`` its magnitude) and
    the elongation (``_stretch``, m).
    """
    v, n = result.vrs, result.n_steps
    cols = ["vrs_x", "vrs_y", "t", "vrs_th", "vrs_v", "vrs_omega", "delta", "v_set", "accel", "L_d", "kappa",
            "cross_track", "s"]
    data = [v[c.removeprefix("vrs_") if c.startswith("vrs_") else c][:n] for c in cols]
    if result.modules is not None:
        m = result.modules
        pe = m.position_error
        for i, name in enumerate(result.formation.names):
            for j, comp in enumerate(("x", "y", "th", "v", "omega")):
                cols.append(f"{name}_{comp}"); data.append(m.X[:, i, j])
            for j, comp in enumerate(("x_r", "y_r", "th_r")):
                cols.append(f"{name}_{comp}"); data.append(m.logs["q_r"][:, i, j])
            for j, comp in enumerate(("v_r", "omega_r")):
                cols.append(f"{name}_{comp}"); data.append(m.logs["V_r"][:, i, j])
            cols.append(f"{name}_pos_err"); data.append(pe[:, i])
            for j, comp in enumerate(("tau_left", "tau_right")):
                cols.append(f"{name}_{comp}"); data.append(m.logs["tau"][:, i, j])
        if m.links is not None:
            L = m.links
            for i, name in enumerate(result.formation.names):
                for j, comp in enumerate(("F_ext", "phi")):
                    cols.append(f"{name}_{comp}"); data.append(L.measured[:, i, j])
            force, stretch = L.force_magnitude, L.stretch
            for j, label in enumerate(L.labels):
                for comp, series in (("fx", L.force[:, j, 0]), ("fy", L.force[:, j, 1]), ("force", force[:, j]),
                                     ("stretch", stretch[:, j])):
                    cols.append(link_column(label, comp)); data.append(series)
    return cols, np.column_stack(data)


def write_outputs(result, out_dir, *, plots: bool = True) -> dict:
    """Write ``metrics.json``, ``trajectory.csv``, ``path.csv`` and (with ``plots``) the figures.

    ``path.csv`` is the desired path, sampled (a waypoint CSV): what ``vrs animate`` draws; with a
    corridor, ``corridor.csv`` holds its walls (left and right x, y; NaN where unbounded).

    Parameters
    ----------
    result : SimResult
        A :func:`vrs_symbolic.sim.simulate` run.
    out_dir : str or path-like
        Folder to write into (created if missing); the files are written atomically.
    plots : bool
        Also draw the figures.

    Returns
    -------
    dict
        The metrics written to ``metrics.json``.
    """
    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(result)
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    cols, rows = trajectory_table(result)
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    np.savetxt(buf, rows, delimiter=",", fmt="%.9g")
    atomic_write_text(out / "trajectory.csv", buf.getvalue())
    result.path.save_csv(out / "path.csv")
    corridor = result.extra.get("corridor")
    if corridor is not None and corridor.bounded:  # issue 21: the walls, for vrs animate
        from vrs_symbolic.paths.corridor import wall_points

        left, right = wall_points(result.path, corridor)
        rows = np.column_stack([left, right])
        buf = io.StringIO()
        buf.write("left_x_m,left_y_m,right_x_m,right_y_m\n")
        np.savetxt(buf, rows, delimiter=",", fmt="%.9g")
        atomic_write_text(out / "corridor.csv", buf.getvalue())
    if plots:
        from vrs_symbolic.plots import plot_result

        plot_result(result, out)
    return metrics
