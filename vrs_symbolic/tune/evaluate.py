"""Exact re-simulation of gain sets: training and held-out cases, report rows, REPORT.md section.

Every figure here comes from :func:`vrs_symbolic.sim.simulate` with the exact laws and each
scenario's own control and plant rates (never from the optimisation's surrogate).

A case is a scenario name (``fig9``, ``exp1`` ...) or one of the held-out variants of
:data:`HELDOUT_CASES`, which put a training scenario on another path or give it another
formation, so that "held out" means a trajectory the tuner never saw.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from vrs_symbolic.params import REPO_ROOT, GainSet, load_gains
from vrs_symbolic.scenarios import known_scenarios, load_scenario
from vrs_symbolic.symbolic.layouts import ASMC_STATE

__all__ = [
    "EvaluationCase",
    "HELDOUT_CASES",
    "DEFAULT_HELDOUT",
    "resolve_case",
    "evaluate_case",
    "simulate_case",
    "tuning_report_rows",
    "CaseComparison",
    "verify_summary",
    "VerifySummary",
    "ReferenceRegion",
    "reference_region",
    "region_from_speeds",
    "format_rows_markdown",
    "report_section",
]

METRIC = "mean_pos_err_after_5s_m"


@dataclass(frozen=True)
class EvaluationCase:
    """A scenario, optionally on another path or with another formation.

    Parameters
    ----------
    label : str
        Name used on the command line and in reports (letters, digits, ``-``, ``_``).
    scenario : str
        Base scenario name.
    path_spec : mapping, optional
        A :meth:`~vrs_symbolic.paths.geometry.Path.from_spec` table replacing the scenario's path (the
        VRS then starts on the path's first point, heading along it, at rest; modules in
        their slots).
    formation : str, optional
        A formation name replacing the scenario's (modules start in their slots).
    description : str
    """

    label: str
    scenario: str
    path_spec: Mapping[str, Any] | None = None
    formation: str | None = None
    description: str = ""

    def load(self):
        """(Scenario, Path or None, Formation or None) for :func:`vrs_symbolic.sim.simulate`."""
        from vrs_symbolic.formation import load_formation
        from vrs_symbolic.paths import Path

        sc = load_scenario(self.scenario)
        path = Path.from_spec(dict(self.path_spec)) if self.path_spec is not None else None
        fm = load_formation(self.formation) if self.formation is not None else None
        return sc, path, fm


#: Held-out variants: another path, another formation (built from the paper's scenarios).
HELDOUT_CASES: dict[str, EvaluationCase] = {
    "fig10-lemniscate": EvaluationCase(
        "fig10-lemniscate", "fig10", path_spec={"kind": "lemniscate", "a": 30.0, "name": "lemniscate30"},
        description="fig10's cross of 9 with its speed noise, 1 m/s, on a Bernoulli lemniscate (a = 30 m): another path"),
    "fig9-cross9": EvaluationCase(
        "fig9-cross9", "fig9", formation="cross9",
        description="fig9's path (32) at 5 m/s with the cross of 9 instead of the arrow: another formation"),
    "fig10-arrow3": EvaluationCase(
        "fig10-arrow3", "fig10", formation="arrow3",
        description="fig10's figure eight at 1 m/s with noise, with the arrow of 3 (l = 5 m): another formation"),
}

#: Held-out cases the CLI evaluates by default (those that exist and are not trained on).
DEFAULT_HELDOUT = ("exp1", "fig10-lemniscate", "fig9-cross9")

_SAFE = re.compile(r"[^A-Za-z0-9_-]+")


def safe_key(text: str) -> str:
    """A TOML bare key from a label."""
    return _SAFE.sub("_", str(text)).strip("_") or "case"


def resolve_case(name_or_case) -> EvaluationCase:
    """An :class:`EvaluationCase` from a held-out label, a scenario name or a case.

    Raises
    ------
    ValueError
        Unknown name (the known scenarios and held-out cases are listed).
    """
    if isinstance(name_or_case, EvaluationCase):
        return name_or_case
    name = str(name_or_case)
    if name in HELDOUT_CASES:
        return HELDOUT_CASES[name]
    if name in known_scenarios() or (name.endswith(".toml") and FsPath(name).exists()):
        sc = load_scenario(name)
        return EvaluationCase(safe_key(sc.name), name, description=sc.title)
    raise ValueError(f"unknown scenario or case {name!r}; known scenarios: {known_scenarios()}; "
                     f"held-out cases: {sorted(HELDOUT_CASES)}")


def simulate_case(case, gains: GainSet, *, seed: int | None = None):
    """Exact simulation of one case with one gain set (a :class:`vrs_symbolic.sim.SimResult`).

    The modules run as the scenario runs them (its ``[links]``: linked where the formation has
    links), as the tuner's objective unrolls them.
    """
    from vrs_symbolic.sim import simulate

    case = resolve_case(case)
    sc, path, fm = case.load()
    return simulate(sc, gains=gains, path=path, formation=fm, seed=seed)


def evaluate_case(case, gains: GainSet, *, seed: int | None = None) -> dict[str, Any]:
    """Exact simulation of one case with one gain set: its metrics (``metrics.json`` keys)."""
    from vrs_symbolic.metrics import compute_metrics

    return compute_metrics(simulate_case(case, gains, seed=seed))


def _evaluate_once(case: EvaluationCase, gains: GainSet, runs: dict | None) -> dict[str, Any]:
    if runs is None:
        return evaluate_case(case, gains)
    key = (case.label, gains.digest())
    if key not in runs:
        runs[key] = evaluate_case(case, gains)
    return runs[key]


def _f(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class CaseComparison:
    """One case of :func:`tuning_report_rows`: the paper's (or initial) gains against tuned ones.

    Errors are in metres and None when not finite; ``no_worse`` is True when the tuned run did
    not diverge and its ``metric`` is at most the paper's, or the paper's run diverged.
    """

    case: str
    role: str  # "train" or "held-out"
    description: str
    metric: str
    paper: float | None
    tuned: float | None
    paper_diverged: bool
    tuned_diverged: bool
    paper_max_after_5s_m: float | None
    tuned_max_after_5s_m: float | None
    paper_t_end_s: float | None
    tuned_t_end_s: float | None
    no_worse: bool

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class VerifySummary:
    """What :func:`verify_summary` keeps of ``vrs verify`` on a gain set over a scenario's region.

    ``linear_ok`` is the sampled-data stability of the linearised loop alone (what the tuner
    constrains), ``ok`` every check, including the sampled trajectories from large errors.
    """

    ok: bool
    linear_ok: bool
    rate_hz: float
    vr_max_mps: float
    omega_r_max_radps: float
    max_stable_vr_mps: float
    violated_checks: tuple[str, ...]
    violations: tuple[str, ...]  # the messages, in the order of violated_checks

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {**d, "violated_checks": list(self.violated_checks), "violations": list(self.violations)}


def tuning_report_rows(paper_gains, tuned_gains, train_scenarios: Iterable, heldout: Iterable,
                       *, metric: str = METRIC, runs: dict | None = None) -> list[CaseComparison]:
    """Paper gains against tuned gains, exact simulation, on training and held-out cases.

    Parameters
    ----------
    paper_gains, tuned_gains : GainSet or gain-file name/path
    train_scenarios : iterable of str or EvaluationCase
        The cases the gains were tuned on (role "train").
    heldout : iterable of str or EvaluationCase
        Cases the tuner never saw (role "held-out").
    metric : str
        The metrics key compared (default mean module position error after 5 s).
    runs : dict, optional
        Metrics of exact runs already made, by (case label, gains digest); filled as this
        runs. Runs are deterministic, so a report that compares several tuned sets with the
        same paper gains simulates each paper case once.

    Returns
    -------
    list of CaseComparison
        One per case, training cases first.
    """
    pg = paper_gains if isinstance(paper_gains, GainSet) else load_gains(paper_gains)
    tg = tuned_gains if isinstance(tuned_gains, GainSet) else load_gains(tuned_gains)
    rows = []
    for role, cases in (("train", train_scenarios), ("held-out", heldout)):
        for name in cases:
            case = resolve_case(name)
            mp, mt = (_evaluate_once(case, g, runs) for g in (pg, tg))
            p, t = _f(mp[metric]), _f(mt[metric])
            no_worse = (not mt["diverged"]) and (mp["diverged"] or (t is not None and p is not None and t <= p + 1e-12))
            rows.append(CaseComparison(case=case.label, role=role, description=case.description, metric=metric,
                                       paper=p, tuned=t, paper_diverged=bool(mp["diverged"]),
                                       tuned_diverged=bool(mt["diverged"]),
                                       paper_max_after_5s_m=_f(mp["max_pos_err_after_5s_m"]),
                                       tuned_max_after_5s_m=_f(mt["max_pos_err_after_5s_m"]),
                                       paper_t_end_s=_f(mp["duration_s"]), tuned_t_end_s=_f(mt["duration_s"]),
                                       no_worse=bool(no_worse)))
    return rows


def _cell(x, diverged=False) -> str:
    text = "-" if x is None else f"{x:.4f}"
    return text + (" (diverged)" if diverged else "")


def format_rows_markdown(rows: Sequence[CaseComparison]) -> str:
    """The rows of :func:`tuning_report_rows` as a markdown table."""
    lines = ["| case | role | paper: mean pos err >5 s (m) | tuned: mean pos err >5 s (m) | paper max >5 s (m) | "
             "tuned max >5 s (m) | tuned no worse |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.case} | {r.role} | {_cell(r.paper, r.paper_diverged)} | "
                     f"{_cell(r.tuned, r.tuned_diverged)} | {_cell(r.paper_max_after_5s_m)} | "
                     f"{_cell(r.tuned_max_after_5s_m)} | {'yes' if r.no_worse else 'no'} |")
    return "\n".join(lines)


@dataclass(frozen=True)
class ReferenceRegion:
    """The region of ``vrs verify`` that a run visits: its control rate and module reference motion.

    ``vr_max_mps`` is the ``speed_quantile`` of the module reference speeds (1: the peak),
    ``omega_r_max_radps`` the largest |omega_r| capped at ``omega_r_cap_radps`` (the tuner's
    ``omega_r_max``; the stability constraint is imposed there too), ``omega_r_peak_radps`` the
    uncapped peak.
    """

    label: str
    rate_hz: float
    vr_max_mps: float
    omega_r_max_radps: float
    omega_r_peak_radps: float
    omega_r_cap_radps: float
    speed_quantile: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def region_from_speeds(label: str, dt: float, speeds, rates, *, speed_quantile: float = 1.0,
                       omega_r_max: float = 1.0) -> ReferenceRegion:
    """:class:`ReferenceRegion` from module reference speeds and yaw rates (any shape), m/s and rad/s.

    Raises
    ------
    ValueError
        No positive reference speed (the sampled-data conditions need one), or a bad quantile or cap.
    """
    if not (0 < speed_quantile <= 1):
        raise ValueError(f"speed_quantile: expected a number in (0, 1], got {speed_quantile!r}")
    if not (isinstance(omega_r_max, (int, float)) and math.isfinite(omega_r_max) and omega_r_max >= 0):
        raise ValueError(f"omega_r_max: expected a number of rad/s >= 0, got {omega_r_max!r}")
    speeds, rates = np.asarray(speeds, float).ravel(), np.asarray(rates, float).ravel()
    v_max = float(np.quantile(speeds, speed_quantile)) if speeds.size else 0.0
    if not v_max > 0:
        raise ValueError(f"scenario {label!r}: the module reference speed never exceeds 0, so the sampled-data "
                         "stability conditions cannot be imposed")
    peak = float(np.max(np.abs(rates))) if rates.size else 0.0
    return ReferenceRegion(label=label, rate_hz=1.0 / float(dt), vr_max_mps=v_max,
                           omega_r_max_radps=float(min(omega_r_max, peak)), omega_r_peak_radps=peak,
                           omega_r_cap_radps=float(omega_r_max), speed_quantile=float(speed_quantile))


def reference_region(case, gains=None, *, seed: int | None = None, speed_quantile: float = 1.0,
                     omega_r_max: float = 1.0) -> ReferenceRegion:
    """The region a case's run visits (``vrs verify --scenario``, tune's verification).

    The module reference speeds and yaw rates of eqs (7)-(14) over the case's VRS motion
    (:func:`vrs_symbolic.tune.objective.module_references`, the references the run's modules
    track; they do not depend on the module gains), and its control rate.

    Parameters
    ----------
    case : str or EvaluationCase
        A scenario name, a held-out label (:func:`resolve_case`) or a case.
    gains : GainSet or gain-file name, optional
        Default the scenario's (its overrides are applied).
    seed : int, optional
        Noise seed (default the scenario's).
    speed_quantile, omega_r_max : float
        See :class:`ReferenceRegion`.
    """
    from vrs_symbolic.sim import plan_loop
    from vrs_symbolic.tune.objective import module_references

    ec = resolve_case(case)
    sc, path, fm = ec.load()
    # the case's run as simulate sets it up, for its scenario's duration (a held-out path too)
    plan = plan_loop(sc, gains=gains, path=path, formation=fm, seed=seed, duration_s=sc.duration_s)
    sc = plan.scenario
    if plan.formation is None:
        raise ValueError(f"scenario {sc.name!r} has no formation (VRS only): there is no module reference motion "
                         "to take the region from; pick a coordinated-motion scenario (e.g. fig9, fig10)")
    _, V_r = module_references(sc, plan.gains, plan.formation, plan.drive(), plan.law_options)
    return region_from_speeds(ec.label, sc.dt, V_r[:, :, 0], V_r[:, :, 1], speed_quantile=speed_quantile,
                              omega_r_max=omega_r_max)


def verify_summary(gains: GainSet, rate_hz: float, vr_max: float, omega_r_max: float = 1.0) -> VerifySummary:
    """``vrs verify`` on a gain set over the region a scenario needs (v_r up to its peak).

    Runs every check of :func:`~vrs_symbolic.verify.checks.verify` (with fewer continuous samples than
    the CLI's 10^6).
    """
    from vrs_symbolic import verify

    region = verify.OperatingRegion(vr_max=max(float(vr_max), 1e-3), omega_r_max=max(float(omega_r_max), 1e-3))
    res = verify.verify(gains, rate_hz=rate_hz, region=region, n_samples=10**5, n_starts=4, trajectories=True)
    d = res.to_dict()
    checks = tuple(v.check for v in res.violations)
    return VerifySummary(ok=bool(res.ok), linear_ok="discrete_stability" not in checks, rate_hz=float(rate_hz),
                         vr_max_mps=float(vr_max), omega_r_max_radps=float(omega_r_max),
                         max_stable_vr_mps=float(d["discrete_max_stable_vr_mps"]), violated_checks=checks,
                         violations=tuple(v.message for v in res.violations))


def error_breakdown(scenario, gains: GainSet, *, window_s: float = 15.0) -> dict[str, Any]:
    """Where a scenario's mean module position error after 5 s comes from (exact simulation).

    The window is ``window_s`` seconds from the largest error; ``z`` is the integral of eq (22)
    (the logged controller state). A diverged run returns only ``diverged``.
    """
    from vrs_symbolic.metrics import SETTLE_S, compute_metrics

    if not (math.isfinite(window_s) and window_s > 0):
        raise ValueError(f"window_s: expected a positive number of seconds, got {window_s!r}")
    res = simulate_case(scenario, gains)
    if res.diverged:
        return {"diverged": True}
    m = compute_metrics(res)
    mods = res.modules
    e = mods.position_error
    t = np.arange(len(e)) * res.scenario.dt
    after = t >= SETTLE_S - 1e-9
    k_peak = int(np.argmax(np.where(after[:, None], e, -np.inf).max(axis=1)))
    window = after & (t >= t[k_peak]) & (t < t[k_peak] + window_s)
    z_v, z_omega = (mods.C[:, :, ASMC_STATE.index(n)] for n in ("z_v", "z_omega"))  # the integral of eq (22)
    return {"diverged": False, "mean_pos_err_after_5s_m": m["mean_pos_err_after_5s_m"],
            "peak_m": m["max_pos_err_after_5s_m"],
            "t_peak_s": float(t[k_peak]), "window_s": float(window_s),
            "window_share_of_error": float(e[window].sum() / e[after].sum()),
            "window_share_of_time": float(window.sum() / after.sum()),
            "mean_outside_window_m": float(e[after & ~window].mean()),
            "max_abs_z_v": float(np.abs(z_v).max()), "max_abs_z_omega": float(np.abs(z_omega).max()),
            "torque_saturation_fraction": m["torque_saturation_fraction"]}


def error_breakdown_markdown(scenario: str = "fig9", gains_dir: FsPath | None = None, *, window_s: float = 15.0) -> str:
    """REPORT.md table of :func:`error_breakdown` for every tuned gain file trained on ``scenario``."""
    gains_dir = FsPath(gains_dir) if gains_dir is not None else REPO_ROOT / "gains"
    rows = []
    for path in _tuned_files(gains_dir):
        gs = load_gains(path)
        if scenario not in gs.provenance.get("cases", []):
            continue
        b = error_breakdown(scenario, gs, window_s=window_s)
        tuned = ", ".join(gs.provenance.get("params", []))
        name = path.name + ("` (unverified, not shipped)" if path.parent == UNVERIFIED_TUNED_DIR else "`")
        if b["diverged"]:
            rows.append(f"| `{name} | {tuned} | {gs.module.k_s0:.3g} | {gs.module.gamma:.3g} | diverged | | | | | |")
            continue
        rows.append(f"| `{name} | {tuned} | {gs.module.k_s0:.3g} | {gs.module.gamma:.3g} | "
                    f"{b['mean_pos_err_after_5s_m']:.4f} | {b['peak_m']:.2f} at {b['t_peak_s']:.1f} s | "
                    f"{b['window_share_of_error']:.0%} in {b['window_share_of_time']:.0%} of the time | "
                    f"{b['mean_outside_window_m']:.4f} | {b['max_abs_z_v']:.3g} / {b['max_abs_z_omega']:.3g} | "
                    f"{b['torque_saturation_fraction']:.3f} |")
    if not rows:
        return ""
    head = [f"Where the error of `{scenario}` comes from with each tuned set (exact simulation now; window: {window_s:g} s "
            "from the largest error; z: the integral of eq (22), logged controller state; saturated: the metrics' "
            "torque_saturation_fraction):", "",
            "| gain file | tuned | k_s0 | gamma | mean error >5 s (m) | largest error (m) | error in the window | "
            "mean error outside it (m) | max abs z_v (m) / z_omega (rad) | saturated |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    return "\n".join(head + rows) + "\n"


#: Tuned sets kept as evidence, not shipped: they fail ``vrs verify`` over their own scenarios' region
#: (issue 26: no tuned set ships that fails its own verification). The report still shows them.
UNVERIFIED_TUNED_DIR = REPO_ROOT / "reports" / "evidence" / "tuned-unverified"


def _tuned_files(gains_dir: FsPath, with_unverified: bool = True) -> list[FsPath]:
    """The shipped ``tuned-*.toml`` of ``gains_dir``, then (in a checkout) the unverified ones kept as evidence."""
    files = sorted(gains_dir.glob("tuned-*.toml"))
    if with_unverified and gains_dir == REPO_ROOT / "gains" and UNVERIFIED_TUNED_DIR.is_dir():
        files += sorted(UNVERIFIED_TUNED_DIR.glob("tuned-*.toml"))
    return files


def _shown_name(path: FsPath) -> str:
    """The file's name, and where it lives when it is not shipped."""
    if path.parent == UNVERIFIED_TUNED_DIR:
        return f"{path.name}` (not shipped: fails `vrs verify` over its scenarios' region; in `reports/evidence/tuned-unverified/`)"
    return f"{path.name}`"


def report_section(results=None, *, gains_dir: FsPath | None = None, run_verify: bool = True) -> str:
    """REPORT.md section: every ``gains/tuned-*.toml`` against the paper's gains.

    For each file: what was tuned and how (its provenance), the paper-vs-tuned table on its
    training and held-out cases (exact re-simulation, now), and ``vrs verify`` on the tuned
    gains over each training scenario's reference speeds (now). ``results`` (the report's
    scenario runs) is accepted for the report writer's signature and not needed.
    """
    gains_dir = FsPath(gains_dir) if gains_dir is not None else REPO_ROOT / "gains"
    files = _tuned_files(gains_dir)
    if not files:
        return "_No tuned gain set in `gains/` yet (run `vrs tune`)._"
    paper = load_gains("paper")
    runs: dict = {}  # exact runs by (case, gains digest): the paper cases are shared by every tuned set
    out = ["Gains tuned by `vrs tune` (optimisation over the unrolled closed loop, stability at the control rate as a "
           "constraint). Every number below is re-simulated now with the exact laws and each scenario's own rates; "
           "'paper' is `gains/paper.toml`. Held-out cases were never seen by the tuner. Each case runs as its scenario "
           "says (linked where its formation has links), as in the tuner's objective; a tuned set's provenance may "
           "come from a tuner that still optimised independent modules (its `loop` key says which).", ""]
    for path in files:
        tg = load_gains(path)
        prov = dict(tg.provenance)
        train = list(prov.get("cases", []))
        heldout = list(prov.get("heldout", []))
        params = list(prov.get("params", []))
        shown = ", ".join(f"{k} = {getattr(tg.module, k):.4g}" for k in params)
        out.append(f"### `{_shown_name(path)}")
        out.append("")
        out.append(f"- tuned {shown} with `{prov.get('method', '?')}` on {', '.join(train) or '?'} "
                   f"(noise seeds {prov.get('seeds', '?')}, aggregate {prov.get('aggregate', '?')}"
                   f"{', each case normalised by its start value' if prov.get('normalize') else ''})")
        out.append(f"- objective: {prov.get('objective', '?')}; w_effort = {prov.get('w_effort', '?')}, "
                   f"w_rate = {prov.get('w_rate', '?')}")
        out.append(f"- objective, exact re-simulation: {_num_text(prov.get('objective_before_exact'))} at the start "
                   f"(initial gains projected into the stable set) -> {_num_text(prov.get('objective_after_exact'))}; "
                   f"optimisation {prov.get('optimisation_wall_time_s', '?')} s, {prov.get('evaluations', '?')} "
                   f"evaluations, status: {prov.get('status', '?')}")
        out.append(f"- command: `{prov.get('command', '?')}`")
        out.append("")
        try:
            out.append(format_rows_markdown(tuning_report_rows(paper, tg, train, heldout, runs=runs)))
        except Exception as exc:  # a report must not die on one stale gain file
            out.append(f"_could not re-simulate: {exc}_")
        out.append("")
        if run_verify:
            rates = prov.get("stability_rate_hz", {})
            speeds = prov.get("stability_vr_max_mps", {})
            omegas = prov.get("stability_omega_r_max_radps", {})
            for label, vr in speeds.items():
                try:
                    v = verify_summary(tg, float(rates.get(label, 10.0)), float(vr), float(omegas.get(label, 1.0)) or 1.0)
                except Exception as exc:  # pragma: no cover
                    out.append(f"- `vrs verify` for {label}: failed to run ({exc})")
                    continue
                out.append(f"- `vrs verify` on the tuned gains, {label} (v_r up to {vr:.4g} m/s, {v.rate_hz:g} Hz): "
                           f"linearised sampled loop {'stable' if v.linear_ok else 'NOT stable'} "
                           f"(stable for v_r < {v.max_stable_vr_mps:.4g} m/s); all checks "
                           f"{'pass' if v.ok else 'do not pass: ' + ', '.join(v.violated_checks)}")
            out.append("")
    return "\n".join(out)


def _num_text(x) -> str:
    try:
        return f"{float(x):.5g}"
    except (TypeError, ValueError):
        return str(x)
