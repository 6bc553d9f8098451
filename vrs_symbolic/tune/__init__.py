"""Module gains by optimisation over simulated trajectories (the library behind ``vrs tune``).

::

    from vrs_symbolic.tune import tune
    result = tune(["fig9", "fig10"], "K_x,K_y,K_th", out="gains/tuned-fig9.toml")
    result = tune(["fig10"], "K_x,K_y,K_th,k_s0,gamma", method="cma", seeds=[1, 2, 3],
                  spec=ObjectiveSpec(aggregate="max"))

The command line (:mod:`vrs_symbolic.cli.tune`) maps its options onto these arguments.

How it works (details in the submodules):

* :mod:`.objective` -- each training case (scenario x noise seed) is the formation's closed
  loop (the toolkit's ``module_step`` and ``plant_step``, mapped over the modules) unrolled
  over the scenario with ``mapaccum``; the VRS motion and the module references do not depend
  on the module gains and are data. The cost is the mean squared module position error
  (guarded so that a diverging trajectory stays finite) plus weights on torque and torque
  rate, averaged over the steps after the settling time; the cases combine by their mean or
  their maximum. One sweep of forward sensitivities through the loop gives the gradient (exact,
  or with the sensitivities restarted every few seconds: smoother on rugged horizons) and a
  Gauss-Newton Hessian.
* :mod:`.stability` -- the gains are constrained to keep the sampled kinematic loop stable at
  each scenario's control rate up to its largest module reference speed (Jury's conditions on
  the exact linearisation of ``vrs verify``), plus discrete sliding-mode conditions when those
  gains are tuned. Bounds that exclude every stable gain are an error before optimising.
* :mod:`.core` -- ``minimize(problem, x0, Ipopt(...) | Cma(...))``: ipopt (exact derivatives,
  :mod:`.ipopt`, :mod:`.ipopt_callbacks`, the multi-start :mod:`.design`) or CMA-ES
  (:mod:`.cma_es`) on the same :mod:`.problem`; progress on one line of stderr
  (:mod:`.progress`); Ctrl-C ends the run after the current iteration and keeps the best point.
* :mod:`.evaluate` -- every reported figure re-simulates with the exact laws and the
  scenario's own rates; ``tuning_report_rows`` compares paper and tuned gains on training and
  held-out cases; ``report_section`` is the REPORT.md section.

The optimisation may use a coarser plant (``ObjectiveSpec.substeps``, default 10 RK4 steps per
control period instead of the scenario's), smooth sgn (``ObjectiveSpec.sign_width``) and, for
ipopt, sensitivities restarted every ``ObjectiveSpec.sensitivity_window_s`` seconds (default 20;
None for the exact gradient; see :mod:`.objective`); the exact re-simulation is the judge, and
the gain file records both figures. :mod:`.landscape` (``vrs landscape``) maps what the gains
can reach at all.
"""

from __future__ import annotations

from vrs_symbolic.tune.core import (InfeasibleBoundsError, OptimizationResult, Problem, StopRequest, interrupt_to_stop,
                                    minimize, project_into_feasible)
from vrs_symbolic.tune.evaluate import (DEFAULT_HELDOUT, HELDOUT_CASES, EvaluationCase, format_rows_markdown,
                                        report_section, resolve_case, tuning_report_rows)
from vrs_symbolic.tune.objective import ObjectiveSpec, TuningCase, build_case
from vrs_symbolic.tune.entry import tune
from vrs_symbolic.tune.tuner import (DEFAULT_BOUNDS, DEFAULT_MAX_ITER, DEFAULT_PARAMS, TuneResult, TuningSetup, parse_bounds,
                                     parse_params, prepare_tuning, run_tuning)

__all__ = [
    "tune",
    "prepare_tuning",
    "run_tuning",
    "TuneResult",
    "TuningSetup",
    "ObjectiveSpec",
    "TuningCase",
    "build_case",
    "Problem",
    "minimize",
    "project_into_feasible",
    "OptimizationResult",
    "StopRequest",
    "interrupt_to_stop",
    "InfeasibleBoundsError",
    "DEFAULT_BOUNDS",
    "DEFAULT_PARAMS",
    "DEFAULT_MAX_ITER",
    "parse_params",
    "parse_bounds",
    "EvaluationCase",
    "HELDOUT_CASES",
    "DEFAULT_HELDOUT",
    "resolve_case",
    "tuning_report_rows",
    "format_rows_markdown",
    "report_section",
]
