"""The result of :func:`~vrs_symbolic.verify.checks.verify` and its dict / JSON form (``vrs verify --json``)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from vrs_symbolic.params import GainSet
from vrs_symbolic.verify.inputs import OperatingRegion
from vrs_symbolic.verify.summary import summary_text

__all__ = ["VerificationResult", "Violation"]


@dataclass(frozen=True)
class Violation:
    """One failed check of :func:`~vrs_symbolic.verify.checks.verify`.

    Parameters
    ----------
    check : str
        Which check failed (e.g. ``"discrete_stability"``, ``"rate_aware_speed_cap"``).
    value : float
        The figure that failed it (a spectral radius, a fraction of runs, a W1dot, ...).
    message : str
        One sentence for the terminal and the report.
    where : dict, optional
        The operating point where ``value`` was found (errors, v_r, omega_r), if any.
    """

    check: str
    value: float
    message: str
    where: dict | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form (``vrs verify --json``): ``check``, ``value``, ``message`` and, if set, ``where``."""
        out = {"check": self.check, "value": self.value, "message": self.message}
        if self.where is not None:
            out["where"] = dict(self.where)
        return out


@dataclass
class VerificationResult:
    """Result of :func:`~vrs_symbolic.verify.checks.verify` (see :meth:`~vrs_symbolic.verify.results.VerificationResult.to_dict` for the JSON layout).

    The dict fields hold what each check returned (:mod:`~vrs_symbolic.verify.continuous`,
    ``vrs_symbolic.verify.discrete``, :mod:`~vrs_symbolic.verify.sliding_mode`);
    ``violations`` are :class:`Violation` s;
    ``figure_data`` holds the arrays of the region figure and is not part of the JSON.

    Attributes
    ----------
    gains : GainSet
        The gain set checked.
    law, mapping : str
        The kinematic law and the eq (26) mapping checked.
    rate_hz : float
        The control rate of the sampled-data checks, Hz.
    region : OperatingRegion
        The region checked over.
    continuous, adversarial, definiteness, discrete, smc : dict
        What each check found.
    violations : list of Violation
        Failed conditions; empty when :attr:`ok`.
    warnings : list of str
        Findings that are not violations (e.g. W1dot only negative semi-definite).
    timings_s : dict
        Wall time per check, s.
    figure_data : dict
        Arrays for :func:`~vrs_symbolic.verify.figure.write_region_figure`.
    """

    gains: GainSet
    law: str
    mapping: str
    rate_hz: float
    region: OperatingRegion
    continuous: dict
    adversarial: dict
    definiteness: dict
    discrete: dict
    smc: dict
    violations: list[Violation]
    warnings: list[str]
    timings_s: dict
    figure_data: dict = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        """True when no check found a violation (warnings do not count)."""
        return not self.violations

    @property
    def continuous_max_w1dot(self) -> float:
        """Largest W1dot found in continuous time, sampled or by the adversarial search."""
        return max(self.continuous["max_w1dot"], self.adversarial["max_w1dot"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the keys of ``vrs verify --json``)."""
        cont_best = self.adversarial if self.adversarial["max_w1dot"] >= self.continuous["max_w1dot"] else self.continuous
        disc = self.discrete
        return _jsonable(dict(
            gains_source=self.gains.source, module_gains=self.gains.module.to_dict(), law=self.law,
            mapping=self.mapping, region=asdict(self.region),
            continuous_max_w1dot=self.continuous_max_w1dot,
            continuous_max_w1dot_at=cont_best["where"],
            continuous_sampled_max_w1dot=self.continuous["max_w1dot"],
            continuous_samples=self.continuous["n_samples"],
            continuous_fraction_positive=self.continuous["fraction_positive"],
            adversarial_max_w1dot=self.adversarial["max_w1dot"],
            adversarial_max_w1dot_at=self.adversarial["where"],
            adversarial_starts=self.adversarial["n_starts"], adversarial_converged=self.adversarial["n_converged"],
            closed_form_max_abs_dev=self.continuous["closed_form_max_abs_dev"],
            closed_form_max_rel_dev=self.continuous["closed_form_max_rel_dev"],
            closed_form_note="largest deviation of the derived W1dot from eq (20) over the continuous samples "
                             "(absolute, and relative to 1 + |eq (20)|); eq (20) holds for the law eq (21) only",
            semidefinite=self.definiteness["semidefinite"], definiteness=self.definiteness["definiteness"],
            null_directions=self.definiteness["null_directions"],
            null_line_max_abs_w1dot=self.definiteness["null_line_max_abs_w1dot"],
            semidefinite_extra_zero_sets=self.definiteness["extra_zero_set"],
            what_it_proves=self.definiteness["what_it_proves"],
            what_it_does_not_prove=self.definiteness["what_it_does_not_prove"],
            discrete_rate_hz=self.rate_hz,
            discrete_max_stable_vr_mps=disc["max_stable"]["max_stable_vr_mps"],
            discrete_max_stable_vr_is_lower_bound=disc["max_stable"]["is_lower_bound"],
            discrete_limiting_omega_r=disc["max_stable"]["limiting_omega_r"],
            discrete_max_stable_vr_straight_mps=disc["straight"]["max_stable_vr_mps"],
            discrete_analytic_straight_vr_bound_mps=disc["analytic"]["vr_bound_mps"],
            discrete_analytic_condition=disc["analytic"]["condition"],
            discrete_analytic_limiting=disc["analytic"]["limiting_condition"],
            discrete_max_spectral_radius_in_region=disc["region_max_rho"],
            discrete_max_spectral_radius_at=disc["region_max_rho_at"],
            discrete_spectral_radius_curve=disc["curve"],
            discrete_w1_step=disc["w1_step"], discrete_trajectories=disc["trajectories"],
            discrete_trajectory_min_failing_vr_mps=(disc["trajectories"] or {}).get("min_failing_vr_mps"),
            discrete_substeps=disc["substeps"],
            smc_max_mismatch=self.smc["max_mismatch"],
            smc_max_mismatch_per_channel=self.smc["max_mismatch_per_channel"],
            smc=self.smc,
            rate_aware=disc.get("rate_aware"), cascade=disc.get("cascade"),
            violations=[v.to_dict() for v in self.violations], warnings=self.warnings, ok=self.ok, timings_s=self.timings_s,
        ))

    def to_json(self) -> str:
        """The text of ``vrs verify --json``: :meth:`~vrs_symbolic.verify.results.VerificationResult.to_dict`, indented, strict JSON, final newline."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"

    def summary(self) -> str:
        """Short human-readable summary (``vrs_symbolic.verify.summary.summary_text``)."""
        return summary_text(self)


def _jsonable(obj):
    """``obj`` with numpy values as Python ones and non-finite floats as None (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj

