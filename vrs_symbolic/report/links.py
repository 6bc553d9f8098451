"""REPORT.md section: physically linked modules, admittance on against off (eqs (9)-(10), issue 11)."""

from __future__ import annotations

import warnings

from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import load_gains
from vrs_symbolic.report.common import _fmt
from vrs_symbolic.sim import GainsOverriddenWarning, simulate

__all__ = ["LINKED_SCENARIOS", "linked_names", "links_comparison", "links_markdown", "section_links"]


#: The scenarios whose linked runs the section compares (those of them the report ran).
LINKED_SCENARIOS = ("fig10", "exp1", "exp2")


def linked_names(results) -> list[str]:
    """The scenarios of :data:`LINKED_SCENARIOS` among ``results`` that ran with links."""
    return [n for n in LINKED_SCENARIOS if n in results and results[n][0].modules is not None
            and results[n][0].modules.links is not None]


def links_comparison(results) -> dict | None:
    """What the section shows besides the report's runs; None when no linked scenario was run.

    ``{"runs": {name: (admittance on, admittance off, independent modules)}`` (metrics; the
    report's own run is one of the first two), ``"stability"`` (eq (9)'s Euler step at the first
    scenario's rate), ``"passivity"`` (of its linked plant), ``"light"`` (its metrics with the
    earlier placeholder M_a = 20 kg, B_a = 40 N s/m), ``"admittance"`` (the paper's eq (9) gains)}``.
    """
    from vrs_symbolic.verify.links import admittance_discrete_stability, linked_plant_passivity

    names = linked_names(results)
    if not names:
        return None
    gains = load_gains("paper")
    runs = {}
    for name in names:
        result, own = results[name]
        adm_default = result.extra.get("links", {}).get("admittance")
        other = compute_metrics(simulate(name, admittance=not adm_default))
        off, on = (other, own) if adm_default else (own, other)
        runs[name] = (on, off, compute_metrics(simulate(name, links=False)))
    first = results[names[0]][0]
    fm = first.formation
    light = gains.with_overrides({"admittance": {"M_a": 20.0, "B_a": 40.0}})
    with warnings.catch_warnings():  # the scenario's own gains with two values changed: its overrides apply
        warnings.simplefilter("ignore", GainsOverriddenWarning)
        light_m = compute_metrics(simulate(names[0], gains=light, admittance=True))
    return {"runs": runs, "stability": admittance_discrete_stability(gains.admittance, first.scenario.dt),
            "passivity": linked_plant_passivity(fm.n_modules, fm.link_pairs(), fm.link_parameters(), n_samples=2000),
            "light": light_m, "admittance": gains.admittance}


def section_links(results) -> str:
    """Physically linked modules (issue 11): admittance on against off, with the independent modules."""
    return links_markdown(results, links_comparison(results))


def links_markdown(results, computed: dict | None) -> str:
    """The section's Markdown from the report's runs and :func:`links_comparison`."""
    if computed is None:
        return "_No linked scenario was run._"
    names = list(computed["runs"])
    fms = {n: results[n][0].formation for n in names}
    links = [k for fm in fms.values() for k in fm.links]

    def span(values, unit):  # the shipped value, or its range over the formations' links
        lo, hi = min(values), max(values)
        return f"{lo:g} {unit}" if lo == hi else f"{lo:g}-{hi:g} {unit}"
    free = all(k.rot_stiffness_nm_per_rad == 0 for k in links)
    lines = [
        "The formations of " + ", ".join(f"`{n}` (`{fm.name}`, {fm.n_links} link{'' if fm.n_links == 1 else 's'})" for n, fm in fms.items())
        + " are linked (`formations/*.toml`): connectors of stiffness "
        + span([k.stiffness_n_per_m for k in links], "N/m") + " and damping " + span([k.damping_ns_per_m for k in links], "N s/m")
        + (", revolute joints free about the vertical axis (as in the paper)" if free else "")
        + f" (not in the paper: a bushed coupling that deflects {1e3 * 100.0 / max(k.stiffness_n_per_m for k in links):.0f} mm "
        "or more under 100 N). The tracks slip sideways against the ground "
        "(mu_turn m g), see `symbolic/links.py`. Each module senses the sum of its link forces at the control rate; "
        f"eq (9) runs on it (reading `{results[names[0]][0].scenario.law.admittance}`) and eq (10) adds v_a to "
        "eq (8). Forces are sampled at the control instants.",
        "",
        "| scenario | run | mean pos err >5 s (m) | link force RMS (N) | RMS >5 s (N) | max (N) | max elongation (mm) | diverged |",
        "|---|---|---|---|---|---|---|---|",
    ]
    ratios = []
    for name in names:
        on, off, free = computed["runs"][name]
        for label, m in (("admittance on", on), ("admittance off", off), ("independent modules", free)):
            linked = m["link_force_rms_n"] is not None
            lines.append(f"| `{name}` | {label} | {_fmt(m['mean_pos_err_after_5s_m'])} | {_fmt(m['link_force_rms_n'])} | "
                         f"{_fmt(m.get('link_force_rms_after_5s_n'))} | {_fmt(m['link_force_max_n'])} | "
                         f"{_fmt(1e3 * m['link_stretch_max_m']) if linked else '-'} | {_fmt(m['diverged'])} |")
        ratios.append((name, on["link_force_rms_n"] / off["link_force_rms_n"],
                       on["mean_pos_err_after_5s_m"] / off["mean_pos_err_after_5s_m"]))
    lines.append("")
    lines.append("Admittance on / off: " + "; ".join(
        f"`{n}` RMS link force {f:.2f} x, mean error after 5 s {e:.2f} x" for n, f, e in ratios) + ". "
        + " ".join(f"In `{n}` the admittance " + ("lowers" if f < 0.95 else "does not lower" if f <= 1.05 else "raises")
                   + " the link force." for n, f, _ in ratios))
    stab, pas, light_m = computed["stability"], computed["passivity"], computed["light"]
    fm = results[names[0]][0].formation
    a = computed["admittance"]
    lines += ["", f"Eq (9) at {1 / results[names[0]][0].scenario.dt:g} Hz with M_a = {a.M_a:g} kg, B_a = {a.B_a:g} N s/m: "
              f"dt B_a / M_a = {stab.ratio:.3f} "
              f"({'< 2: the Euler step is stable' if stab.stable else '>= 2: the Euler step is UNSTABLE'}; Euler pole "
              f"{stab.euler_pole:.3f}, exact discretisation {stab.exact_pole:.3f}). The loop through the links and the "
              f"module controllers is another matter: with the earlier placeholder M_a = 20 kg, B_a = 40 N s/m "
              f"(dt B_a / M_a = 0.2, stable on its own) `{names[0]}` reaches a mean error after 5 s of "
              f"{_fmt(light_m['mean_pos_err_after_5s_m'])} m and an RMS link force of {_fmt(light_m['link_force_rms_n'])} N. "
              "Passivity of the linked plant without "
              f"torques and ground resistance (`{fm.name}`, {pas.n_samples} random states): dE/dt + sum c (d|d|/dt)^2 "
              f"<= {pas.max_residual:.1e} W against damper powers up to {pas.scale:.1e} W; max dE/dt "
              f"{pas.max_energy_rate:.3g} W ({'passive' if pas.passive else 'NOT passive'}).",
              "", f"![links](figures/{names[-1]}_links.png)"]
    return "\n".join(lines)
