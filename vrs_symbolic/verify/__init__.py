"""Lyapunov verification of the module controller, in continuous time and at the control rate.

Everything is evaluated from the toolkit's CasADi expressions (one source of truth): the
derived error model eq (18) and W1dot (:mod:`vrs_symbolic.symbolic.derivations`), the kinematic law eq (21)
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
d. the cascade (reported, not a violation): the sign of d/dt (L1 + lambda L2) with the cross
   terms between the kinematic loop and the velocity error that the paper's L1 + L2 drops, on
   and off the sliding surface, and the ISS-style gains of the Young bound from e_v^2, e_omega^2
   to W1dot, for the paper's law and (with the schedule on) the rate-aware law.
e. the rate-aware certificate (when the gain set switches a rate-aware option of the law on):
   the spectral radius of the rate-aware law's one-period map over (0, vr_max] x |omega_r| for
   both inner-loop models (stable, and <= rho_max above a speed floor), the speed cap against
   the certified speeds, the schedule_vT derived from the map against the gain file's, W1dot of
   the scheduled law at frozen speed and sampled-data trajectories of the rate-aware law; the
   paper law's findings at the rate then become warnings.

One job per module
------------------
- :mod:`~vrs_symbolic.verify.evaluator`: :class:`ColumnEvaluator` (CasADi on blocks of columns).
- :mod:`~vrs_symbolic.verify.inputs`: gains, kinematic laws, :class:`OperatingRegion`.
- :mod:`~vrs_symbolic.verify.sampled_map`: the one-period error map and its linearisation
  (CasADi Functions, shared with :mod:`vrs_symbolic.tune.stability`).
- :mod:`~vrs_symbolic.verify.continuous`, ``vrs_symbolic.verify.discrete``,
  :mod:`~vrs_symbolic.verify.sliding_mode`: the checks, by kind (a, b, c above).
- :mod:`~vrs_symbolic.verify.cascade`: L1 + lambda L2 with the cross terms, and the ISS-style
  gains (d above).
- :mod:`~vrs_symbolic.verify.schedule`: the rate-aware law's spectral radius, the derived speed
  schedule and its certificate (e above; ``vrs verify --derive-schedule``).
- :mod:`~vrs_symbolic.verify.stability_map`: spectral radius over (control rate, v_r) against the
  analytic boundary, and simulated runs (``vrs verify --map``).
- :mod:`~vrs_symbolic.verify.links`: the linked modules: discrete stability of eq (9) at the
  control rate and passivity of the links (used by the report and the admittance tuner).
- :mod:`~vrs_symbolic.verify.checks`: :func:`verify`, all checks together, violations and warnings.
- :mod:`~vrs_symbolic.verify.results`: :class:`VerificationResult` and its dict / JSON form.
- ``vrs_symbolic.verify.summary``: the terminal summary of a result.
- the REPORT.md section that words the results is ``vrs_symbolic.report.verification``.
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
