import sys, json, warnings, time
import numpy as np
warnings.filterwarnings("ignore")
from vrs_symbolic.params import load_gains
from vrs_symbolic.sim import simulate
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.tune.evaluate import resolve_case
from scipy import stats

def run(case, gs, seed):
    sc, path, fm = resolve_case(case).load()
    if path is None and case.endswith(".toml"):
        from vrs_symbolic.paths import Path
        path = Path.from_spec({k: v for k, v in sc.path.items() if k != "_base_dir"})  # centre line only: a csv track's widths are no corridor here
    return compute_metrics(simulate(sc, gains=gs, path=path, formation=fm, seed=seed))["mean_pos_err_after_5s_m"]

def compare(cases, gA, gB, seeds, labels=("A","B")):
    out = {}
    for c in cases:
        a = np.array([run(c, gA, k) for k in seeds]); b = np.array([run(c, gB, k) for k in seeds])
        d = b - a; n = len(d)
        h = stats.t.ppf(0.975, n-1) * d.std(ddof=1)/np.sqrt(n) if n > 1 else np.nan
        print(f"{c}: {labels[0]} {a.mean():.4f}  {labels[1]} {b.mean():.4f}  diff {d.mean():+.4f} [{d.mean()-h:+.4f}, {d.mean()+h:+.4f}]  per-seed {np.round(d,4).tolist()}", flush=True)
        out[c] = dict(a=a.tolist(), b=b.tolist())
    return out

if __name__ == "__main__":
    gA = load_gains(sys.argv[1]); gB = load_gains(sys.argv[2])
    cases = sys.argv[3].split(","); seeds = range(int(sys.argv[4]))
    t=time.time(); compare(cases, gA, gB, seeds, (sys.argv[1], sys.argv[2])); print("time", time.time()-t)
