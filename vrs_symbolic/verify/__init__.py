"""Lyapunov verification of the module controller, in continuous time and at the control rate.

Everything is evaluated from the toolkit's CasADi expressions (one source of truth): the
derived error model eq (18) and W1dot (:mod:`vrs_symbolic.derive`), the kinematic law eq (21)
(:mod:`vrs_symbolic.symbolic.backstepping`) and the sliding mode eqs (22)-(27)
(:mod:`vrs_symbolic.symbolic.smc`). Sampled checks evaluate each ``SXFunction`` on blocks of
columns (:class:`ColumnEvaluator`: compiled C through pre-bound buffers, or the instruction
list replayed with numpy without a compiler), so 10^6 samples take well under a second.

What is checked (``vrs verify`` / :func:`verify`)
-------------------------------------------------
a. continuous time: W1dot <= 0 (eq (19) along the derived eq (18) under eq (21)) on >= 10^6
   random samples of the operating region, plus an adversarial search (ipopt maximises W1dot
   from many starts); the derived W1dot is compared with eq (20); the definiteness of W1dot is
   analysed (it is only negative *semi*-definite: zero on e_x = 0, e_th = 0 for every e_y).
b. at the control rate: the sampled-data loop (V = V_c held over one period, zero-order hold;
   reference (v_r, omega_r) constant over the period; error model integrated with RK4
   substeps). W1 change per step over the region (a diagnostic), the spectral radius of the
   exact-Jacobian linearisation of the one-period map about e = 0 as a function of v_r and
   omega_r, the largest stable reference speed, checked against the analytic condition for
   straight motion (:func:`analytic_straight_line_condition`), and sampled closed-loop
   trajectories.
c. sliding mode: s_i sdot_i on the nominal model outside the boundary layer, the largest
   acceleration-level model mismatch that gamma tolerates, a sampled mismatch set and the
   mismatch of the configured plant.

One job per module
------------------
- :mod:`~vrs_symbolic.verify.evaluator`: :class:`ColumnEvaluator` (CasADi on blocks of columns).
- :mod:`~vrs_symbolic.verify.inputs`: gains, kinematic laws, :class:`OperatingRegion`.
- :mod:`~vrs_symbolic.verify.sampled_map`: the one-period error map and its linearisation
  (CasADi Functions, shared with :mod:`vrs_symbolic.tune.stability`).
- :mod:`~vrs_symbolic.verify.continuous`, :mod:`~vrs_symbolic.verify.discrete`,
  :mod:`~vrs_symbolic.verify.sliding_mode`: the checks, by kind (a, b, c above).
- :mod:`~vrs_symbolic.verify.checks`: :func:`verify`, all checks together, violations and warnings.
- :mod:`~vrs_symbolic.verify.results`: :class:`VerificationResult` and its dict / JSON form.
- :mod:`~vrs_symbolic.verify.markdown`: the terminal summary and the REPORT.md section.
- :mod:`~vrs_symbolic.verify.figure`: the region figure (the only module that imports
  matplotlib; loaded on first use of :func:`write_region_figure`).
- the ``vrs verify`` command lives in :mod:`vrs_symbolic.cli.verify`.

Every name below is importable from ``vrs_symbolic.verify`` as before the split.
"""

from __future__ import annotations

from vrs_symbolic.verify.checks import verify
from vrs_symbolic.verify.continuous import (
    DEV_TOL,
    W1DOT_TOL,
    adversarial_search,
    continuous_check,
    definiteness_analysis,
)
from vrs_symbolic.verify.discrete import (
    RHO_TOL,
    analytic_spectral_radius_straight,
    analytic_straight_line_condition,
    discrete_trajectory_check,
    discrete_transition_matrices,
    discrete_w1_step_check,
    max_stable_reference_speed,
    scenario_speed_stability,
    spectral_radius,
    stable_at_speeds,
)
from vrs_symbolic.verify.evaluator import EVALUATOR_BACKENDS, ColumnEvaluator
from vrs_symbolic.verify.inputs import (
    LAWS,
    OperatingRegion,
    _positive_finite,  # noqa: F401  (imported from here by vrs_symbolic.control_bridge)
    check_kinematic_gains,
    resolve_gains,
    resolve_law,
)
from vrs_symbolic.verify.markdown import report_section
from vrs_symbolic.verify.results import VerificationResult, Violation
from vrs_symbolic.verify.sampled_map import DEFAULT_SUBSTEPS, linearised_step_function, sampled_step_function
from vrs_symbolic.verify.sliding_mode import smc_check

__all__ = [
    "ColumnEvaluator",
    "EVALUATOR_BACKENDS",
    "OperatingRegion",
    "VerificationResult",
    "Violation",
    "LAWS",
    "resolve_law",
    "resolve_gains",
    "check_kinematic_gains",
    "continuous_check",
    "adversarial_search",
    "definiteness_analysis",
    "sampled_step_function",
    "linearised_step_function",
    "discrete_transition_matrices",
    "spectral_radius",
    "max_stable_reference_speed",
    "analytic_straight_line_condition",
    "analytic_spectral_radius_straight",
    "stable_at_speeds",
    "scenario_speed_stability",
    "report_section",
    "discrete_w1_step_check",
    "discrete_trajectory_check",
    "smc_check",
    "verify",
    "write_region_figure",
    "W1DOT_TOL",
    "RHO_TOL",
    "DEV_TOL",
    "DEFAULT_SUBSTEPS",
]


def __getattr__(name: str):
    # the figure needs matplotlib: load it only when asked for, not with the checks
    if name == "write_region_figure":
        from vrs_symbolic.verify.figure import write_region_figure

        return write_region_figure
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | {"write_region_figure"})
