"""Tuning the admittance eq (9) of linked modules: M_a, B_a through exact linked simulations.

The gain tuner (:mod:`vrs_symbolic.tune.tuner`) unrolls the loop of independent modules; the
links couple the plants, so the admittance is tuned here on exact simulations of the linked
loop (:func:`vrs_symbolic.sim.simulate`), gradient-free (CMA-ES of
:func:`vrs_symbolic.tune.core.minimize`) in log(M_a), log(B_a). The cost of a case is::

    J = mean module position error after settle_s (m)
        + link_force_weight_m * RMS link force after settle_s / module weight (m g)

so ``link_force_weight_m`` (m) says how many metres of mean error one module weight of RMS link
force is worth (0: error only). Each candidate must also keep the Euler step of eq (9) stable
at the case's control rate (dt B_a / M_a < 2, :func:`vrs_symbolic.verify.links.admittance_discrete_stability`):
a box constraint on log(B_a / M_a).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.params import GainSet, ParamError, load_gains
from vrs_symbolic.symbolic.frames import admittance_euler_pole
from vrs_symbolic.tune.core import Cma, OptimizationResult, Problem, minimize

__all__ = ["AdmittanceCost", "admittance_costs", "tune_admittance"]

#: Box of the search, in kg and N s/m.
DEFAULT_BOUNDS = {"M_a": (10.0, 5000.0), "B_a": (10.0, 5000.0)}


@dataclass(frozen=True)
class AdmittanceCost:
    """The cost of :mod:`this module's <vrs_symbolic.tune.admittance>` doc for one case."""

    link_force_weight_m: float = 0.0
    settle_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("link_force_weight_m", "settle_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
                raise ParamError(f"{name}: expected a finite number >= 0, got {value!r}")

    def of_run(self, result) -> float:
        """J of one linked :class:`~vrs_symbolic.sim.SimResult` (inf when diverged or unlinked)."""
        mods = result.modules
        if result.diverged or mods is None or mods.links is None:
            return math.inf
        after = result.t >= self.settle_s
        if not after.any():
            raise ParamError(f"settle_s: {self.settle_s} s leaves no sample of {result.scenario.name!r}")
        error = float(np.mean(mods.position_error[after]))
        force = float(np.sqrt(np.mean(mods.links.force_magnitude[after] ** 2)))
        weight = result.gains.plant_model.m * result.gains.plant_model.g
        return error + self.link_force_weight_m * force / weight


def admittance_costs(scenarios: Sequence[str], gains: GainSet, M_a: float, B_a: float,
                     cost: AdmittanceCost = AdmittanceCost()) -> np.ndarray:
    """J of each scenario (linked, admittance on) with the admittance (M_a, B_a)."""
    from vrs_symbolic.sim import simulate

    trial = gains.with_overrides({"admittance": {"M_a": float(M_a), "B_a": float(B_a)}})
    return np.array([cost.of_run(simulate(name, gains=trial, links=True, admittance=True)) for name in scenarios])


def tune_admittance(scenarios: Sequence[str], *, gains=None, cost: AdmittanceCost = AdmittanceCost(),
                    bounds=None, max_iter: int = 15, popsize: int | None = 6, seed: int = 0,
                    progress: bool = False) -> tuple[GainSet, OptimizationResult]:
    """Tune (M_a, B_a) of ``gains`` (default: the first scenario's gain set) on linked ``scenarios``.

    Returns the gain set with the best admittance (its provenance records the cost and the
    cases) and the optimisation result (in log M_a, log B_a).

    Raises
    ------
    ParamError
        No scenarios, a scenario without links, or bounds outside (0, inf).
    """
    from vrs_symbolic.scenarios import load_scenario
    from vrs_symbolic.sim import links_active, plan_loop

    names = list(scenarios or [])
    if not names:
        raise ParamError("scenarios: expected at least one linked scenario, got none")
    dts = []
    for name in names:
        plan = plan_loop(name)
        sc, fm = plan.scenario, plan.formation
        if not links_active(sc, fm, True):
            raise ParamError(f"scenarios: {name!r} has no links (its formation {sc.formation!r} lists none)")
        dts.append(plan.dt)
    gs = gains if isinstance(gains, GainSet) else load_gains(gains or load_scenario(names[0]).gains)
    box = dict(DEFAULT_BOUNDS, **(bounds or {}))
    for key, (lo, hi) in box.items():
        if key not in DEFAULT_BOUNDS or not (0 < lo < hi < math.inf):
            raise ParamError(f"bounds: expected 0 < lower < upper for M_a and B_a, got {key}: {(lo, hi)!r}")
    lower = np.log([box["M_a"][0], box["B_a"][0]])
    upper = np.log([box["M_a"][1], box["B_a"][1]])
    x = ca.SX.sym("x", 2)
    # eq (9)'s Euler step stable at every case's rate: pole > -1, i.e. dt B_a / M_a = 1 - pole < 2, in the log
    # coordinates of the search: log 2 - log(1 - pole) > 0
    pole = [admittance_euler_pole(ca.exp(x[0]), ca.exp(x[1]), dt) for dt in dts]
    constraint = ca.Function("eq9_stable", [x], [ca.vertcat(*[math.log(2.0) - ca.log(1 - p) - 1e-6 for p in pole])])
    problem = Problem(names=("log_M_a", "log_B_a"), lower=lower, upper=upper,
                      costs=lambda z: admittance_costs(names, gs, math.exp(z[0]), math.exp(z[1]), cost),
                      constraints=constraint, constraint_labels=[f"dt B_a / M_a < 2 ({n})" for n in names],
                      display=lambda z: {"M_a": math.exp(z[0]), "B_a": math.exp(z[1])}, case_labels=names)
    x0 = np.clip(np.log([gs.admittance.M_a, gs.admittance.B_a]), lower + 1e-9, upper - 1e-9)
    result = minimize(problem, x0, Cma(max_iter=max_iter, popsize=popsize, seed=seed, sigma0=0.5), progress=progress)
    if np.array_equal(result.x, x0):  # nothing better than the start: keep its numbers exactly
        M_a, B_a = gs.admittance.M_a, gs.admittance.B_a
    else:
        M_a, B_a = (float(math.exp(v)) for v in result.x)
    provenance = dict(gs.provenance, method="tune_admittance (CMA-ES on exact linked simulations)",
                      cases=names, params=["M_a", "B_a"], link_force_weight_m=cost.link_force_weight_m,
                      settle_s=cost.settle_s, objective_start=float(result.value0), objective=float(result.value))
    tuned = replace(gs.with_overrides({"admittance": {"M_a": M_a, "B_a": B_a}}), provenance=provenance)
    return tuned, result
