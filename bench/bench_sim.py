"""Simulation speed and memory (issues 2 and 3), printed as ratios against peers.

    python bench/bench_sim.py [--repeat N]

* fig6 (VRS alone, ~87 s of motion, 10 Hz): the toolkit's loop vs the same closed loop as a
  discrete-time python-control ``NonlinearIOSystem`` simulated by ``input_output_response``.
* fig10 (9 modules, 64 s, 10 Hz control, 1 kHz plant): the mapped, compiled step vs (a) a
  Python loop over modules calling the same compiled Functions and (b) python-control's
  ``input_output_response`` on the same closed loop; peak RSS of a fig10 run in a fresh process.

Wall times are medians of ``--repeat`` runs after one warm-up (compilation is cached).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

import control
import numpy as np

from vrs_symbolic.sim import loop_parameters, plan_loop, simulate
from vrs_symbolic.sim.compiled import FastFunction
from vrs_symbolic.sim.modules import compiled_module_period
from vrs_symbolic.sim.vrs import _lookahead
from vrs_symbolic.symbolic.loop import formation_step_function, vrs_step_function


def median_time(fn, repeat):
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def vrs_iosys(name="fig6"):
    """fig6's loop as a discrete python-control system: state (x, y, th, v, pid[2], s_prev)."""
    sc, gs, path, _ = plan_loop(name).inputs
    look = FastFunction(_lookahead(sc.law.lookahead, sc.law.reading))
    step = FastFunction(vrs_step_function(sc.vrs_substeps))
    p = gs.pursuit.to_vector()
    look.set("pursuit", p); step.set("pursuit", p); step.set("dt", sc.dt)

    def update(t, x, u, params):
        s_prev = None if x[6] < 0 else x[6]
        s_proj, _, _ = path.project(x[:2], s_prev)
        L_d = float(look(x[3], path.curvature_ahead(s_proj))[0][0])
        target, _ = path.lookahead_point(x[:2], s_proj, L_d)
        rem = path.remaining(s_proj)
        out = step(x[:4], target, rem if np.isfinite(rem) else 1e9, x[4:6])
        return np.concatenate([out[0], out[1], [s_proj]])

    sys_ = control.nlsys(update, None, states=7, inputs=0, outputs=7, dt=sc.dt, name="vrs")
    n = int(round(sc.duration_s / sc.dt))
    x0 = np.array([*sc.initial_pose, sc.initial_speed, 0.0, 0.0, -1.0])
    return lambda: control.input_output_response(sys_, np.arange(n) * sc.dt, 0, x0)


def formation_iosys(name="fig10"):
    """fig10's module loop as a discrete python-control system (VRS motion as the input)."""
    res = simulate(name)
    sc, gs, fm = res.scenario, res.gains, res.formation
    N = fm.n_modules
    opts = sc.law
    period = compiled_module_period(opts, sc.plant_substeps)
    f = FastFunction(formation_step_function(N, opts, sc.plant_substeps, period=period))
    fixed = dict(slots=fm.slots(), gains=gs.module.to_vector(), model=gs.model.to_vector(),
                 plant=np.tile(gs.plant_model.to_vector()[:, None], (1, N)), admittance=gs.admittance.to_vector(), dt=sc.dt)
    for name, v in fixed.items():
        f.set(name, v)
    sizes = (5 * N, 7 * N, 2 * N)

    def update(t, x, u, params):
        X, C, R = np.split(x, np.cumsum(sizes)[:2])
        out = f(X.reshape(5, N, order="F"), C.reshape(7, N, order="F"), R.reshape(2, N, order="F"), u[:3], u[3:5],
                np.zeros((2, N)), np.zeros((2, N)))
        return np.concatenate([out[0], out[1], out[2]])

    K = len(res.vrs)
    U = np.vstack([res.vrs.pose.T, res.vrs["v"], res.vrs["omega"]])
    X0 = res.modules.X[0].T.ravel(order="F")
    R0 = np.zeros((2, N)); R0[0] = res.vrs["th"][0]
    x0 = np.concatenate([X0, np.zeros(7 * N), R0.ravel(order="F")])
    sys_ = control.nlsys(update, None, states=sum(sizes), inputs=5, outputs=sum(sizes), dt=sc.dt, name="modules")
    return lambda: control.input_output_response(sys_, np.arange(K) * sc.dt, U, x0)


def module_loop_runner(name):
    from vrs_symbolic.sim.modules import simulate_modules

    res = simulate(name)
    sc, gs, fm, v = res.scenario, res.gains, res.formation, res.vrs
    X0 = res.modules.X[0]
    vel = np.column_stack([v["v"], v["omega"]])
    return lambda loop: simulate_modules(v.pose, vel, fm.slots(), X0, loop_parameters(sc, gs), dt=sc.dt,
                                         substeps=sc.plant_substeps, options=sc.law, module_loop=loop)


PEAK_RSS = """
import resource, sys
from vrs_symbolic.sim import simulate
simulate('fig10')
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    r = args.repeat
    t6 = median_time(lambda: simulate("fig6"), r)
    t6_ctrl = median_time(vrs_iosys("fig6"), max(1, r // 2))
    print(f"fig6  toolkit loop                 {t6 * 1e3:8.1f} ms   (target < 200 ms)")
    print(f"fig6  python-control iosys         {t6_ctrl * 1e3:8.1f} ms   ratio {t6_ctrl / t6:6.1f}x slower")
    t10 = median_time(lambda: simulate("fig10"), r)
    print(f"fig10 whole run (VRS + 9 modules)  {t10 * 1e3:8.1f} ms   (target < 300 ms)")
    # like with like: the module loop alone, driven by the same VRS motion
    mod = module_loop_runner("fig10")
    t_map = median_time(lambda: mod("map"), r)
    t_loop = median_time(lambda: mod("python"), max(1, r // 2))
    t_ctrl = median_time(formation_iosys("fig10"), max(1, r // 2))
    print(f"fig10 module loop, mapped          {t_map * 1e3:8.1f} ms")
    print(f"fig10 module loop, Python loop     {t_loop * 1e3:8.1f} ms   ratio {t_loop / t_map:6.2f}x slower")
    print(f"fig10 module loop, python-control  {t_ctrl * 1e3:8.1f} ms   ratio {t_ctrl / t_map:6.2f}x slower")
    rss = float(subprocess.run([sys.executable, "-c", PEAK_RSS], capture_output=True, text=True, check=True).stdout.split()[-1])
    print(f"fig10 peak RSS (fresh process)     {rss:8.1f} MB   (target < 300 MB)")


if __name__ == "__main__":
    main()
