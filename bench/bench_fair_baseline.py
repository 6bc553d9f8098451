"""Issue 27: the fair-baseline section of REPORT.md on real runs, the claims rows of the fig11 family, and the
seconds each part takes (wall and CPU; the claims' repeats and the d_0 sweep are what ``vrs reproduce`` adds).

    PYTHONPATH=. python bench/bench_fair_baseline.py [OUT.json]
"""
import json
import sys
import time
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.sim import simulate
from vrs_symbolic.report.tables import repeat_rows, claims_table
from vrs_symbolic.report.fair_baseline import fair_baseline_runs, fair_baseline_markdown
from vrs_symbolic.scenarios import known_scenarios

names = ["fig10", "fig11", "fig11-fair"] + (["fig11-fair-heading"] if "fig11-fair-heading" in known_scenarios() else [])
t = {}
results, repeats = {}, {}
for n in names:
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(n)
    m = compute_metrics(r)
    t[f"run {n}"] = (time.perf_counter() - t0, time.process_time() - c0)
    results[n] = (r, m)
    t0, c0 = time.perf_counter(), time.process_time()
    repeats[n] = repeat_rows(n)
    t[f"repeats {n}"] = (time.perf_counter() - t0, time.process_time() - c0)
t0, c0 = time.perf_counter(), time.process_time()
sweep = fair_baseline_runs()
t["fair_baseline_runs (d0 0.05,0.2,0.5,1.0)"] = (time.perf_counter() - t0, time.process_time() - c0)
md = fair_baseline_markdown(results, repeats, sweep)
print(md)
print()
print(claims_table(results, from_paper=True, repeats=repeats))
print()
for k, (wall, cpu) in t.items():
    print(f"{k:45s} wall {wall:7.2f} s  cpu {cpu:7.2f} s")
if len(sys.argv) > 1:
    json.dump({"timings_s": t, "sweep": {str(k): v for k, v in sweep.items()},
               "single": {n: {k: results[n][1][k] for k in ("mean_pos_err_after_5s_m", "max_pos_err_after_5s_m", "link_force_max_n")} for n in names},
               "repeats": repeats}, open(sys.argv[1], "w"), indent=1, default=float)
