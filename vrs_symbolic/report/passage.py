"""REPORT.md section: through a narrow passage by changing shape while the links hold (issue 21).

For each of :data:`PASSAGE_SCENARIOS` the run of ``vrs reproduce`` (or one made here when the
report's runs do not include it) gives the figures of the section: the planner's time and
whether it slowed the VRS (the schedule's own record), the smallest clearance of a footprint to
a wall, the time outside, the largest connector stretch and the module position error during
the transition (``metrics.json``). :data:`REFUSED_CASE` is planned here: the planner's answer for
a corridor too narrow for every shape of the formation under its links (the station and the
missing width). The figure (:func:`passage_shapes_figure`) draws the walls and the footprints
and links at several stations along each passage.
"""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from vrs_symbolic.report.common import _fmt

__all__ = ["PASSAGE_SCENARIOS", "REFUSED_CASE", "FIGURE_NAME", "HELD_OUT_CASES", "passage_cases", "refused_case",
           "held_out_scenario", "held_out_cases", "passage_shapes_figure", "passage_results", "passage_markdown",
           "section_passage"]

#: The shipped scenarios of issue 21 the section shows.
PASSAGE_SCENARIOS = ("passage-cross9", "passage-arrow3", "passage-arrow3-unlinked")
#: (scenario, width_m): the scenario with its passages replaced by one of this width (same span):
#: the refused example.
REFUSED_CASE = ("passage-cross9", 1.0)
#: The section's figure, in the report's ``figures/``.
FIGURE_NAME = "passage_shapes.png"

_EIGHT = {"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1}
#: Cases no setting of the planner was chosen on: (label, base scenario or None, formation, path
#: spec or None (the base's), passage). ``None`` base: a 60 s run on the path from (0, 0) at 1 m/s.
HELD_OUT_CASES = (
    ("parallel2 on the figure eight", None, "parallel2", _EIGHT, {"s_start_m": 30.0, "s_end_m": 38.0, "width_m": 1.2}),
    ("arrow3-compact, off-centre passage", None, "arrow3-compact", _EIGHT,
     {"s_start_m": 25.0, "s_end_m": 40.0, "width_m": 1.8, "offset_m": 0.3}),
    ("parallel2 at exp1's 135 deg corner", "exp1", "parallel2", None, {"s_start_m": 12.0, "s_end_m": 16.0, "width_m": 1.3}),
    ("arrow3-compact at exp1's 135 deg corner", "exp1", "arrow3-compact", None,
     {"s_start_m": 12.0, "s_end_m": 16.0, "width_m": 2.0}),
)


def passage_cases(results=None) -> list[dict]:
    """One dict per scenario of :data:`PASSAGE_SCENARIOS`: its run, metrics and planner record.

    ``results``: ``{name: (SimResult, metrics)}`` of :func:`vrs_symbolic.report.run_scenarios`;
    a scenario missing from it is simulated here.
    """
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import simulate

    cases = []
    for name in PASSAGE_SCENARIOS:
        if results is not None and name in results:
            result, metrics = results[name]
        else:
            result = simulate(name)
            metrics = compute_metrics(result)
        schedule = result.extra.get("schedule")
        meta = dict(schedule.meta) if schedule is not None else {}
        corridor = result.extra.get("corridor")
        spans = corridor.bounded_spans() if corridor is not None else []
        cases.append({"name": name, "result": result, "metrics": metrics, "formation": result.formation.name,
                      "spans": spans, "width_m": [float(corridor.width_at(0.5 * (a + b))) for a, b in spans],
                      "solve_time_s": meta.get("solve_time_s"), "vrs_slowed": meta.get("vrs_slowed"),
                      "windows": 0 if schedule is None else len(schedule.windows),
                      "vrs_speed_mps": [w.vrs_speed_mps for w in schedule.windows] if schedule is not None else []})
    return cases


def refused_case() -> dict:
    """The planner's answer for :data:`REFUSED_CASE` (its passages at the width given)."""
    from vrs_symbolic.scenarios import load_scenario
    from vrs_symbolic.sim.scenario_plan import plan_scenario

    name, width = REFUSED_CASE
    sc = load_scenario(name)
    narrow = tuple(dict(p, width_m=width) for p in sc.passages)
    result, _ = plan_scenario(sc.replace(passages=narrow))
    return {"name": name, "width_m": width, "feasible": result.feasible, "message": result.message,
            "station_m": result.station_m, "missing_width_m": result.missing_width_m,
            "solve_time_s": result.solve_time_s}


def held_out_scenario(case):
    """The Scenario of one :data:`HELD_OUT_CASES` entry (planned, margin 0.1 m)."""
    from vrs_symbolic.scenarios import Scenario, load_scenario

    label, base, formation, path, passage = case
    schedule = {"plan": True, "margin_m": 0.1}
    if base is not None:
        return load_scenario(base).replace(name=f"{base}-passage", formation=formation, passages=(passage,),
                                           formation_schedule=schedule)
    return Scenario.from_dict({"name": f"{formation}-passage", "formation": formation, "duration_s": 60.0,
                               "gains": "paper", "path": path, "vrs": {"initial_pose": [0.0, 0.0, 0.0]},
                               "overrides": {"pursuit": {"v_max": 1.0, "v_min": 0.2}}, "passage": [passage],
                               "formation_schedule": schedule})


def held_out_cases() -> list[dict]:
    """Each :data:`HELD_OUT_CASES` entry run: its metrics, or the reason it was refused."""
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.params import ParamError
    from vrs_symbolic.sim import simulate

    out = []
    for case in HELD_OUT_CASES:
        row = {"label": case[0], "formation": case[2], "passage": case[4], "metrics": None, "refused": None,
               "fixed_transition_mean_m": None, "replanned_around_vrs": None}
        sc = held_out_scenario(case)
        try:
            result = simulate(sc)
        except ParamError as exc:
            row["refused"] = str(exc)
            out.append(row)
            continue
        row["metrics"] = compute_metrics(result)
        schedule = result.extra.get("schedule")
        if schedule is not None:
            row["replanned_around_vrs"] = schedule.meta.get("replanned_around_vrs")
            # the same formation fixed, without the passage, over the same instants: what the path alone costs
            n = result.n_steps
            s_vrs = np.asarray(result.vrs["s"], float)[:n]
            moving = np.array([schedule.window_at(float(v)) is not None for v in s_vrs])
            fixed = simulate(sc.replace(passages=(), formation_schedule={}))
            if moving.any() and fixed.n_steps >= n:
                row["fixed_transition_mean_m"] = float(np.mean(fixed.modules.position_error[:n][moving]))
        out.append(row)
    return out


def passage_shapes_figure(cases, max_shapes: int = 7):
    """The shape of each case's formation along its (first) passage: one panel per case.

    The walls, the path, and the module footprints and links of the run at up to ``max_shapes``
    stations (darker to lighter with time; :func:`vrs_symbolic.plots.draw_passage`).
    """
    import matplotlib.pyplot as plt

    from vrs_symbolic.plots import draw_passage

    fig, axes = plt.subplots(1, len(cases), figsize=(6.5 * len(cases), 5.2), layout="constrained", squeeze=False)
    for ax, case in zip(axes[0], cases):
        a, b = case["spans"][0]
        stations = draw_passage(ax, case["result"], (a, b), max_shapes)
        case["stations_drawn_m"] = stations
        m = case["metrics"]
        ax.set_title(f"{case['name']} ({case['formation']}): {case['width_m'][0]:.2f} m over s = {a:g}..{b:g} m\n"
                     f"min clearance {_fmt(m['corridor_min_clearance_m'])} m, "
                     f"{len(stations)} shapes from s = {stations[0]:.0f} to {stations[-1]:.0f} m", fontsize=9)
    return fig


def passage_results(results=None) -> dict:
    """What the section shows, computed: ``{"cases": passage_cases(results), "refused":
    refused_case(), "held_out": held_out_cases()}``."""
    return {"cases": passage_cases(results), "refused": refused_case(), "held_out": held_out_cases()}


def section_passage(results=None, figures_dir=None) -> str:
    """The section's markdown; draws :data:`FIGURE_NAME` into ``figures_dir`` (when given, atomically)."""
    from vrs_symbolic.plots import save_figure

    computed = passage_results(results)
    fig = passage_shapes_figure(computed["cases"])
    if figures_dir is not None:
        save_figure(fig, FsPath(figures_dir) / FIGURE_NAME)
    else:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return passage_markdown(computed)


def passage_markdown(computed: dict) -> str:
    """The section's Markdown from :func:`passage_results`."""
    cases, refused = computed["cases"], computed["refused"]
    lines = [
        "The paper's Sec. 5 leaves the narrow section of a path to future work: the fixed VRS cannot pass it. "
        "Here the slots move along the path's arc length (the full eq (8), with the l-dot and theta-dot terms): "
        "`vrs plan` solves one NLP per passage (CasADi Opti + ipopt) for a C2 slot schedule with every link at its "
        "rest length, every footprint a margin inside the walls and the module reference speeds inside what "
        "`vrs verify` certifies at the control rate; the linked simulation runs it with the admittance on.",
        "",
        "| scenario | formation | passage | VRS slowed | min clearance (m) | time outside (s) | "
        "max link stretch (mm) | transition mean / max pos err (m) | diverged | planner (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        m = c["metrics"]
        span = "; ".join(f"{w:.2f} m wide, s = {a:g}..{b:g} m" for (a, b), w in zip(c["spans"], c["width_m"]))
        stretch = m["transition_link_stretch_max_m"]
        slowed = c["vrs_slowed"]
        if slowed:
            slowed = "yes, to " + ", ".join(f"{v:.3g} m/s" for v in c["vrs_speed_mps"] if v is not None)
        # the planner's wall time last (a row's last column is a wall time, as in the metrics table)
        lines.append(f"| `{c['name']}` | `{c['formation']}` | {span} | {_fmt(slowed)} | "
                     f"{_fmt(m['corridor_min_clearance_m'])} | {_fmt(m['corridor_violation_s'])} | "
                     f"{_fmt(None if stretch is None else 1e3 * stretch)} | {_fmt(m['transition_mean_pos_err_m'])} / "
                     f"{_fmt(m['transition_max_pos_err_m'])} | {_fmt(m['diverged'])} | {_fmt(c['solve_time_s'])} |")
    lines += ["", "Planner: the wall time of the NLP solves of the run's own plan (the schedule's `solve_time_s`). "
              "Clearance: the smallest distance from a module footprint to a wall while a module is beside a passage "
              "(negative would be outside). The transition is the arc length over which the schedule moves the slots.",
              "", f"![passage shapes](figures/{FIGURE_NAME})", ""]
    lines += ["", "Cases no setting of the planner was chosen on (margin 0.1 m, the paper's gains, 1 m/s):", "",
              "| case | passage | min clearance (m) | max link stretch (mm) | transition mean pos err (m) | "
              "fixed formation, no passage, same instants (m) | outcome |",
              "|---|---|---|---|---|---|---|"]
    for row in computed["held_out"]:
        p = row["passage"]
        where = f"{p['width_m']:g} m wide, s = {p['s_start_m']:g}..{p['s_end_m']:g} m" + (
            f", centre {p['offset_m']:g} m left" if p.get("offset_m") else "")
        m = row["metrics"]
        if m is None:
            lines.append(f"| {row['label']} | {where} | - | - | - | - | refused before the modules run: {row['refused']} |")
            continue
        stretch = m["transition_link_stretch_max_m"]
        ok = (m["corridor_min_clearance_m"] is not None and m["corridor_min_clearance_m"] >= 0
              and stretch is not None and stretch <= 0.010 and m["transition_mean_pos_err_m"] <= 0.06
              and not m["diverged"])
        again = row.get("replanned_around_vrs")
        replanned = f" (planned again around the VRS as it runs, {again} round(s))" if isinstance(again, int) else ""
        lines.append(f"| {row['label']} | {where} | {_fmt(m['corridor_min_clearance_m'])} | "
                     f"{_fmt(None if stretch is None else 1e3 * stretch)} | {_fmt(m['transition_mean_pos_err_m'])} | "
                     f"{_fmt(row.get('fixed_transition_mean_m'))} | "
                     f"{'the targets of issue 21 met' if ok else 'a target of issue 21 missed'}{replanned} |")
    lines += ["", "The planner places the slots for a VRS on its path. At a point corner pure pursuit cuts the corner "
              "by about as much at any speed (eq (5) keeps L0 at rest), and the module references with it. The VRS "
              "does not depend on the modules, so its run is known first: where it takes a reference past a wall the "
              "schedule is planned again with each slot's corridor constraint written at every control instant for "
              "the VRS pose of that run (`schedule/vrs_aware.py`). A run this cannot mend (the VRS itself too near "
              "a wall) is refused before the modules run, never taken through a wall. The column of the fixed "
              "formation without a passage, over the same instants, is what the path alone costs the tracking: at "
              "a 135 degree corner most of the transition's error is the corner's.", ""]
    name, width = refused["name"], refused["width_m"]
    if refused["feasible"]:
        lines.append(f"`{name}` with its passage {width:g} m wide: the planner found a schedule ({refused['message']}).")
    else:
        lines.append(f"A corridor too narrow for every shape the links allow is refused, with the station and the width "
                     f"missing: `{name}` with its passage {width:g} m wide gives (`vrs plan`, exit 1): \"{refused['message']}\" -- at s = "
                     f"{refused['station_m']:.2f} m, {refused['missing_width_m']:.3f} m missing.")
    return "\n".join(lines)
