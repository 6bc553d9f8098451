"""Cold and warm start of the main job, and the fig10 run, against another revision in one run.

    python bench/bench_cold_start.py [--against REV] [--repeat N] [--skip-install]

For this checkout and, with ``--against``, for REV (exported with ``git archive`` into a
temporary folder), each in a fresh virtual environment that sees this machine's packages
(``--system-site-packages``: the dependencies are not downloaded again) and a fresh, empty
compile cache (``VRS_CACHE_DIR``):

* cold: ``pip install -e . && vrs reproduce`` (wall time, empty compile cache);
* warm: ``vrs reproduce`` again (compile cache filled);
* fig10: median wall time of ``simulate("fig10")`` in one process after a warm-up.

Prints each figure and the ratio against REV. Wall times on a shared 2-core machine are noisy:
compare figures of the same run.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FIG10 = """
import statistics, sys, time
from vrs_symbolic.sim import simulate
simulate("fig10")
times = []
for _ in range(int(sys.argv[1])):
    t0 = time.perf_counter(); simulate("fig10"); times.append(time.perf_counter() - t0)
print(statistics.median(times))
"""


def _export(rev: str, dest: Path) -> Path:
    tree = dest / "tree"
    tree.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    return tree


def _copy_checkout(dest: Path) -> Path:
    tree = dest / "tree"
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files", "--cached", "--others", "--exclude-standard"],
                           check=True, capture_output=True, text=True).stdout.split("\n")
    for name in filter(None, files):
        src = ROOT / name
        if src.is_file():
            (tree / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, tree / name)
    return tree


def _timed(cmd, env, cwd) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, shell=isinstance(cmd, str))
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return time.perf_counter() - t0


def measure(tree: Path, work: Path, repeat: int, install: bool) -> dict[str, float]:
    venv = work / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(VRS_CACHE_DIR=str(work / "cache"), PATH=f"{venv / 'bin'}:{env.get('PATH', '')}", MPLBACKEND="Agg")
    out = str(work / "reports")
    pip = f"{venv / 'bin' / 'pip'} install -q -e . && " if install else ""
    if not install:
        subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "-e", "."], cwd=tree,
                       env=env, check=True, capture_output=True)
    cold = _timed(f"{pip}{venv / 'bin' / 'vrs'} reproduce --out {out}", env, tree)
    warm = _timed(f"{venv / 'bin' / 'vrs'} reproduce --out {out}", env, tree)
    fig10 = float(subprocess.run([str(venv / "bin" / "python"), "-c", FIG10, str(repeat)], env=env, cwd=work,
                                 check=True, capture_output=True, text=True).stdout.split()[-1])
    return {"cold": cold, "warm": warm, "fig10": fig10}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--against", default=None, metavar="REV", help="also measure this git revision")
    ap.add_argument("--repeat", type=int, default=7, help="fig10 runs for the median (default 7)")
    ap.add_argument("--skip-install", action="store_true", help="leave pip install out of the cold time")
    args = ap.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory(prefix="vrs_bench_cold_") as tmp:
        trees = {"this checkout": None}
        if args.against:
            trees[args.against] = args.against
        for label, rev in trees.items():
            work = Path(tmp) / label.replace(" ", "_")
            tree = _export(rev, work) if rev else _copy_checkout(work)
            results[label] = measure(tree, work, args.repeat, not args.skip_install)
            r = results[label]
            print(f"{label:>16}: cold {'pip install -e . && ' if not args.skip_install else ''}vrs reproduce "
                  f"{r['cold']:6.1f} s   warm {r['warm']:6.1f} s   fig10 median {r['fig10'] * 1e3:6.1f} ms", flush=True)
    if args.against:
        a, b = results["this checkout"], results[args.against]
        print(f"ratio this / {args.against}: cold {a['cold'] / b['cold']:.2f}   warm {a['warm'] / b['warm']:.2f}   "
              f"fig10 {a['fig10'] / b['fig10']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
