"""Simulate scenarios and compare compute_metrics with the committed reports/metrics/*.json (wall_time_s left out).

    python bench/compare_metrics.py [all|NAME,NAME] [off]

``off`` runs with links=False (the independent modules): then only keys added since the JSON
was written (null) and the config should differ. Prints IDENTICAL or each difference, then the
largest |difference| of each numeric metric over the scenarios (list indices folded: per_module[*]),
and of the metrics in metres (keys ending _m) over all of them.
"""
import json
import re
import sys
from pathlib import Path
from vrs_symbolic.sim import simulate
from vrs_symbolic.metrics import compute_metrics

NEW_KEYS = {"link_force_rms_n", "link_force_max_n", "link_stretch_max_m", "per_link"}
def diff(a, b, path=""):
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k == "wall_time_s": continue
            if k not in a: out.append(f"{path}/{k}: missing in committed (new: {str(b[k])[:60]})"); continue
            if k not in b: out.append(f"{path}/{k}: missing in new"); continue
            out += diff(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)): out += diff(x, y, f"{path}[{i}]")
    elif a != b:
        out.append(f"{path}: {a!r} -> {b!r}")
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
            key = re.sub(r"\[\d+\]", "[*]", path)
            LARGEST[key] = max(LARGEST.get(key, 0.0), abs(b - a))
    return out

LARGEST = {}  # metric -> largest |new - committed| over the scenarios

kw = {}
if len(sys.argv) > 2 and sys.argv[2] == "off": kw = {"links": False}
names = sys.argv[1].split(",") if len(sys.argv) > 1 and sys.argv[1] != "all" else [p.stem for p in sorted(Path("reports/metrics").glob("*.json"))]
for name in names:
    ref = json.loads(Path(f"reports/metrics/{name}.json").read_text())
    new = json.loads(json.dumps(compute_metrics(simulate(name, **kw))))
    before = dict(LARGEST)
    LARGEST.clear()
    d = diff(ref, new)
    metres = max([v for k, v in LARGEST.items() if k.endswith("_m")], default=0.0)
    for k, v in before.items():
        LARGEST[k] = max(v, LARGEST.get(k, 0.0))
    print(name, "IDENTICAL" if not d else f"{len(d)} differences, the largest in metres {metres:.3g} m", *d[:12],
          sep="\n  ", flush=True)
if LARGEST:
    print("largest |difference| per metric:")
    for key, value in sorted(LARGEST.items(), key=lambda kv: -kv[1]):
        print(f"  {key}: {value:.3g}")
    metres = [v for k, v in LARGEST.items() if k.endswith("_m")]
    print(f"largest over the metrics in metres: {max(metres):.3g} m" if metres else "no metric in metres differs")
