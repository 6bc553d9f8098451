"""Stability at the control rate as smooth constraints on the gains (what ``vrs verify`` checks).

The kinematic loop sampled at period T (zero-order hold, ideal velocity tracking) is
linearised about the reference motion by :func:`vrs_symbolic.verify.linearised_step_function`
(exact casadi Jacobian of the one-period error map built from the derived error model and
the law eq (21), in :mod:`vrs_symbolic.verify.sampled_map`): the very map whose spectral
radius ``vrs verify`` reports, so the tuner's constraint and the verifier cannot disagree
about it, and the law is not re-typed.

The one-period map ``e+ = A_d e`` is asymptotically stable iff every root of the
characteristic polynomial of A_d lies inside the unit circle. For the cubic
``z^3 + a2 z^2 + a1 z + a0`` Jury's test gives the necessary and sufficient conditions
(:func:`jury_margins`)::

    P(1) = 1 + a2 + a1 + a0 > 0,    -P(-1) = 1 - a2 + a1 - a0 > 0,    1 - a0 > 0,    1 + a0 > 0,
    1 - a0^2 - (a0 a2 - a1) > 0,    1 - a0^2 + (a0 a2 - a1) > 0,

polynomials in the entries of A_d and so smooth functions of the gains: the tuner imposes them
at a grid of reference speeds up to the scenario's largest module reference speed (plus a
margin) and a few reference yaw rates. About straight motion they reduce to the analytic
condition of :func:`vrs_symbolic.verify.analytic_straight_line_condition`:
``K_x T < 2`` and ``v_r T < min(2 K_th / K_y, 2 / K_th)``.

For the sliding-mode gains two discrete conditions of the nominal loop are added when those
gains are tuned (they are not in the verifier): inside the boundary layer eq (26) gives
``s+ = (1 - gamma T / eps) s`` (so ``gamma T / eps < 2`` per channel), and on the surface
eq (25) gives ``e_c+ = (1 - k_s0 T) e_c`` at small errors (so ``k_s0 T < 2``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.params import ModuleGains
from vrs_symbolic.verify.sampled_map import linearised_step_function

__all__ = [
    "jury_margins",
    "LINEARISATION_SOURCE",
    "linearised_step",
    "StabilitySpec",
    "stability_constraints",
    "speed_grid",
]

JURY_LABELS = ("P(1) > 0", "-P(-1) > 0", "1 - a0 > 0", "1 + a0 > 0",
               "1 - a0^2 - (a0 a2 - a1) > 0", "1 - a0^2 + (a0 a2 - a1) > 0")


def jury_margins(A):
    """Jury's six smooth conditions for a 3x3 matrix: all >= 0 (> 0) iff A is Schur stable.

    Parameters
    ----------
    A : casadi SX/MX/DM or numpy array, 3x3

    Returns
    -------
    casadi expression (6x1), or numpy (6,) for numeric input
    """
    numeric = isinstance(A, np.ndarray)
    M = ca.DM(A) if numeric else A
    tr = ca.trace(M)
    tr2 = ca.trace(ca.mtimes(M, M))
    a2 = -tr
    a1 = (tr**2 - tr2) / 2
    a0 = -ca.det(M)
    inner = a0 * a2 - a1
    out = ca.vertcat(1 + a2 + a1 + a0, 1 - a2 + a1 - a0, 1 - a0, 1 + a0, 1 - a0**2 - inner, 1 - a0**2 + inner)
    return np.asarray(out, float).ravel() if numeric else out


#: where the linearised one-period map comes from (written into the tuned gains' provenance)
LINEARISATION_SOURCE = "vrs_symbolic.verify.linearised_step_function"


def linearised_step():
    """The linearised one-period map as a callable ``A_d(V_r, gains[3], T)`` and its source.

    Returns
    -------
    (callable, str)
        ``A_d`` of :func:`vrs_symbolic.verify.linearised_step_function` (eq (21), default
        substeps), applicable to numbers or CasADi symbols, and :data:`LINEARISATION_SOURCE`.
    """
    fn = linearised_step_function()
    return (lambda V_r, k, T: fn(V_r, k, T)[0]), LINEARISATION_SOURCE


def speed_grid(v_max: float, *, margin: float = 0.02, n: int = 6) -> np.ndarray:
    """Reference speeds at which the conditions are imposed: n points on (0, v_max (1 + margin)].

    The straight-motion conditions tighten monotonically with v_r, so the top speed binds;
    the lower points guard laws or yaw rates for which that monotonicity fails.
    """
    top = float(v_max) * (1.0 + float(margin))
    return np.linspace(top / n, top, n)


@dataclass(frozen=True)
class StabilitySpec:
    """Where the sampled-data conditions of one scenario are imposed.

    Parameters
    ----------
    label : str
        Scenario label (messages).
    dt : float
        Control period T, s.
    v_max : float
        Largest module reference speed of the scenario, m/s.
    omega_max : float
        Largest |omega_r| at which the conditions are also imposed (0: straight motion only).
    speed_margin : float
        Relative margin above ``v_max`` (the conditions hold strictly at ``v_max``).
    """

    label: str
    dt: float
    v_max: float
    omega_max: float = 0.0
    speed_margin: float = 0.02
    n_speeds: int = 6

    def points(self) -> list[tuple[float, float]]:
        omegas = [0.0] + ([self.omega_max, -self.omega_max] if self.omega_max > 0 else [])
        return [(float(v), float(w)) for v in speed_grid(self.v_max, margin=self.speed_margin, n=self.n_speeds)
                for w in omegas]


def jury_margins_2x2(A):
    """Jury's conditions for a 2x2 matrix (1 - tr + det, 1 + tr + det, 1 - det; all > 0 iff Schur stable)."""
    tr, det = ca.trace(A), ca.det(A)
    return ca.vertcat(1 - tr + det, 1 + tr + det, 1 - det)


def asmc_lag_margins(V_r, kin, T):
    """Jury margins of the ASMC-lag one-period map (:func:`vrs_symbolic.verify.law_linearised_function`,
    ``inner_loop="asmc_lag"``) about straight motion, where it is block diagonal: the (e_x, v_prev)
    block (2x2) and the (e_y, e_th, omega_prev) block (3x3)."""
    from vrs_symbolic.params import RateAwareGains
    from vrs_symbolic.verify.sampled_map import law_linearised_function

    A = law_linearised_function(None, "asmc_lag")(V_r=V_r, gains=kin, rate_aware=ca.DM(RateAwareGains().to_vector()), T=T)["A_d"]
    lon, lat = [0, 3], [1, 2, 4]
    return ca.vertcat(jury_margins_2x2(A[lon, lon]), jury_margins(A[lat, lat]))


def stability_constraints(gains_full, specs: Sequence[StabilitySpec], tuned: Sequence[str], *,
                          asmc_lag: bool = False):
    """Constraint expressions ``g(gains) >= 0`` and their labels.

    Parameters
    ----------
    gains_full : casadi SX/MX (8x1)
        The ModuleGains vector as a function of the decision variables.
    specs : sequence of StabilitySpec
    tuned : sequence of str
        The tuned gain names: the sliding-mode conditions enter only for the gains they involve.

    asmc_lag : bool
        Also the Jury conditions of the ASMC-lag map about straight motion (:func:`asmc_lag_margins`;
        the rate-aware law's certificate checks both inner-loop models).

    Returns
    -------
    (casadi expression, list of str, str)
        Stacked constraints, one label per entry, and the source of the linearisation.
    """
    A_fn, source = linearised_step()
    layout = ModuleGains.layout()
    idx = {n: i for i, n in enumerate(layout)}
    g = {n: gains_full[i] for n, i in idx.items()}
    kin = ca.vertcat(g["K_x"], g["K_y"], g["K_th"])
    exprs, labels = [], []
    kinematic_tuned = bool(set(tuned) & {"K_x", "K_y", "K_th"})
    for spec in specs:
        if kinematic_tuned:
            for v, w in spec.points():
                A = A_fn(ca.DM([v, w]), kin, spec.dt)
                margins = jury_margins(A)
                for j, lab in enumerate(JURY_LABELS):
                    exprs.append(margins[j])
                    labels.append(f"{spec.label}: sampled kinematic loop at v_r={v:.4g} m/s, omega_r={w:.3g} rad/s, "
                                  f"T={spec.dt:g} s, Jury {lab}")
                if asmc_lag and w == 0.0:
                    lag = asmc_lag_margins(ca.DM([v, w]), kin, spec.dt)
                    for j in range(lag.numel()):
                        exprs.append(lag[j])
                        labels.append(f"{spec.label}: ASMC-lag map at v_r={v:.4g} m/s, straight, T={spec.dt:g} s, "
                                      f"Jury {'(e_x, v_prev)' if j < 3 else '(e_y, e_th, omega_prev)'} #{j % 3 if j < 3 else j - 3}")
        if {"gamma", "eps_v"} & set(tuned):
            exprs.append(2 - g["gamma"] * spec.dt / g["eps_v"])
            labels.append(f"{spec.label}: boundary layer gamma T / eps_v < 2 (T={spec.dt:g} s)")
        if {"gamma", "eps_w"} & set(tuned):
            exprs.append(2 - g["gamma"] * spec.dt / g["eps_w"])
            labels.append(f"{spec.label}: boundary layer gamma T / eps_w < 2 (T={spec.dt:g} s)")
        if "k_s0" in tuned:
            exprs.append(2 - g["k_s0"] * spec.dt)
            labels.append(f"{spec.label}: sliding surface k_s0 T < 2 (T={spec.dt:g} s)")
    expr = ca.vertcat(*exprs) if exprs else type(gains_full)(0, 1)
    if asmc_lag:
        source += " and vrs_symbolic.verify.law_linearised_function(inner_loop='asmc_lag')"
    return expr, labels, source
