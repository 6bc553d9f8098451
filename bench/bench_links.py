"""Linked modules (issue 11): the targets, and the cost of the links, printed.

    python bench/bench_links.py [--repeat N]

* exp2, exp1, fig10 with links: admittance on against off (RMS and max link force, mean module
  position error after 5 s), and the independent modules for reference;
* the straight line (nominal plant, no noise, modules in their slots): RMS link force after
  5 s against 1 % of a module's weight, for every linked formation;
* run time of a linked fig10 against the unlinked fig10, same process, warm compile cache:
  medians of ``--repeat`` runs after one warm-up run each.

Targets (issue 11): exp2 on <= 0.70 x off in RMS link force and <= 1.10 x off in mean error
after 5 s; fig10 linked + admittance mean error after 5 s <= 0.06 m, not diverged; straight
line < 1 % of the weight; linked fig10 time <= 2.5 x unlinked.
"""

from __future__ import annotations

import argparse
import statistics
import time

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.scenarios import SensorModel, load_scenario
from vrs_symbolic.sim import simulate


def median_time(fn, repeat):
    fn()  # warm-up: compiles (or loads the cached build)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def row(label, m):
    return (f"  {label:<14} mean err after 5 s {m['mean_pos_err_after_5s_m']:.4f} m"
            + (f", link force RMS {m['link_force_rms_n']:.1f} N (after 5 s {m['link_force_rms_after_5s_n']:.1f} N),"
               f" max {m['link_force_max_n']:.1f} N, stretch max {1e3 * m['link_stretch_max_m']:.2f} mm"
               if m["link_force_rms_n"] is not None else "")
            + (", DIVERGED" if m["diverged"] else ""))


def on_off(name):
    on = compute_metrics(simulate(name, admittance=True))
    off = compute_metrics(simulate(name, admittance=False))
    free = compute_metrics(simulate(name, links=False))
    print(f"{name}:")
    print(row("admittance on", on)); print(row("admittance off", off)); print(row("unlinked", free))
    print(f"  on/off: RMS link force {on['link_force_rms_n'] / off['link_force_rms_n']:.3f}, "
          f"mean error after 5 s {on['mean_pos_err_after_5s_m'] / off['mean_pos_err_after_5s_m']:.3f}")
    return on, off


def straight_line(formation):
    sc = load_scenario("exp2").replace(
        formation=formation, stick_slip_amplitude=0.0, duration_s=20.0, sensors=SensorModel(),  # no noise
        path={"kind": "line", "start": [0, 0], "heading": 0.0, "length": 200.0},
        overrides={"pursuit": {"v_max": 1.0, "v_min": 0.2}, "plant": {"mass_scale": 1.0, "inertia_scale": 1.0,
                                                                     "friction_scale": 1.0}})
    r = simulate(sc, admittance=True)
    m = compute_metrics(r)
    weight = r.gains.plant_model.m * r.gains.plant_model.g
    print(f"  straight line, {formation}: RMS link force after 5 s {m['link_force_rms_after_5s_n']:.3g} N "
          f"= {100 * m['link_force_rms_after_5s_n'] / weight:.2g} % of the weight {weight:.0f} N")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    on2, off2 = on_off("exp2")
    on_off("exp1")
    on10, _ = on_off("fig10")
    print(f"targets: exp2 force ratio {on2['link_force_rms_n'] / off2['link_force_rms_n']:.3f} (<= 0.70), "
          f"error ratio {on2['mean_pos_err_after_5s_m'] / off2['mean_pos_err_after_5s_m']:.3f} (<= 1.10); "
          f"fig10 linked+admittance {on10['mean_pos_err_after_5s_m']:.4f} m (<= 0.06), diverged={on10['diverged']}")
    for formation in ("cross9", "arrow3-compact", "parallel2"):
        straight_line(formation)
    linked = median_time(lambda: simulate("fig10"), args.repeat)
    free = median_time(lambda: simulate("fig10", links=False), args.repeat)
    print(f"fig10 run time, median of {args.repeat} (warm cache): linked {linked:.3f} s, unlinked {free:.3f} s, "
          f"ratio {linked / free:.2f} (<= 2.5)")


if __name__ == "__main__":
    main()
