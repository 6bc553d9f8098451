"""Issue 23's targets, each printed as a ratio against a plain numpy fig10 timed in the same run.

    python bench/bench_speed.py [--repeat N] [--trials N] [--skip-cold] [--skip-campaign] [--against REV]

The yardstick (:func:`numpy_fig10`) is a plain numpy closed loop of fig10's size, written here
and used for nothing else: 9 independent (unlinked) tracked modules, 64 s, 10 Hz control, the
plant eqs (15)-(16) integrated by RK4 at 1 kHz (100 substeps per period, vectorised over the
modules), a pure-pursuit VRS on the figure eight with a windowed projection onto a point table,
a kinematic backstepping + velocity loop per module and the +-0.25 m/s speed noise. It is a
timing yardstick only: it is NOT the toolkit's control law (the CasADi Functions are the only
source of that) and none of its numbers are results.

Figures (ratio = toolkit wall time / numpy wall time, so smaller is faster; medians of
``--repeat`` after one warm-up; issue 23's targets in brackets):

* ``simulate("fig10")`` warm, linked (<= 0.025) and with ``links=False``;
* the whole command ``vrs simulate fig10 --no-plots`` warm, linked (<= 0.06) and ``--links off``
  (a fresh interpreter each time: imports, inputs, the cache digest, the run, the outputs);
* the same command cold: an empty compile cache (``VRS_CACHE_DIR`` a fresh folder) (<= 0.15);
* ``vrs campaign fig10 --trials N --no-plots`` per trial (<= 0.012);
* ``vrs --help`` and ``vrs list`` (fresh interpreters), as ratios to ``python -c pass`` (< 0.3 s);
* ``simulate("fig10")`` at each ``--plant-rate`` of the ladder against the 1 kHz reference
  mode (ratio of the two, and the largest module position deviation from the reference, m);
* with ``--reproduce`` (each run takes minutes): ``vrs reproduce`` cold (an empty
  ``VRS_CACHE_DIR``: no compiled Function, no stored result), again with ``--no-cache`` (compile
  cache filled, every computation run: what a change to the code or an input costs), and again
  as it is (the result cache filled: nothing changed) (<= 4), with cold minus each warm (<= 1).

With ``--against REV`` it then times the commands (``python -c pass``, ``vrs --help``, ``vrs list``,
``vrs simulate fig10 --no-plots`` linked, ``--links off`` and cold) of this checkout and of REV
(exported with ``git archive``), interleaved, and prints the ratio this / REV of each.

On the shared 2-core machine absolute times are noise; compare the ratios of one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


# ----------------------------------------------------------------------------------------------
# the numpy yardstick (timing only; see the module docstring)
# ----------------------------------------------------------------------------------------------

def numpy_fig10(seed: int = 1) -> np.ndarray:
    """A plain numpy fig10-sized closed loop (yardstick): returns the final module states (5, 9)."""
    rng = np.random.default_rng(seed)
    dt, substeps, T = 0.1, 100, 64.0
    h = dt / substeps
    # ModelParams defaults: a 30 kg tracked module
    m, I, r, b, L_track = 30.0, 2.0, 0.1, 0.25, 0.5
    mu_roll, mu_turn, c_v, c_w, v_s, w_s, tau_max, g = 0.05, 0.3, 2.0, 1.0, 0.05, 0.05, 20.0, 9.81
    f_roll, m_turn = mu_roll * m * g, mu_turn * m * g * L_track / 4
    # the cross of 9: slot offsets in the VRS frame
    ls = np.array([0, 1, 2, 1, 2, 1, 2, 1, 2], float)
    ths = np.array([0, 0, 0, np.pi / 2, np.pi / 2, np.pi, np.pi, -np.pi / 2, -np.pi / 2])
    off = np.vstack([ls * np.cos(ths), ls * np.sin(ths)])
    # the figure eight as a dense point table with arc length
    tt = np.linspace(0.0, 2 * np.pi / 0.05, 8001)
    P = np.vstack([50 * np.sin(0.05 * tt), 20 * np.sin(0.1 * tt)])
    seg = np.hypot(*np.diff(P, axis=1))
    S = np.concatenate([[0.0], np.cumsum(seg)])
    # VRS state and pursuit gains (v_max 1 m/s as fig10)
    q = np.array([2.0, 5.0, 0.0])
    v, i_prev, v_max, a_max, L0, k_v = 0.0, 0, 1.0, 0.5, 1.0, 1.0
    # modules: state (x, y, th, v, omega) x 9, at their slots
    X = np.zeros((5, 9))
    X[0], X[1] = q[0] + off[0], q[1] + off[1]
    kx, ky, kth, kV = 1.0, 4.0, 2.0, 5.0

    def ode(X, tau_l, tau_r):
        c, s = np.cos(X[2]), np.sin(X[2])
        tl, tr = np.clip(tau_l, -tau_max, tau_max), np.clip(tau_r, -tau_max, tau_max)
        fv = f_roll * np.tanh(X[3] / v_s) + c_v * X[3]
        fw = m_turn * np.tanh(X[4] / w_s) + c_w * X[4]
        return np.vstack([X[3] * c, X[3] * s, X[4], ((tl + tr) / r - fv) / m, (b * (tr - tl) / r - fw) / I])

    for _ in range(int(round(T / dt))):
        # VRS: windowed projection, look-ahead point, pure pursuit, speed ramp, RK4 over the period
        lo, hi = max(0, i_prev - 40), min(P.shape[1], i_prev + 200)
        d2 = (P[0, lo:hi] - q[0]) ** 2 + (P[1, lo:hi] - q[1]) ** 2
        i_prev = lo + int(np.argmin(d2))
        L_d = L0 + k_v * v
        j = min(int(np.searchsorted(S, S[i_prev] + L_d)), P.shape[1] - 1)
        dx, dy = P[0, j] - q[0], P[1, j] - q[1]
        alpha = np.arctan2(dy, dx) - q[2]
        kappa = 2 * np.sin(alpha) / max(np.hypot(dx, dy), 1e-6)
        v = min(v_max, v + a_max * dt)
        w = v * kappa
        for _ in range(10):
            q = q + dt / 10 * np.array([v * np.cos(q[2]), v * np.sin(q[2]), w])
        # modules: slot reference and its velocity, backstepping with measured (noisy) speeds
        c, s = np.cos(q[2]), np.sin(q[2])
        xr, yr = q[0] + c * off[0] - s * off[1], q[1] + s * off[0] + c * off[1]
        vxr, vyr = v * c - w * (s * off[0] + c * off[1]), v * s + w * (c * off[0] - s * off[1])
        v_r, th_r = np.hypot(vxr, vyr), np.arctan2(vyr, vxr + 1e-12)
        ex = np.cos(X[2]) * (xr - X[0]) + np.sin(X[2]) * (yr - X[1])
        ey = -np.sin(X[2]) * (xr - X[0]) + np.cos(X[2]) * (yr - X[1])
        eth = np.arctan2(np.sin(th_r - X[2]), np.cos(th_r - X[2]))
        v_c = v_r * np.cos(eth) + kx * ex
        w_c = w + v_r * (ky * ey + kth * np.sin(eth))
        v_meas = X[3] + rng.uniform(-0.25, 0.25, 9)
        F = m * kV * (v_c - v_meas) + f_roll * np.tanh(X[3] / v_s) + c_v * X[3]
        M = I * kV * (w_c - X[4]) + m_turn * np.tanh(X[4] / w_s) + c_w * X[4]
        tau_l, tau_r = r / 2 * (F - M / b), r / 2 * (F + M / b)
        for _ in range(substeps):  # RK4 at 1 kHz, the torques held over the period
            k1 = ode(X, tau_l, tau_r)
            k2 = ode(X + h / 2 * k1, tau_l, tau_r)
            k3 = ode(X + h / 2 * k2, tau_l, tau_r)
            k4 = ode(X + h * k3, tau_l, tau_r)
            X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return X


# ----------------------------------------------------------------------------------------------
# timing
# ----------------------------------------------------------------------------------------------

def median_time(fn, repeat: int, warm: bool = True) -> float:
    if warm:
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


#: bytecode caching as a user has it (this machine's shells set PYTHONDONTWRITEBYTECODE, which makes
#: every fresh interpreter compile the package's sources again: 0.1-0.2 s of each command)
PYCACHE = tempfile.mkdtemp(prefix="vrs_bench_pycache_")


def fresh_env(extra=None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return {**env, "PYTHONPATH": str(ROOT), "PYTHONPYCACHEPREFIX": PYCACHE, **(extra or {})}


def command(args, env=None):
    """``python -m vrs_symbolic.cli ARGS`` in a fresh interpreter (raises on failure)."""
    env = fresh_env(env)
    return lambda: subprocess.run([sys.executable, "-m", "vrs_symbolic.cli", *args], check=True, env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=str(ROOT))


def row(label: str, seconds: float, reference: float, target: str = "") -> None:
    print(f"  {label:<46} {seconds:8.3f} s   ratio {seconds / reference:7.4f}   {target}", flush=True)


def against(rev: str, repeat: int) -> None:
    """The commands of this checkout against REV's, interleaved (medians of ``repeat``)."""
    with tempfile.TemporaryDirectory(prefix="vrs_bench_rev_") as tmp:
        tree = Path(tmp) / "tree"
        tree.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
        out = os.path.join(tmp, "out")
        sim = ["-m", "vrs_symbolic.cli", "simulate", "fig10", "--no-plots", "--out", out]
        cases = [("python -c pass", ["-c", "pass"], False), ("vrs --help", ["-m", "vrs_symbolic.cli", "--help"], False),
                 ("vrs list", ["-m", "vrs_symbolic.cli", "list"], False), ("vrs simulate fig10 --no-plots", sim, False),
                 ("  --links off", [*sim, "--links", "off"], False), ("  cold (empty compile cache)", sim, True)]
        print(f"this checkout against {rev} (ratio this / {rev}, medians of {repeat}, interleaved):")
        for label, args, cold in cases:
            times = {"this": [], rev: []}
            for i in range(repeat + (0 if cold else 1)):
                for key, root in (("this", ROOT), (rev, tree)):
                    extra = {"PYTHONPATH": str(root)}
                    if cold:
                        extra["VRS_CACHE_DIR"] = os.path.join(tmp, f"cache_{key}_{i}")
                    t0 = time.perf_counter()
                    subprocess.run([sys.executable, *args], check=True, env=fresh_env(extra), cwd=str(root),
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                    if cold or i > 0:  # the first warm round is the warm-up
                        times[key].append(time.perf_counter() - t0)
            a, b = statistics.median(times["this"]), statistics.median(times[rev])
            print(f"  {label:<32} this {a:7.3f} s   {rev} {b:7.3f} s   ratio {a / b:5.2f}", flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--trials", type=int, default=100, help="campaign trials (per-trial time = wall / trials)")
    ap.add_argument("--skip-cold", action="store_true")
    ap.add_argument("--skip-campaign", action="store_true")
    ap.add_argument("--plant-rates", default="1000,500,250", help="plant rates (Hz) of the ladder, the first the reference")
    ap.add_argument("--against", metavar="REV", help="also time the commands against this git revision")
    ap.add_argument("--reproduce", action="store_true", help="also time vrs reproduce cold, --no-cache and warm")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.trials < 1:
        raise ValueError(f"--repeat and --trials: expected positive integers, got {args.repeat!r}, {args.trials!r}")
    from vrs_symbolic.scenarios import load_scenario
    from vrs_symbolic.sim import simulate

    r = args.repeat
    t_np = median_time(numpy_fig10, r, warm=False)
    print(f"numpy yardstick fig10 (9 modules, 64 s, 10 Hz control, 1 kHz RK4 plant): {t_np:.3f} s (median of {r})")
    print("ratio = time / numpy time (smaller is faster); [issue 23 target]")
    rate = load_scenario("fig10").plant_rate_hz
    row(f'simulate("fig10") warm, linked ({rate:g} Hz plant)', median_time(lambda: simulate("fig10"), r), t_np,
        "[<= 0.025]")
    row('  the same in the 1 kHz reference mode', median_time(lambda: simulate("fig10", plant_rate_hz=1000.0), r), t_np)
    row('simulate("fig10", links=False) warm', median_time(lambda: simulate("fig10", links=False), r), t_np)
    t_pass = median_time(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True, env=fresh_env()), max(r, 5))
    print(f"light commands, ratio to python -c pass ({t_pass:.3f} s) [issue 23: < 0.3 s]:")
    for argv in (["--help"], ["list"]):
        t = median_time(command(argv), max(r, 5))
        print(f"  vrs {' '.join(argv):<8} {t:6.3f} s   ratio to python -c pass {t / t_pass:5.2f}", flush=True)
    with tempfile.TemporaryDirectory(prefix="vrs_bench_") as tmp:
        out = os.path.join(tmp, "out")
        row("vrs simulate fig10 --no-plots (whole command)",
            median_time(command(["simulate", "fig10", "--no-plots", "--out", out]), r), t_np, "[<= 0.06]")
        row("  the same with --links off",
            median_time(command(["simulate", "fig10", "--no-plots", "--links", "off", "--out", out]), r), t_np)
        if not args.skip_cold:
            times = []
            for i in range(r):
                cache = os.path.join(tmp, f"cache{i}")
                t0 = time.perf_counter()
                command(["simulate", "fig10", "--no-plots", "--out", out], {"VRS_CACHE_DIR": cache})()
                times.append(time.perf_counter() - t0)
            row("  the same cold (empty compile cache)", statistics.median(times), t_np, "[<= 0.15]")
        if not args.skip_campaign:
            n = args.trials

            def campaign():
                command(["campaign", "fig10", "--trials", str(n), "--no-plots", "--no-progress", "--force",
                         "--out", os.path.join(tmp, "campaign")])()
            t = median_time(campaign, r, warm=False) / n
            row(f"vrs campaign fig10 --trials {n}, per trial", t, t_np, "[<= 0.012]")
    rates = [float(x) for x in args.plant_rates.split(",")]
    ref = simulate("fig10", plant_rate_hz=rates[0])
    t_ref = median_time(lambda: simulate("fig10", plant_rate_hz=rates[0]), r)
    print(f'simulate("fig10", plant_rate_hz=...) against the {rates[0]:g} Hz reference mode ({t_ref:.3f} s):')
    for rate in rates[1:]:
        res = simulate("fig10", plant_rate_hz=rate)
        dev = float(np.max(np.abs(res.modules.X[..., :2] - ref.modules.X[..., :2])))
        t = median_time(lambda rate=rate: simulate("fig10", plant_rate_hz=rate), r)
        print(f"  {rate:6g} Hz: time ratio to {rates[0]:g} Hz {t / t_ref:6.3f} (speed-up {t_ref / t:5.2f}x), "
              f"ratio to numpy {t / t_np:7.4f}, largest module position deviation {dev:.3g} m", flush=True)
    if args.reproduce:
        reproduce_rows(t_np)
    if args.against:
        against(args.against, r)


def reproduce_rows(t_np: float) -> None:
    """``vrs reproduce`` cold, with ``--no-cache`` and warm, one run each (minutes apiece)."""
    with tempfile.TemporaryDirectory(prefix="vrs_bench_reproduce_") as tmp:
        env = {"VRS_CACHE_DIR": os.path.join(tmp, "cache")}
        times = {}
        for label, extra in (("cold", []), ("no-cache", ["--no-cache"]), ("warm", [])):
            t0 = time.perf_counter()
            command(["reproduce", "--out", os.path.join(tmp, f"out_{label}"), *extra], env)()
            times[label] = time.perf_counter() - t0
        row("vrs reproduce cold (empty VRS_CACHE_DIR)", times["cold"], t_np)
        row("  --no-cache (compiled Functions kept)", times["no-cache"], t_np)
        row("  warm (the result cache filled)", times["warm"], t_np, "[<= 4]")
        row("  cold minus --no-cache (the builds)", times["cold"] - times["no-cache"], t_np, "[<= 1]")
        row("  cold minus warm", times["cold"] - times["warm"], t_np, "[<= 1]")


if __name__ == "__main__":
    main()
