"""The exact figure of merit over a grid of gains -- what tuning *can* reach (``vrs landscape``).

::

    from vrs_symbolic.tune.landscape import gain_landscape, landscape_markdown
    print(landscape_markdown(gain_landscape("fig9", "K_x,K_y,K_th", points=12)))

``vrs tune`` answers "which gains are best from here"; this answers the question behind a
missed target: is there *any* gain set in the box that reaches it, with and without the
stability constraint that ``vrs tune`` imposes? Every figure is the scenario's metric (default
``mean_pos_err_after_5s_m``) from an exact :func:`vrs_symbolic.sim.simulate` run, with no
surrogate and no objective weights:

1. **grid**: ``points`` log-spaced values per tuned gain over ``[base / span, base * span]``
   (clipped to the tuner's bounds), the full tensor grid, each point marked feasible or not by
   the tuner's own stability constraints (:func:`vrs_symbolic.tune.tuner.prepare_tuning`:
   Jury conditions of the linearised sampled loop up to the scenario's peak module reference
   speed);
2. **refinement**: CMA-ES on the exact metric from the best grid points, once among feasible
   gains only (an infeasible candidate is repaired, before it is simulated, to the boundary
   point on its segment from the best feasible point so far) and once unconstrained;
3. **scans**: through the best feasible point, each gain alone over relative steps of
   ``scan_step`` (0.5 %): how rugged the metric is at the scale a gradient step works on
   (largest jump between neighbours, number of local minima on the line).

The minimum over a finite grid plus local searches is an upper bound on the true infimum, not
a proof; the JSON records the grid, the searches and their budgets so that the claim can be
checked and extended. Points are simulated in ``workers`` processes.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from vrs_symbolic.tune.tuner import DEFAULT_PARAMS

__all__ = ["LandscapeResult", "gain_landscape", "landscape_markdown", "evidence_section", "DEFAULT_METRIC"]

DEFAULT_METRIC = "mean_pos_err_after_5s_m"
DIVERGED_VALUE = math.inf  # ranking value of a diverged run
SIGNED_METRICS = ("mean_speed_err_mps",)  # a signed mean: minimising it rewards a biased loop


@dataclass
class LandscapeResult:
    """Outcome of :func:`gain_landscape` (all gains in natural units, values in the metric's)."""

    scenario: str
    params: list[str]
    metric: str
    base_gains: dict[str, float]
    axes: dict[str, list[float]]  # grid values per gain
    grid_values: list[float]  # metric at each grid point, C order over the axes (inf: diverged)
    grid_feasible: list[bool]
    best_feasible: dict[str, Any]  # {"gains": {...}, "value": v, "source": "grid" | "refine"}
    best_any: dict[str, Any]
    best_grid_feasible: dict[str, Any]
    best_grid_any: dict[str, Any]
    refinements: list[dict[str, Any]]  # one per local search: start, constrained, evaluations, best
    scans: dict[str, dict[str, Any]]  # gain -> {"relative": [...], "values": [...], "max_jump": ..., "local_minima": n}
    stability: str  # what the constraint imposes
    n_evaluations: int
    wall_time_s: float
    settings: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        def clean(x):
            if isinstance(x, float) and not math.isfinite(x):
                return None  # JSON has no inf: null means "diverged"
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [clean(v) for v in x]
            return x

        return json.dumps(clean(asdict(self)), indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str) -> "LandscapeResult":
        d = json.loads(text)
        d["grid_values"] = [math.inf if v is None else v for v in d["grid_values"]]
        return cls(**d)


def _check(name: str, value, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(f"{name}: expected {expected}, got {value!r}")


def _run_with_bar(run, mesh: np.ndarray, desc: str, stream, workers: int) -> list[float]:
    """``run(mesh)``; on an interactive terminal in chunks, with a progress bar over the points."""
    from vrs_symbolic.progress import ProgressBar, interactive

    if not interactive(stream):
        return run(mesh)
    chunk = max(8, 4 * max(1, int(workers)))
    values: list[float] = []
    with ProgressBar(len(mesh), desc, stream=stream, unit="point", enabled=True) as bar:
        for i in range(0, len(mesh), chunk):
            values += run(mesh[i: i + chunk])
            bar.update(len(mesh[i: i + chunk]))
    return values


class _ExactEvaluator:
    """Metric of an exact simulation at each of a batch of log-gain vectors, on the campaign
    executor (``open_executor``: local processes or dask)."""

    def __init__(self, scenario: str, base, params: Sequence[str], metric: str, workers: int, dask: str | None = None):
        self.scenario, self.base, self.params, self.metric = scenario, base, tuple(params), metric
        self.workers, self.dask = int(workers), dask
        self._executor = None

    def __call__(self, thetas: np.ndarray) -> list[float]:
        jobs = [(self.scenario, self.base, self.params, self.metric, tuple(np.exp(th))) for th in np.atleast_2d(thetas)]
        if (self.workers <= 1 and self.dask is None) or len(jobs) == 1:
            return [_evaluate_point(j) for j in jobs]
        if self._executor is None:
            from vrs_symbolic.campaign.executors import open_executor

            self._executor = open_executor(self.workers, self.dask)  # its workers leave Ctrl-C to us
        size = max(1, len(jobs) // (4 * self._executor.n_workers))
        futures = [self._executor.submit(_evaluate_points, jobs[i:i + size]) for i in range(0, len(jobs), size)]
        return [v for f in futures for v in f.result()]

    def close(self, *, abort: bool = False) -> None:
        """End the workers (``abort``: drop the queued work, e.g. after Ctrl-C)."""
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=abort)
            self._executor = None


def _evaluate_points(jobs) -> list[float]:
    return [_evaluate_point(j) for j in jobs]


def _evaluate_point(job) -> float:
    """One exact run (module level so that worker processes can run it)."""
    from vrs_symbolic.tune.evaluate import evaluate_case

    scenario, base, params, metric, values = job
    m = evaluate_case(scenario, base.with_module_gains(**dict(zip(params, values))))
    if m.get("diverged"):
        return DIVERGED_VALUE
    v = float(m[metric])
    return v if math.isfinite(v) else DIVERGED_VALUE


def _repair(candidate: np.ndarray, anchor: np.ndarray, feasible, iterations: int = 30) -> np.ndarray:
    """``candidate`` if feasible, else the feasible end of a bisection on the segment from the
    feasible ``anchor`` towards it (feasibility is cheap; simulations are not)."""
    if feasible(candidate):
        return candidate
    lo, hi = 0.0, 1.0  # anchor + lo (c - anchor) feasible, + hi infeasible
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if feasible(anchor + mid * (candidate - anchor)):
            lo = mid
        else:
            hi = mid
    return anchor + lo * (candidate - anchor)


def _count_local_minima(values: Sequence[float]) -> int:
    v = np.asarray(values, float)
    n = 0
    for i in range(len(v)):
        left = v[i - 1] if i > 0 else math.inf
        right = v[i + 1] if i + 1 < len(v) else math.inf
        if math.isfinite(v[i]) and v[i] < left and v[i] < right:
            n += 1
    return n


def _max_jump(values: Sequence[float]) -> float:
    v = np.asarray(values, float)
    if not np.all(np.isfinite(v)):
        return math.inf  # a diverged point on the line: an unbounded jump
    return float(np.max(np.abs(np.diff(v)))) if v.size > 1 else 0.0


def gain_landscape(scenario: str, params=DEFAULT_PARAMS, *, gains=None, points: int = 12, span: float = 10.0,
                   bounds=None, refine_evals: int = 200, refine_starts: int = 2, scan_points: int = 41,
                   scan_step: float = 0.005, metric: str = DEFAULT_METRIC, workers: int | None = None, dask: str | None = None, seed: int = 0,
                   evaluate: Callable[[np.ndarray], Sequence[float]] | None = None,
                   feasible: Callable[[np.ndarray], bool] | None = None, progress: bool = True,
                   stream=None) -> LandscapeResult:
    """Grid, refine and scan the exact metric of one scenario over the tuned gains (module doc).

    Parameters
    ----------
    scenario : str
        A coordinated-motion scenario or held-out case label (as for :func:`~vrs_symbolic.tune.tuner.prepare_tuning`).
    params : str or sequence of str
        The gains that vary (ModuleGains names; default :data:`~vrs_symbolic.tune.tuner.DEFAULT_PARAMS`);
        the others stay at ``gains``.
    gains : GainSet or gain-file name, optional
        The base gains (default: the scenario's gain set).
    points : int
        Grid values per gain (>= 2).
    span : float
        The grid covers ``[base / span, base * span]`` per gain (> 1), clipped to ``bounds``.
    bounds : str or mapping, optional
        As for :func:`~vrs_symbolic.tune.tuner.parse_bounds` (default the tuner's box).
    refine_evals : int
        Exact simulations per local search (0: no refinement).
    refine_starts : int
        Local searches per variant (feasible only, unconstrained), from the best grid points.
    scan_points : int
        Points per one-gain scan through the best feasible point (0: no scans).
    scan_step : float
        Relative step of the scans (0.005: 0.5 %).
    metric : str
        A ``metrics.json`` key to minimise (default ``mean_pos_err_after_5s_m``).
    workers : int, optional
        Simulation processes (default: the number of CPUs, at most 8), on the campaign executor.
    dask : str, optional
        Run the simulations on dask.distributed instead: ``"local"`` (a LocalCluster of
        ``workers`` on 127.0.0.1) or a scheduler address ``tcp://HOST:PORT``.
    seed : int
        CMA-ES seed.
    evaluate, feasible : callable, optional
        Replace the exact simulation (``evaluate(thetas[m, n]) -> m values``, thetas are log
        gains) and the stability test (``feasible(theta) -> bool``); for tests.
    progress : bool
        One progress line per stage on ``stream``; on an interactive terminal also a bar over
        the grid points.
    stream : file-like, optional
        Where the progress goes; default stderr.

    Returns
    -------
    LandscapeResult
        The grid, the best points with and without the stability constraint, the refinements
        and the scans (:func:`landscape_markdown` writes it up).

    Raises
    ------
    ValueError
        Bad option values (named), unknown gains or scenario, an unknown metric.
    """
    from vrs_symbolic.metrics import METRIC_KEYS
    from vrs_symbolic.params import GainSet, display_path, load_gains
    from vrs_symbolic.tune.tuner import DEFAULT_BOUNDS, parse_bounds, parse_params

    t0 = time.perf_counter()
    stream = sys.stderr if stream is None else stream
    params = parse_params(params)
    _check("points", points, isinstance(points, int) and points >= 2, "an integer >= 2")
    _check("span", span, isinstance(span, (int, float)) and math.isfinite(span) and span > 1, "a number > 1")
    _check("refine_evals", refine_evals, isinstance(refine_evals, int) and refine_evals >= 0, "an integer >= 0")
    _check("refine_starts", refine_starts, isinstance(refine_starts, int) and refine_starts >= 1, "an integer >= 1")
    _check("scan_points", scan_points, isinstance(scan_points, int) and scan_points >= 0 and scan_points != 1,
           "0 or an integer >= 2")
    _check("scan_step", scan_step, isinstance(scan_step, (int, float)) and 0 < scan_step < 0.5, "a number in (0, 0.5)")
    figures = [k for k in METRIC_KEYS if k.endswith(("_m", "_mps")) and k not in SIGNED_METRICS]
    _check("metric", metric, metric in figures, f"a non-negative error figure of metrics.json ({', '.join(figures)})")
    if workers is None:
        workers = min(os.cpu_count() or 1, 8)
    _check("workers", workers, isinstance(workers, int) and workers >= 1, "an integer >= 1")
    box = parse_bounds(bounds, params) if bounds is not None else {p: DEFAULT_BOUNDS[p] for p in params}

    stability = "supplied by the caller"
    if isinstance(gains, GainSet):
        base = gains
    elif gains is not None:
        base = load_gains(gains)
    else:
        from vrs_symbolic.tune.evaluate import resolve_case
        from vrs_symbolic.tune.tuner import load_scenario_gains

        base = load_scenario_gains(resolve_case(scenario))
    if feasible is None:
        from vrs_symbolic.tune.tuner import prepare_tuning

        setup = prepare_tuning([scenario], params, gains=base, bounds=bounds, gradients=False)
        feasible = setup.problem.is_feasible
        s = setup.stability[0]
        stability = (f"vrs tune's constraints ({setup.stability_source}) at T = {s.dt:g} s up to v_r = "
                     f"{s.v_max * (1 + s.speed_margin):.4g} m/s, |omega_r| <= {s.omega_max:.3g} rad/s")
    own = evaluate is None
    if own:
        evaluate = _ExactEvaluator(scenario, base, params, metric, workers, dask)
    n_eval = 0

    def say(text):
        if progress:
            print(f"vrs landscape: {text} ({time.perf_counter() - t0:.0f} s)", file=stream, flush=True)

    def run(thetas) -> list[float]:
        nonlocal n_eval
        vals = [float(v) for v in evaluate(np.asarray(thetas, float))]
        n_eval += len(vals)
        return [v if math.isfinite(v) else DIVERGED_VALUE for v in vals]

    try:
        base_values = {p: float(getattr(base.module, p)) for p in params}
        lo = np.array([max(base_values[p] / span, box[p][0]) for p in params])
        hi = np.array([min(base_values[p] * span, box[p][1]) for p in params])
        axes = [np.exp(np.linspace(np.log(a), np.log(b), points)) for a, b in zip(lo, hi)]
        mesh = np.stack(np.meshgrid(*[np.log(a) for a in axes], indexing="ij"), axis=-1).reshape(-1, len(params))
        say(f"{scenario}: grid of {len(mesh)} points over {', '.join(f'{p} {a:.3g}..{b:.3g}' for p, a, b in zip(params, lo, hi))}")
        feas = np.array([bool(feasible(th)) for th in mesh])
        values = np.array(_run_with_bar(run, mesh, f"{scenario} grid", stream, workers) if progress
                          else run(mesh))

        def best_of(mask, source):
            idx = np.flatnonzero(mask & np.isfinite(values))
            if idx.size == 0:
                return {"gains": None, "value": math.inf, "source": source}
            i = idx[np.argmin(values[idx])]
            return {"gains": dict(zip(params, np.exp(mesh[i]).tolist())), "value": float(values[i]), "source": source}

        grid_feasible = best_of(feas, "grid")
        grid_any = best_of(np.ones_like(feas), "grid")
        say(f"grid done: best feasible {grid_feasible['value']:.4g}, best overall {grid_any['value']:.4g}, "
            f"{int(feas.sum())} of {len(mesh)} feasible, {int(np.sum(~np.isfinite(values)))} diverged")

        refinements = []
        best = {True: dict(grid_feasible), False: dict(grid_any)}
        if refine_evals > 0:
            import cma

            step = float(np.max((np.log(hi) - np.log(lo)) / (points - 1)))
            for constrained in (True, False):
                mask = (feas if constrained else np.ones_like(feas)) & np.isfinite(values)
                order = np.flatnonzero(mask)[np.argsort(values[mask])][:refine_starts]
                finite = values[np.isfinite(values)]
                reject = 10.0 * (float(finite.max()) + 1.0)  # ranks rejected and diverged candidates last
                for i in order:
                    es = cma.CMAEvolutionStrategy(mesh[i].tolist(), step / 2, {
                        "seed": int(seed) + 1, "verbose": -9, "maxfevals": refine_evals,
                        "bounds": [[math.log(box[p][0]) for p in params], [math.log(box[p][1]) for p in params]]})
                    used, local = 0, {"value": float(values[i]), "theta": mesh[i]}
                    while not es.stop() and used < refine_evals:
                        cand = [np.asarray(c, float) for c in es.ask()]
                        if constrained:  # repair: pull infeasible candidates back to the boundary
                            cand = [_repair(c, local["theta"], feasible) for c in cand]
                        vals = run(cand)
                        used += len(vals)
                        es.tell(cand, [v if math.isfinite(v) else reject for v in vals])
                        for c, v in zip(cand, vals):
                            if v < local["value"]:
                                local = {"value": v, "theta": c}
                    rec = {"constrained": constrained, "start": dict(zip(params, np.exp(mesh[i]).tolist())),
                           "start_value": float(values[i]), "evaluations": used,
                           "best": dict(zip(params, np.exp(local["theta"]).tolist())), "value": local["value"]}
                    refinements.append(rec)
                    if local["value"] < best[constrained]["value"]:
                        best[constrained] = {"gains": rec["best"], "value": local["value"], "source": "refine"}
                say(f"refined ({'feasible only' if constrained else 'unconstrained'}): "
                    f"{best[constrained]['value']:.4g}")
        if best[True]["value"] < best[False]["value"]:
            best[False] = dict(best[True])  # a feasible point is also a point

        scans: dict[str, dict[str, Any]] = {}
        if scan_points and best[True]["gains"] is not None:
            centre = np.log([best[True]["gains"][p] for p in params])
            rel = (1 + scan_step) ** (np.arange(scan_points) - (scan_points - 1) / 2)
            for j, p in enumerate(params):
                line = np.repeat(centre[None, :], scan_points, axis=0)
                line[:, j] += np.log(rel)
                v = run(line)
                scans[p] = {"relative": rel.tolist(), "values": v, "feasible": [bool(feasible(th)) for th in line],
                            "max_jump": _max_jump(v), "local_minima": _count_local_minima(v),
                            "min": float(np.min(v)), "max": float(np.max(v))}
            say("scans done: " + ", ".join(f"{p} max jump {s['max_jump']:.3g}, {s['local_minima']} local minima"
                                          for p, s in scans.items()))
    except BaseException:
        if own:
            evaluate.close(abort=True)
        raise
    if own:
        evaluate.close()

    return LandscapeResult(
        scenario=str(scenario), params=list(params), metric=metric, base_gains=base_values,
        axes={p: a.tolist() for p, a in zip(params, axes)}, grid_values=values.tolist(),
        grid_feasible=feas.tolist(), best_feasible=best[True], best_any=best[False],
        best_grid_feasible=grid_feasible, best_grid_any=grid_any, refinements=refinements, scans=scans,
        stability=stability, n_evaluations=n_eval, wall_time_s=time.perf_counter() - t0,
        settings={"points": points, "span": span, "refine_evals": refine_evals, "refine_starts": refine_starts,
                  "scan_points": scan_points, "scan_step": scan_step, "workers": workers, "seed": seed,
                  "gains_source": display_path(getattr(base, "source", "") or ""),
                  "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")})


def landscape_markdown(result: LandscapeResult, *, target: float | None = None, source: str | None = None) -> str:
    """A REPORT.md paragraph and table for one landscape (``source``: the JSON file's path)."""
    p = result.params
    n_grid = len(result.grid_values)

    def gains_text(g):
        return "—" if not g else ", ".join(f"{k} = {g[k]:.4g}" for k in p)

    def val(v):
        return "diverged" if v is None or not math.isfinite(v) else f"{v:.4g}"

    def best_text(b):
        return "no such point" if not b["gains"] else val(b["value"])

    rows = [
        "| search | feasible only (stable at the control rate) | gains | unconstrained | gains |",
        "|---|---|---|---|---|",
        f"| grid, {n_grid} points | {best_text(result.best_grid_feasible)} | {gains_text(result.best_grid_feasible['gains'])} "
        f"| {best_text(result.best_grid_any)} | {gains_text(result.best_grid_any['gains'])} |",
        f"| grid + CMA-ES refinement | **{best_text(result.best_feasible)}** | {gains_text(result.best_feasible['gains'])} "
        f"| **{best_text(result.best_any)}** | {gains_text(result.best_any['gains'])} |",
    ]
    n_feas = sum(result.grid_feasible)
    n_div = sum(1 for v in result.grid_values if v is None or not math.isfinite(v))
    s = result.settings
    lines = [
        f"`{result.metric}` of `{result.scenario}` from exact simulations over {', '.join(p)} "
        f"(others at `{s.get('gains_source', '?')}`): a {s.get('points')}^{len(p)} log grid over "
        f"[base/{s.get('span'):g}, base x {s.get('span'):g}] ({n_feas} of {n_grid} points feasible, {n_div} diverged), "
        + (f"then CMA-ES from the {s.get('refine_starts')} best grid points of each kind ({s.get('refine_evals')} "
           "simulations each)" if s.get("refine_evals") else "no local refinement")
        + f"; {result.n_evaluations} simulations, {result.wall_time_s:.0f} s on {s.get('workers')} processes, "
        f"{s.get('date', '?')}. Feasible: {result.stability}.",
        "",
        *rows,
        "",
    ]
    if target is not None:
        bf, ba = result.best_feasible["value"], result.best_any["value"]
        lines.append(f"Target <= {target:g}: {'reached' if bf <= target else 'NOT reached'} by a feasible gain set "
                     f"(best {val(bf)}); {'reached' if ba <= target else 'not reached'} without the constraint "
                     f"(best {val(ba)}). A grid and local searches bound the optimum from above; they do not prove "
                     "that nothing better exists between the points.")
        lines.append("")
    if result.scans:
        pct = 100 * s.get("scan_step", 0.005)
        lines.append(f"Ruggedness through the best feasible point, each gain alone in steps of {pct:g} % "
                     f"({s.get('scan_points')} points): "
                     + "; ".join(f"{k}: {val(v['min'])} .. {val(v['max'])}, largest jump between neighbours "
                                 f"{val(v['max_jump'])}, {v['local_minima']} local minima" for k, v in result.scans.items())
                     + ". A gradient method sees a smooth function only where the jumps are small against the value.")
        lines.append("")
    if source:
        lines.append(f"_Source: `{source}`; regenerate with `vrs landscape --scenario {result.scenario} --params "
                     f"{','.join(p)} --points {s.get('points')}"
                     + (f" --target {s['target']:g}" if s.get("target") is not None else "") + f" --file {source}`._")
        lines.append("")
    return "\n".join(lines)


def evidence_section(folder=None) -> str:
    """REPORT.md text from every ``*-landscape.json`` in ``folder`` (default
    ``reports/evidence/`` of the checkout); empty when there is none."""
    from pathlib import Path

    from vrs_symbolic.params import REPO_ROOT, display_path

    folder = Path(folder) if folder is not None else REPO_ROOT / "reports" / "evidence"
    parts = []
    for path in sorted(folder.glob("*-landscape.json")):
        try:
            res = LandscapeResult.from_json(path.read_text())
        except (ValueError, TypeError, KeyError) as exc:  # a report must not die on one stale file
            parts.append(f"_`{path.name}` could not be read: {exc}_\n")
            continue
        parts.append(f"#### `{res.scenario}`: {', '.join(res.params)}\n")
        parts.append(landscape_markdown(res, target=res.settings.get("target"), source=display_path(path)))
    return "\n".join(parts)
