"""Checks of the sliding mode, eqs (22)-(27): reaching condition and tolerated model mismatch.

s_i sdot_i on the nominal model outside the boundary layer, the largest acceleration-level
model mismatch that gamma tolerates (confirmed on a sampled mismatch set) and the mismatch of
the configured plant, all from the derived L2dot of ``derived_l2_dot``.
"""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import numpy as np

from vrs_symbolic.symbolic import derivations
from vrs_symbolic.params import GainSet, ModelParams
from vrs_symbolic.symbolic._util import unpack
from vrs_symbolic.symbolic.module import velocity_dynamics
from vrs_symbolic.symbolic.smc import MAPPINGS
from vrs_symbolic.verify.evaluator import ColumnEvaluator
from vrs_symbolic.verify.inputs import OperatingRegion

__all__ = ["smc_check", "robust_adaptation_check"]


@functools.lru_cache(maxsize=8)
def _smc_function(mapping: str) -> ca.Function:
    ins, _, _, extra = derivations.derived_l2_dot(mapping, with_mismatch=True)
    s, s_dot, D, tau = extra["s"], extra["s_dot"], extra["D"], extra["tau"]
    d = ins[-1]
    products = s * s_dot
    dprod_dd = ca.diag(ca.jacobian(products, d))
    return ca.Function("smc_rates", ins, [s, s_dot, products, dprod_dd, D, tau],
                       ["V", "V_c", "Vdot_c", "z", "gains", "model", "d"],
                       ["s", "s_dot", "s_times_s_dot", "d_product_d_mismatch", "D", "tau"])


@functools.lru_cache(maxsize=1)
def _plant_mismatch_function() -> ca.Function:
    V, tau = ca.SX.sym("V", 2), ca.SX.sym("tau", 2)
    nominal, plant = ca.SX.sym("nominal", ModelParams.size()), ca.SX.sym("plant", ModelParams.size())
    d = velocity_dynamics(V, tau, unpack(plant, ModelParams)) - velocity_dynamics(V, tau, unpack(nominal, ModelParams))
    return ca.Function("plant_mismatch", [V, tau, nominal, plant], [d], ["V", "tau", "nominal", "plant"],
                       ["d"])  # eq (16), plant minus nominal


def smc_check(gains: GainSet, region: OperatingRegion, mapping: str = "model", *, n_samples: int = 200_000,
              seed: int = 0) -> dict[str, Any]:
    """Sliding-mode reaching condition and the model mismatch that gamma tolerates.

    On the nominal model with tau = tau_eq + tau_sw (eqs (25)-(27)) and an additive acceleration
    mismatch d (plant minus nominal acceleration), s_i sdot_i = D_i s_i (d_i - gamma sat(s_i)),
    so outside the boundary layer each channel reaches it iff abs(d_i) < gamma (D_i > 0). The tool
    computes, from the expressions, the smallest over samples of
    -(s_i sdot_i at d = 0) / abs(d(s_i sdot_i)/d d_i) outside the layer: the tolerated abs(d_i).

    Returns
    -------
    dict
        ``nominal_max_s_sdot`` (s^T sdot, all samples), ``nominal_max_channel_outside_layer``
        (per channel), ``max_mismatch_per_channel`` (m/s^2, rad/s^2), ``max_mismatch`` (the
        smaller), ``sampled_mismatch_ok`` / ``over_bound_violation_fraction`` (confirmation),
        ``D_min``, ``z_bound`` (1/k_s1), ``plant`` (mismatch of the configured plant),
        ``torque_saturated_fraction``.
    """
    if mapping not in MAPPINGS:
        raise ValueError(f"mapping: expected one of {MAPPINGS}, got {mapping!r}")
    g = gains.module
    ev = ColumnEvaluator(_smc_function(mapping))
    rng = np.random.default_rng(seed + 5)
    n = int(n_samples)
    V_c = np.vstack([rng.uniform(region.vr_min, region.vr_max, n), rng.uniform(-1, 1, n) * region.omega_r_max])
    e_c = np.vstack([rng.uniform(-1, 1, n) * region.ec_v_max, rng.uniform(-1, 1, n) * region.ec_w_max])
    V = V_c + e_c
    Vdot_c = np.vstack([rng.uniform(-1, 1, n) * region.vdot_c_max, rng.uniform(-1, 1, n) * region.omegadot_c_max])
    z = rng.uniform(-1, 1, (2, n)) * region.z_max
    gv, mv = g.to_vector(), gains.model.to_vector()
    def rates(d):  # s, s_dot, their product, its derivative in d, D and tau at the samples with the mismatch d
        return ev.named(V=V, V_c=V_c, Vdot_c=Vdot_c, z=z, gains=gv, model=mv, d=d)

    nominal = rates(np.zeros(2))
    s, prod, dprod, D, tau = (nominal[k] for k in ("s", "s_times_s_dot", "d_product_d_mismatch", "D", "tau"))
    eps = np.array([g.eps_v, g.eps_w])[:, None]
    outside = np.abs(s) > eps
    total = prod.sum(axis=0)
    nominal_max = float(total.max())
    channel_max = [float(prod[i][outside[i]].max()) if outside[i].any() else None for i in range(2)]
    bounds = []
    for i in range(2):
        mask = outside[i] & (D[i] > 0) & (np.abs(dprod[i]) > 0)
        bounds.append(float(np.min(-prod[i][mask] / np.abs(dprod[i][mask]))) if mask.any() else 0.0)
    bounds = [max(b, 0.0) for b in bounds]
    # confirmation on a sampled mismatch set: |d_i| <= 0.98 bound, random signs, must keep s_i sdot_i < 0
    d_in = rng.uniform(-0.98, 0.98, (2, n)) * np.array(bounds)[:, None]
    prod_in = rates(d_in)["s_times_s_dot"]
    ok = all(not outside[i].any() or float(prod_in[i][outside[i]].max()) < 0 for i in range(2))
    # and just above it with the worst sign the condition fails somewhere (the bound is tight)
    d_out = 1.02 * np.array(bounds)[:, None] * np.sign(s)
    prod_out = rates(d_out)["s_times_s_dot"]
    over = [float(np.mean(prod_out[i][outside[i]] > 0)) if outside[i].any() else 0.0 for i in range(2)]
    # mismatch of the configured plant (mass, inertia, friction scales) for the same torques
    plant_ev = ColumnEvaluator(_plant_mismatch_function())
    d_plant = plant_ev.named(V=V, tau=tau, nominal=mv, plant=gains.plant_model.to_vector())["d"]
    prod_plant = rates(d_plant)["s_times_s_dot"]
    plant_max = [float(np.max(np.abs(d_plant[i]))) for i in range(2)]
    plant_fail = [float(np.mean(prod_plant[i][outside[i]] >= 0)) if outside[i].any() else 0.0 for i in range(2)]
    saturated = float(np.mean(np.any(np.abs(tau) > gains.model.tau_max, axis=0)))
    return dict(mapping=mapping, n_samples=n, nominal_max_s_sdot=nominal_max,
                nominal_max_channel_outside_layer=channel_max,
                max_mismatch_per_channel=bounds, max_mismatch=float(min(bounds)), gamma=g.gamma,
                sampled_mismatch_ok=bool(ok), over_bound_violation_fraction=over,
                D_min=float(D.min()), z_bound=(1.0 / g.k_s1) if g.k_s1 > 0 else None,
                plant=dict(max_abs_mismatch=plant_max, within_tolerance=[plant_max[i] < bounds[i] for i in range(2)],
                           fraction_reaching_fails=plant_fail,
                           scales=dict(mass=gains.plant.mass_scale, inertia=gains.plant.inertia_scale,
                                       friction=gains.plant.friction_scale)),
                torque_saturated_fraction=saturated)




@functools.lru_cache(maxsize=2)
def _robust_l_dot_function(reference: bool = False) -> ca.Function:
    # the reference law is checked per channel (Ldot_i, see robust_adaptation_check)
    ins, l_dot, closed = derivations.derived_robust_l_dot(reference, per_channel=reference)
    return ca.Function("robust_reference_l_dot" if reference else "robust_l_dot", ins, [l_dot, closed],
                       ["V", "V_c", "Vdot_c", "z", "gains", "model", "robust", "theta_hat", "theta"], ["L_dot", "closed"])


def robust_adaptation_check(gains: GainSet, region: OperatingRegion, *, n_samples: int = 200_000,
                            seed: int = 0) -> dict[str, Any]:
    """Ldot of the resistance adaptation (``[robust] estimate_resistance``) on sampled points.

    The derived Ldot (``derivations.derived_robust_l_dot``, the gain set's numbers)
    over the sliding-mode box of ``region`` and theta_hat, theta anywhere in the declared set
    ``[resistance_min, resistance_max]^2``; it must be <= 0 everywhere and < 0 outside the
    boundary layer (any abs(s_i) > eps_i) while D > 0. With ``reference_regressor`` (the law of
    ``smc.reference_lyapunov_rates``) the check is per channel, L = L_v + L_omega: Ldot_i < 0
    wherever abs(s_i) > eps_i (then s_i e_i > 0 while K_s z_max < eps_i, and the friction term
    is <= 0); inside its layer a channel with s_i e_i < 0 may have Ldot_i > 0, reported as
    ``max_l_dot`` (``reference`` in the result says which law was checked).

    Returns
    -------
    dict
        ``n_samples``, ``max_l_dot_outside_layer``, ``max_l_dot`` (all samples),
        ``closed_form_max_abs_dev``, ``where`` (the sample of ``max_l_dot_outside_layer``),
        ``fraction_outside_layer``.
    """
    reference = gains.robust_options.reference_regressor
    ev = ColumnEvaluator(_robust_l_dot_function(reference))
    rb = gains.robust
    if not gains.robust_options.per_channel:  # the law then switches with the module's gamma and eps
        rb = rb.replace(gamma_v=gains.module.gamma, gamma_w=gains.module.gamma, eps_v=gains.module.eps_v,
                        eps_w=gains.module.eps_w)
    rng = np.random.default_rng(seed + 11)
    n = int(n_samples)
    V_c = np.vstack([rng.uniform(region.vr_min, region.vr_max, n), rng.uniform(-1, 1, n) * region.omega_r_max])
    e_c = np.vstack([rng.uniform(-1, 1, n) * region.ec_v_max, rng.uniform(-1, 1, n) * region.ec_w_max])
    V = V_c + e_c
    Vdot_c = np.vstack([rng.uniform(-1, 1, n) * region.vdot_c_max, rng.uniform(-1, 1, n) * region.omegadot_c_max])
    z = rng.uniform(-1, 1, (2, n)) * region.z_max
    theta_hat, theta = (rng.uniform(rb.resistance_min, rb.resistance_max, (2, n)) for _ in range(2))
    l_dot, closed = ev(V, V_c, Vdot_c, z, gains.module.to_vector(), gains.model.to_vector(), rb.to_vector(),
                       theta_hat, theta)
    g = gains.module
    s = e_c + (g.k_s0 + g.k_s1 * np.abs(e_c)) * z
    if reference:  # per channel: Ldot_i outside channel i's own layer; the worst channel at each sample
        l_dot, closed = np.asarray(l_dot).reshape(2, n), np.asarray(closed).reshape(2, n)
        out_i = np.abs(s) > np.array([rb.eps_v, rb.eps_w])[:, None]
        dev = float(np.max(np.abs(l_dot - closed)))
        outside = out_i.any(axis=0)
        worst_out = np.where(out_i, l_dot, -np.inf).max(axis=0)
        i = int(np.argmax(np.where(outside, worst_out, -np.inf))) if outside.any() else 0
        where = dict(v=float(V[0, i]), omega=float(V[1, i]), v_c=float(V_c[0, i]), omega_c=float(V_c[1, i]),
                     theta_hat=theta_hat[:, i].tolist(), theta=theta[:, i].tolist())
        return dict(n_samples=n, reference=True, per_channel=True, max_l_dot=float(l_dot.max()),
                    max_l_dot_outside_layer=float(worst_out[outside].max()) if outside.any() else None,
                    closed_form_max_abs_dev=dev, fraction_outside_layer=float(outside.mean()), where=where)
    l_dot, closed = np.ravel(l_dot), np.ravel(closed)
    outside = np.any(np.abs(s) > np.array([rb.eps_v, rb.eps_w])[:, None], axis=0)
    i = int(np.argmax(np.where(outside, l_dot, -np.inf))) if outside.any() else 0
    where = dict(v=float(V[0, i]), omega=float(V[1, i]), v_c=float(V_c[0, i]), omega_c=float(V_c[1, i]),
                 theta_hat=theta_hat[:, i].tolist(), theta=theta[:, i].tolist())
    return dict(n_samples=n, reference=bool(reference), max_l_dot=float(l_dot.max()),
                max_l_dot_outside_layer=float(l_dot[outside].max()) if outside.any() else None,
                closed_form_max_abs_dev=float(np.max(np.abs(l_dot - closed))),
                fraction_outside_layer=float(outside.mean()), where=where)
