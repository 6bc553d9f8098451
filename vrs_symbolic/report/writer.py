"""REPORT.md itself: its fixed parts (the readings of the paper used, the headings) around the
computed tables and sections, written atomically; and ``metrics.csv``."""

from __future__ import annotations

import io
import platform
from pathlib import Path as FsPath

import casadi as ca

from vrs_symbolic import __version__
from vrs_symbolic.params import atomic_write_text, load_gains
from vrs_symbolic.report.findings import formation_findings, vrs_findings
from vrs_symbolic.report.tables import CLAIM_REPEATS, TABLE_KEYS, claims_table, metrics_table, plant_rate_note

__all__ = ["READINGS", "write_report", "write_metrics_csv"]

READINGS = (
    ("eq (5) look-ahead", "L_d = k_kappa (k_v v_F + L0) tanh(kappa)/kappa, clamped to [L_min, L_max] (default reading; `reading = \"reduction\"` is the alternative)", "symbolic/pursuit.py lookahead_distance"),
    ("eq (5) curvature", "Menger curvature of the path points at s, s + h, s + 2h ahead of the projection, h = max(ds, 0.5 m)", "paths/geometry.py curvature_ahead"),
    ("eq (3) L_d", "the chord to the look-ahead point (equal to L_d when the point is at L_d; stays geometric when the VRS is farther than L_d from the path)", "symbolic/pursuit.py ppc_pid_step_function"),
    ("look-ahead point", "last exit of the circle of radius L_d within s + 3 L_d (at sharp corners the first exit can lie behind the corner)", "paths/geometry.py lookahead_point"),
    ("eq (6)", "v_F^d = max(v_min, v_max exp(-k_delta |delta_F|)), v_min = 0.5 m/s (not in the paper), capped near the end of an open path so that the VRS stops there", "symbolic/pursuit.py"),
    ("PID", "on e = v_F^d - v_F, output = VRS acceleration clamped to +-a_max, conditional-integration anti-windup; k_d = 0 (not given)", "symbolic/pursuit.py pid_speed_step"),
    ("eq (9)", "M_a dv_a/dt + B_a v_a = F_ext on the force vector (reading `vector`; the printed scalar form along phi is `compensation`, the module-velocity form `module_velocity`), one Euler step per control period; F_ext = the sum of the module's link forces at t_k; M_a = 200 kg, B_a = 150 N s/m (not in the paper)", "symbolic/frames.py admitted_reference_function"),
    ("links", "connectors between the module centres as long as the slots are apart, revolute joints at both ends, 2e4 N/m and 800 N s/m (not in the paper); tracks slip sideways against mu_turn m g", "symbolic/links.py, formations/*.toml"),
    ("eq (12)", "omega_r = omega_F (paper; `omega_r = \"heading_rate\"` gives d th_r/dt)", "symbolic/frames.py"),
    ("eq (13)", "th_r held while v_r < 1e-3 m/s; unwrapped so that it is continuous", "symbolic/frames.py reference_heading"),
    ("eq (16)", "Mbar = diag(m, I), Cbar = 0, Bbar = (1/r) [[1, 1], [-b, b]] for tau = (left, right); smoothed Coulomb + viscous rolling force and turning moment", "symbolic/module.py"),
    ("plant", "mass, inertia and resistance 20 % above the nominal model (resistance: force at equal velocity)", "params.py PlantParams"),
    ("eq (25)", "edot_c resolved exactly: sdot = D edot_c + K_s e_c with D = 1 + k_s1 sgn(e_c) z, so edot_c = -K_s e_c / D (`resolution = \"previous\"` uses last step's difference)", "symbolic/smc.py equivalent_torque"),
    ("eq (26)", "tau_sw = -gamma Bbar^-1 Mbar sat(s, eps), eps = 0.2 (not in the paper): on the nominal model sdot = -gamma D sat(s, eps)", "symbolic/smc.py switching_torque"),
    ("Vdot_c", "backward difference of V_c over one control period (what a microcontroller can compute)", "symbolic/smc.py"),
    ("Fig. 9 arrow", "l = (5, 5, 5), th = (0, 2pi/3, -2pi/3): fits the listed initial poses (printed geometry kept as `arrow3-printed`)", "formations/arrow3.toml"),
    ("Fig. 10 start", "heading offsets +0.1 pi for the front modules and -0.1 pi for the rear ones (signs lost in the text)", "scenarios/fig10.toml"),
    ("Fig. 10 noise", "uniform +-0.25 m/s added to each module's measured speed, seeded", "scenarios/fig10.toml"),
    ("Fig. 11 baseline of ref. [4]", "RECONSTRUCTED (the paper gives only k_p = 0.56, k_i = 0.098, k_d = 0.005): each module steers to its own desired point, v_c = v_r + PID(e_x), omega_c = omega_r + PID(phi), phi = bearing of p_i^d blended on the unit circle into the heading error within d_0 = 0.1 m (chosen), same gains on both channels, backward-difference derivative (no filter), rectangle-rule integral; the same ASMC torque layer below it, so only the kinematic layer differs from fig10. These chosen constants are runtime parameters; `fig11-fair` has d_0, the blend exponent and the derivative filter tuned by `vrs tune` (the paper's gains kept), and the 10 % claim is judged against it (section below)", "symbolic/baseline.py, scenarios/fig11-fair.toml"),
)


def write_metrics_csv(results, out_dir: FsPath) -> FsPath:
    """``metrics.csv``: one row per run, the columns of :data:`~vrs_symbolic.report.tables.TABLE_KEYS`."""
    rows = io.StringIO()
    keys = [k for k, _ in TABLE_KEYS]
    rows.write("scenario," + ",".join(keys) + "\n")
    for name, (_, m) in results.items():
        rows.write(name + "," + ",".join("" if m[k] is None else str(m[k]) for k in keys) + "\n")
    path = FsPath(out_dir) / "metrics.csv"
    atomic_write_text(path, rows.getvalue())
    return path


def write_report(results, out_dir: FsPath, *, wall_s: float, sections: dict[str, str],
                 repeats: dict | None = None, findings: dict | None = None, provenance: str | None = None) -> FsPath:
    """Write ``REPORT.md`` (atomically) into ``out_dir``; return its path.

    ``results``: ``{name: (SimResult, metrics)}`` of the runs; ``sections``: ``{title: Markdown}``
    of the sections after the findings, in order; ``repeats``: the claims' runs over seeds
    (:func:`~vrs_symbolic.report.tables.claims_table`); ``findings``: the runs of the formation
    findings (:func:`~vrs_symbolic.report.findings.findings_runs`, computed here when not given);
    ``provenance``: what this run computed and what it read from the result cache
    (:meth:`~vrs_symbolic.report.result_cache.ResultCache.summary`), said on the first line.
    """
    gains = load_gains("paper")
    import control

    buf = io.StringIO()
    w = lambda s="": buf.write(s + "\n")
    w("# vrs-symbolic: reproduction of Wei et al. (2024)")
    w()
    w(f"Generated by `vrs reproduce` (vrs-symbolic {__version__}, casadi {ca.__version__}, python-control "
      f"{control.__version__}, Python {platform.python_version()}) in {wall_s:.0f} s. Gain set `gains/paper.toml` "
      f"(digest `{gains.digest()}`). Every number below comes from "
      + (f"this code on these inputs ({provenance})" if provenance else "this run")
      + "; the per-scenario metrics are in `metrics/`, the figures in `figures/`.")
    w()
    w("## Readings of the paper used")
    w()
    w("The text of the paper lost signs and operators, and leaves several values open ([docs/readings.rst](../docs/readings.rst) "
      "says which reading of each equation the toolkit uses, and why). The toolkit "
      "makes each choice explicit; these are the ones behind every number here.")
    w()
    w("| item | reading used | where |")
    w("|---|---|---|")
    for item, reading, where in READINGS:
        w(f"| {item} | {reading} | `{where}` |")
    w()
    w("## Results")
    w()
    w(metrics_table(results))
    w()
    w("XTE: cross-track error of the VRS. Position error: |p_i - p_i^d| of each module, averaged over modules and time.")
    w()
    w(plant_rate_note(results))
    w()
    w("## The paper's claims next to what was measured")
    w()
    w("Claims the paper makes (its simulations and experiments), each checked as the paper words it: a figure the "
      "paper reports holds within a band around it, a signed figure when it has the paper's sign and a magnitude "
      "within the stated factor of the paper's both ways, a comparison with another scenario as a ratio band or an "
      "ordering; the band is written in the claim.")
    if repeats is not None:
        w()
        w(f"'measured' is the scenario's own run (its seed); the last two columns are {CLAIM_REPEATS} runs of the "
          "scenario that differ only in the seed of its random inputs (a campaign with nothing varied): the metric's "
          "mean with a Student-t 95 % interval, and the runs in which the claim holds, with a Wilson 95 % interval. A "
          "claim against another scenario pairs run k with that scenario's run k. Deterministic: the scenario has no "
          "random input, so every seed gives its one run.")
    w()
    w(claims_table(results, from_paper=True, repeats=repeats))
    w()
    w("## The toolkit's own targets")
    w()
    w("Targets set by the toolkit's issues, not by the paper.")
    w()
    w(claims_table(results, from_paper=False, repeats=repeats))
    w()
    w("## VRS path following (Sec. 4.1, Figs. 6-8)")
    w()
    w(vrs_findings(results))
    w()
    w("![fig6](figures/fig6_vrs.png)")
    w()
    w("## Coordinated motion (Sec. 4.2-4.3, Figs. 9-10, experiments)")
    w()
    w(formation_findings(results, findings))
    w()
    w("![fig10](figures/fig10_modules.png)")
    w()
    for title, text in sections.items():
        w(f"## {title}")
        w()
        w(text)
        w()
    path = out_dir / "REPORT.md"
    atomic_write_text(path, buf.getvalue())
    return path
