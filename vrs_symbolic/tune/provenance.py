"""What a tuned gain file records: the ``[provenance]`` table (:func:`build_provenance`) and ``vrs
verify`` on the tuned set over each region (:func:`verify_tuned`)."""

from __future__ import annotations

import math
import platform
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.params import GainSet, display_path
from vrs_symbolic.tune import core
from vrs_symbolic.tune.evaluate import CaseComparison, ReferenceRegion, safe_key, verify_summary

if TYPE_CHECKING:
    from vrs_symbolic.tune.tuner import TuningSetup

__all__ = ["TunedVerification", "build_provenance", "verify_tuned"]


def _versions() -> dict[str, str]:
    import cma

    from vrs_symbolic import __version__

    return {"vrs_symbolic": __version__, "casadi": ca.__version__, "numpy": np.__version__, "cma": cma.__version__,
            "python": platform.python_version()}


def _aggregate(setup: TuningSetup, values: Sequence[float]) -> float:
    values = np.asarray(values, float) / np.asarray(setup.options["case_scale"], float)
    if not np.all(np.isfinite(values)):
        return math.inf
    return float(values.mean() if setup.spec.aggregate == "mean" else values.max())


def _num(x) -> float | str:
    if x is None:
        return "none"
    return float(x)


def build_provenance(setup: TuningSetup, opt: core.OptimizationResult, method: str, *, exact=None,
                     heldout: Sequence[str] = (), verify_results: Mapping[str, Any] | None = None,
                     started: str = "", wall_time_s: float = 0.0, command: str = "",
                     heldout_rows: Sequence[CaseComparison] = ()) -> dict[str, Any]:
    """The ``[provenance]`` table of a tuned gain file (strings, numbers, flat lists, one nesting)."""
    spec = setup.spec
    prov: dict[str, Any] = {
        "tool": "vrs tune",
        "command": command,
        "started": started,
        "method": method,
        "params": list(setup.params),
        "cases": list(setup.case_names),
        "case_runs": [c.label for c in setup.cases],
        # the loop the objective unrolled for each case (older tuned files, without this key, optimised independent modules)
        "loop": {safe_key(c.label): (f"linked ({c.n_modules} modules, {len(c.links.pairs)} links, admittance "
                                     f"{'on' if c.admittance_on else 'off'})" if c.linked else "independent modules")
                 for c in setup.cases},
        "seeds": sorted({c.seed for c in setup.cases}),
        "heldout": list(heldout),
        "base_gains": display_path(setup.base_gains.source),
        "base_gains_digest": setup.base_gains.digest(),
        "objective": spec.describe(),
        "loss": spec.loss,
        "error_cap_m": spec.error_cap_m,
        "w_effort": spec.w_effort,
        "w_rate": spec.w_rate,
        "aggregate": spec.aggregate,
        "normalize": bool(spec.normalize),
        "case_scale": {safe_key(c.label): float(v) for c, v in zip(setup.cases, setup.options["case_scale"])},
        "settle_s": spec.settle_s,
        "horizon_s": _num(spec.horizon_s),
        "optimisation_plant_substeps": int(spec.substeps) if spec.substeps else "scenario",
        "optimisation_sign_width": _num(spec.sign_width),
        "sensitivity_window_s": ("not used (no gradients)" if method != "ipopt" else _num(spec.sensitivity_window_s)
                                 if spec.sensitivity_window_s else "none (exact gradient)"),
        "stability_constraint": f"Jury conditions of the linearised sampled kinematic loop ({setup.stability_source}) "
                                f"at {setup.stability[0].n_speeds} reference speeds up to the scenario's "
                                f"{setup.options['speed_quantile']:g}-quantile module reference speed "
                                f"x (1 + {setup.options['speed_margin']:g}), omega_r in {{0, +-min({setup.options['omega_r_max']:g}, "
                                "scenario max)}; sliding-mode gamma T/eps < 2, k_s0 T < 2 when tuned",
        "stability_vr_max_mps": {s.label: s.v_max for s in setup.stability},
        "stability_omega_r_max_radps": {s.label: s.omega_max for s in setup.stability},
        "stability_rate_hz": {s.label: 1.0 / s.dt for s in setup.stability},
        "bounds": {p: [lo, hi] for p, (lo, hi) in setup.bounds.items()},
        "initial_gains": {p: float(getattr(setup.base_gains.module, p)) for p in setup.params},
        "start_gains": setup.gains_dict(setup.theta_start),
        "objective_before": float(opt.value0),
        "objective_after": float(opt.value),
        "objective_note": "objective_before/after: the optimisation's unrolled model at the projected start and the "
                          "result; *_exact: re-simulated with the exact laws and the scenarios' own rates",
        "status": opt.status,
        "interrupted": bool(opt.interrupted),
        "iterations": int(opt.iterations),
        "evaluations": int(opt.n_evaluations),
        "gradient_evaluations": int(opt.n_gradients),
        "optimisation_wall_time_s": round(float(opt.wall_time_s), 3),
        "multi_start_design_points": int(setup.options.get("n_starts", 0)) if method == "ipopt" else 0,
        "ipopt_barrier": str(setup.options.get("barrier", "adaptive")) if method == "ipopt" else "none",
        "setup_wall_time_s": round(float(setup.timings.get("setup_s", 0.0)), 3),
        "wall_time_s": round(float(wall_time_s), 3),
        "versions": _versions(),
    }
    if exact is not None:
        for key, tag in (("initial", "initial"), ("start", "start"), ("tuned", "after")):
            js = [row[key]["J"] for row in exact]
            prov[f"objective_{tag}_exact" if tag != "initial" else "objective_initial_gains_exact"] = _aggregate(setup, js)
        prov["objective_before_exact"] = prov["objective_start_exact"]
        for key in ("initial", "tuned"):
            prov[f"mean_pos_err_after_5s_m_{key}"] = {safe_key(r["case"]): _num(r[key]["mean_pos_err_after_5s_m"])
                                                     for r in exact}
            prov[f"diverged_{key}"] = {safe_key(r["case"]): bool(r[key]["diverged"]) for r in exact}
    else:
        prov["exact_evaluation"] = "pending (interrupted before the re-simulation)"
    if heldout_rows:
        prov["heldout_mean_pos_err_after_5s_m"] = {safe_key(r.case): [_num(r.paper), _num(r.tuned)]
                                                   for r in heldout_rows}
        prov["heldout_diverged"] = {safe_key(r.case): [r.paper_diverged, r.tuned_diverged] for r in heldout_rows}
        prov["heldout_note"] = "[initial gains, tuned gains], exact simulation"
    if verify_results:
        if "verdict" in verify_results:  # vrs verify on the tuned set over every region: "pass" or "fail: ..."
            prov["verification"] = str(verify_results["verdict"])
        prov["verify"] = {safe_key(k): (v if isinstance(v, (bool, int, float, str)) else str(v))
                          for k, v in verify_results.items()}
    return prov


@dataclass(frozen=True)
class TunedVerification:
    """``vrs verify`` (:func:`vrs_symbolic.verify.checks.verify`, every check) on a tuned gain set,
    once per region: each training scenario's (the control rate and module reference speeds the
    tuner constrained) and each held-out case's (:func:`~vrs_symbolic.tune.evaluate.reference_region`).

    ``failed`` lists ``"LABEL: CHECK"`` for each violated check; ``ok`` is True when it is empty.
    """

    regions: tuple[ReferenceRegion, ...]
    summaries: tuple[Any, ...]  # VerifySummary per region
    heldout: tuple[str, ...] = ()

    @property
    def failed(self) -> list[str]:
        return [f"{r.label}: {check}" for r, v in zip(self.regions, self.summaries) for check in v.violated_checks]

    @property
    def ok(self) -> bool:
        return not self.failed

    @property
    def verdict(self) -> str:
        """``"pass"`` or ``"fail: LABEL: CHECK; ..."``."""
        return "pass" if self.ok else "fail: " + "; ".join(self.failed)

    def provenance(self) -> dict[str, Any]:
        """Flat entries of the provenance's ``[verify]`` table (per region, and the verdict)."""
        out: dict[str, Any] = {"verdict": self.verdict}
        for r, v in zip(self.regions, self.summaries):
            key = ("heldout_" if r.label in self.heldout else "") + safe_key(r.label)
            out[f"{key}_rate_hz"] = r.rate_hz
            out[f"{key}_region_vr_max_mps"] = r.vr_max_mps
            out[f"{key}_region_omega_r_max_radps"] = r.omega_r_max_radps
            out[f"{key}_linearised_stable"] = v.linear_ok
            out[f"{key}_all_checks_pass"] = v.ok
            out[f"{key}_max_stable_vr_mps"] = v.max_stable_vr_mps
            out[f"{key}_violated_checks"] = ",".join(v.violated_checks) or "none"
            for j, msg in enumerate(v.violations[:2]):
                out[f"{key}_violation_{j + 1}"] = msg
        return out


def verify_tuned(gains: GainSet, regions: Sequence[ReferenceRegion], *, heldout: Sequence[str] = ()) -> TunedVerification:
    """Run :func:`~vrs_symbolic.tune.evaluate.verify_summary` on ``gains`` over each region."""
    summaries = tuple(verify_summary(gains, r.rate_hz, r.vr_max_mps, r.omega_r_max_radps if r.omega_r_max_radps > 0
                                     else 1.0) for r in regions)
    return TunedVerification(tuple(regions), summaries, tuple(heldout))
