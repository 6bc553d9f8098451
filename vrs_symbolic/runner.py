"""``vrs simulate``: one scenario, written as ``metrics.json``, ``trajectory.csv`` and figures."""

from __future__ import annotations

import argparse
import io
import json
import math
from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import atomic_write_text
from vrs_symbolic.sim import simulate


def trajectory_table(result) -> tuple[list[str], np.ndarray]:
    """Columns and rows of ``trajectory.csv``.

    The first two columns are the VRS x and y, so the file is itself a waypoint CSV that
    ``--path`` accepts. Then time, the VRS state and commands, and per module its state,
    its reference (x_r, y_r, th_r, v_r, omega_r), its position error and torques.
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
    return cols, np.column_stack(data)


def write_outputs(result, out_dir, *, plots: bool = True) -> dict:
    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(result)
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    cols, rows = trajectory_table(result)
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    np.savetxt(buf, rows, delimiter=",", fmt="%.9g")
    atomic_write_text(out / "trajectory.csv", buf.getvalue())
    if plots:
        from vrs_symbolic.plots import plot_result

        plot_result(result, out)
    return metrics


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario name (see vrs_symbolic/scenarios) or a scenario TOML file")
    p.add_argument("--path", metavar="FILE.csv", help="run the scenario's controller on this waypoint path instead")
    p.add_argument("--scale", type=float, default=1.0, help="scale factor for --path coordinates (default 1)")
    p.add_argument("--closed", action="store_true", help="treat --path as a closed loop")
    p.add_argument("--gains", metavar="FILE.toml", help="gain set (name in gains/ or a TOML file); default: the scenario's")
    p.add_argument("--formation", metavar="NAME|FILE.toml", help="formation to use instead of the scenario's")
    p.add_argument("--seed", type=int, help="noise seed (default: the scenario's)")
    p.add_argument("--rate", type=float, metavar="HZ", help="control rate (default: the scenario's)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated time bound (default: the scenario's)")
    p.add_argument("--out", metavar="DIR", default="out", help="output folder (default ./out)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")


def run(args) -> int:
    from vrs_symbolic.paths import Path

    for name in ("scale", "rate", "duration"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"--{name}: expected a positive number, got {value!r}")
    path = Path.from_csv(args.path, scale=args.scale, closed=args.closed) if args.path else None
    result = simulate(args.scenario, gains=args.gains, path=path, formation=args.formation, seed=args.seed,
                      control_rate_hz=args.rate, duration_s=args.duration)
    metrics = write_outputs(result, args.out, plots=not args.no_plots)
    keys = ["mean_pos_err_after_5s_m", "max_pos_err_after_5s_m", "vrs_mean_cross_track_after_5s_m",
            "vrs_max_cross_track_m", "steering_total_variation_rad", "diverged", "wall_time_s"]
    summary = ", ".join(f"{k}={metrics[k]:.4g}" if isinstance(metrics[k], float) else f"{k}={metrics[k]}" for k in keys)
    print(f"{metrics['scenario']}: {summary} -> {args.out}")
    return 0
