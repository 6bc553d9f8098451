"""Path geometry per-call times on the figure eight (targets: project < 30 us, look-ahead < 40 us).

    python bench/bench_paths.py
"""

import timeit

import numpy as np

from vrs_symbolic.paths import Path


def main():
    P = Path.from_spec({"kind": "figure_eight"})
    p = P.point_at(50.0) + np.array([0.1, 0.2])
    n = 5000
    for label, fn in (("project(p, s_prev)", lambda: P.project(p, 49.0)),
                      ("lookahead_point", lambda: P.lookahead_point(p, 50.0, 5.0)),
                      ("curvature_ahead", lambda: P.curvature_ahead(50.0))):
        best = min(timeit.repeat(fn, number=n, repeat=5)) / n
        print(f"{label:22s} {best * 1e6:7.1f} us/call")


if __name__ == "__main__":
    main()
