"""The cascade of the kinematic law and the sliding mode: what the paper's L = L1 + L2 leaves out.

With a velocity error e_c = V - V_c = (e_v, e_omega) the derivative of L1 = W1 (eq (19)) along
the derived error model eq (18) is not eq (20) but

    W1dot = -K_x e_x^2 - (K_th v_r / K_y) sin^2 e_th - e_x e_v - sin(e_th) e_omega / K_y,

and the paper's sum L1 + L2 (eqs (28)-(31)) drops the two cross terms. Two checks, for the
paper's law and for the rate-aware law (speed-scheduled gains: K_y sigma^2, K_th sigma, and W1
with K_y sigma^2):

* :func:`cascade_sampled_check` -- L = W1 + lambda L2, L2 = s^T s / 2 (eq (30)), with
  sdot = -gamma D sat(s, eps) (the nominal ASMC, exact resolution; :mod:`vrs_symbolic.symbolic.smc`)
  and e_c = s - K_s z (eq (22)), sampled over (e, v_r, omega_r, s, z): where is Ldot > 0?
* :func:`iss_gains` -- the ISS-style bound Young's inequality gives,
  W1dot <= -K_x e_x^2 / 2 - c sin^2 e_th / 2 + e_v^2 / (2 K_x) + e_omega^2 / (2 c K_y^2),
  c = K_th v_r / K_y: the gains from e_v^2 and e_omega^2 to W1dot, and the same checked on samples.
  (W1dot has no e_y term, so this bounds the growth of W1, i.e. W1(t) <= W1(0) + the gains
  times the integral of |e_c|^2; it is not an ISS estimate of e_y.)
"""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import numpy as np

from vrs_symbolic.symbolic import derivations
from vrs_symbolic.params import GainSet, RateAwareGains, RateAwareOptions
from vrs_symbolic.symbolic._util import sat, unpack
from vrs_symbolic.symbolic.backstepping import lyapunov_W1, rate_aware_kinematic_law, scheduled_gains, speed_schedule
from vrs_symbolic.symbolic.smc import lyapunov_L2, surface_rate_factor
from vrs_symbolic.verify.evaluator import ColumnEvaluator
from vrs_symbolic.verify.inputs import _positive_finite, named_point

__all__ = ["cascade_function", "cascade_sampled_check", "iss_gains"]


@functools.lru_cache(maxsize=4)
def cascade_function(schedule: bool) -> ca.Function:
    """``cascade(e[3], V_r[2], s[2], z[2], gains[8], rate_aware[5], T, lam) -> (Ldot, W1dot, L2dot, cross, iss_rhs)``.

    ``gains`` is the ModuleGains vector; with ``schedule`` the kinematic law and W1 use the
    scheduled K_y, K_th. ``cross`` is -e_x e_v - sin(e_th) e_omega / K_y (derived, as the
    difference of W1dot with and without e_c); ``iss_rhs`` the right side of the Young bound.
    """
    e, V_r, s, z = ca.SX.sym("e", 3), ca.SX.sym("V_r", 2), ca.SX.sym("s", 2), ca.SX.sym("z", 2)
    g, ra, T, lam = ca.SX.sym("gains", 8), ca.SX.sym("rate_aware", RateAwareGains.size()), ca.SX.sym("T"), ca.SX.sym("lam")
    K_x, K_y, K_th, k_s0, k_s1, gamma, eps_v, eps_w = (g[i] for i in range(8))
    opts = RateAwareOptions(schedule=schedule)
    V_c = rate_aware_kinematic_law(e, V_r, K_x, K_y, K_th, unpack(ra, RateAwareGains), T, opts)
    K_y_eff, K_th_eff = (scheduled_gains(K_y, K_th, speed_schedule(V_r[0], T, ra[1])) if schedule else (K_y, K_th))
    # e_c from s = e_c + K_s(e_c) z (eq (22)) is implicit through K_s(e_c) = k_s0 + k_s1 |e_c|: solved
    # elementwise, e_c = (s - k_s0 z) / (1 + k_s1 sgn(e_c) z) with sgn(e_c) = sgn(s - k_s0 z) where D > 0
    num = s - k_s0 * z
    e_c = num / (1 + k_s1 * ca.sign(num) * z)
    ode = derivations.error_model_function()  # derived eq (18)
    W1 = lyapunov_W1(e, K_y_eff)  # eq (19) (scheduled K_y for the rate-aware law)
    grad = ca.gradient(W1, e)
    w1dot = ca.dot(grad, ode(e, V_c + e_c, V_r))
    w1dot_nominal = ca.dot(grad, ode(e, V_c, V_r))
    D = surface_rate_factor(e_c, z, k_s1)
    sdot = -gamma * D * sat(s, ca.vertcat(eps_v, eps_w))  # nominal ASMC, exact resolution (smc.py)
    l2dot = ca.dot(ca.gradient(lyapunov_L2(s), s), sdot)  # d/dt of L2 = s^T s / 2, eq (30)
    c = K_th_eff * V_r[0] / K_y_eff
    iss_rhs = (-K_x * e[0] ** 2 / 2 - c * ca.sin(e[2]) ** 2 / 2 + e_c[0] ** 2 / (2 * K_x)
               + e_c[1] ** 2 / (2 * ca.fmax(c, 1e-12) * K_y_eff**2))
    return ca.Function("cascade", [e, V_r, s, z, g, ra, T, lam],
                       [w1dot + lam * l2dot, w1dot, l2dot, w1dot - w1dot_nominal, iss_rhs],
                       ["e", "V_r", "s", "z", "gains", "rate_aware", "T", "lam"],
                       ["Ldot", "W1dot", "L2dot", "cross", "iss_rhs"])


def cascade_sampled_check(gains: GainSet, region, rate_hz: float, *, rate_aware: bool = False,
                          lambdas=(0.1, 1.0, 10.0), n_samples: int = 200_000, s_max: float = 1.0,
                          seed: int = 0) -> dict[str, Any]:
    """Sign of d/dt (L1 + lambda L2) over (e, v_r, omega_r) of the region, s in [-s_max, s_max]^2, z in [-z_max, z_max]^2.

    Returns, per lambda, the fraction of samples with Ldot > 0 (overall, outside the boundary
    layer |s| > eps, and on it), the largest Ldot and where; and the largest violation of the
    Young bound (should be <= 0 up to rounding).
    """
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    schedule = bool(rate_aware and gains.rate_aware_options.schedule)
    ev = ColumnEvaluator(cascade_function(schedule))
    rng = np.random.default_rng(seed + 21)
    x = region.sample(rng, int(n_samples))
    s = rng.uniform(-s_max, s_max, (2, int(n_samples)))
    z = rng.uniform(-region.z_max, region.z_max, (2, int(n_samples)))
    g, ra = gains.module.to_vector(), gains.rate_aware.to_vector()
    eps = np.array([gains.module.eps_v, gains.module.eps_w])[:, None]
    outside = np.any(np.abs(s) > eps, axis=0)
    out: dict[str, Any] = dict(law="rate-aware" if schedule else "paper", n_samples=int(n_samples), s_max=s_max,
                               z_max=region.z_max, per_lambda=[])
    # W1dot, the cross terms and the Young bound do not depend on lambda
    def rates(s, lam):  # the cascade's rates at the samples, by name (cascade_function)
        return ev.named(e=x[:3], V_r=x[3:5], s=s, z=z, gains=g, rate_aware=ra, T=[T], lam=[lam])

    at0 = rates(s, 0.0)
    out["max_iss_bound_violation"] = float(np.max(at0["W1dot"][0] - at0["iss_rhs"][0]))
    out["max_cross_term"] = float(np.max(at0["cross"][0]))
    for lam in lambdas:
        Ldot = rates(s, lam)["Ldot"]
        pos = Ldot[0] > 1e-12
        i = int(np.argmax(Ldot[0]))
        out["per_lambda"].append(dict(
            lam=float(lam), fraction_positive=float(np.mean(pos)),
            fraction_positive_outside_layer=float(np.mean(pos[outside])) if outside.any() else None,
            fraction_positive_in_layer=float(np.mean(pos[~outside])) if (~outside).any() else None,
            max_Ldot=float(Ldot[0, i]),
            where=named_point(x[:, i], s_v=s[0, i], s_omega=s[1, i], z_v=z[0, i], z_omega=z[1, i])))
    # on the sliding surface s = 0 (where the ASMC keeps it) L2dot = 0 but e_c = -K_s z is not 0:
    # Ldot = W1dot with the cross terms, for every lambda
    Ldot = rates(np.zeros_like(s), 1.0)["Ldot"]
    pos = Ldot[0] > 1e-12
    i = int(np.argmax(Ldot[0]))
    out["on_surface"] = dict(fraction_positive=float(np.mean(pos)), max_Ldot=float(Ldot[0, i]),
                             where=named_point(x[:, i], z_v=z[0, i], z_omega=z[1, i]))
    return out


def iss_gains(gains: GainSet, rate_hz: float, vr_values=(1.0, 5.0, 13.3), *, rate_aware: bool = False) -> list[dict]:
    """The gains of the Young bound (module doc) from e_v^2 and e_omega^2 to W1dot, per reference speed."""
    from vrs_symbolic.verify.schedule import _scheduled_gain_evaluator

    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    m = gains.module
    v = np.asarray([_positive_finite("vr_values", x) for x in vr_values], float)
    if rate_aware and gains.rate_aware_options.schedule:
        # speed_schedule and scheduled_gains of symbolic/backstepping.py, evaluated at each speed
        k_eff, sigma = _scheduled_gain_evaluator()(v[None, :], [T], [gains.rate_aware.schedule_vT], m.kinematic)
        K_y, K_th, sigma = k_eff[1], k_eff[2], sigma[0]
    else:
        K_y, K_th, sigma = np.full(v.size, m.K_y), np.full(v.size, m.K_th), np.ones(v.size)
    rows = []
    for j, vj in enumerate(v):
        c = K_th[j] * vj / K_y[j]
        rows.append(dict(v_r=float(vj), sigma=float(sigma[j]), gain_e_v=1 / (2 * m.K_x),
                         gain_e_omega=float(1 / (2 * c * K_y[j] ** 2)), dissipation_sin2=float(c / 2)))
    return rows
