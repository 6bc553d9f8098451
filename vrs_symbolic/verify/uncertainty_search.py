"""The worst acceleration mismatch over an uncertainty set and an operating region: structured points
(vertices, samples, the boundary layer's edges), then ipopt from adversarial starts, per channel
and sign (``_worst``; :func:`vrs_symbolic.verify.uncertainty.uncertainty_check` runs it).
"""

from __future__ import annotations

import functools
import itertools
from typing import Any

import casadi as ca
import numpy as np

from vrs_symbolic.params import GainSet, ModelParams, ModuleGains
from vrs_symbolic.symbolic import derivations
from vrs_symbolic.symbolic._util import unpack
from vrs_symbolic.symbolic.module import saturate_torque
from vrs_symbolic.symbolic.smc import sliding_surface
from vrs_symbolic.verify.evaluator import ColumnEvaluator
from vrs_symbolic.verify.inputs import OperatingRegion
from vrs_symbolic.verify.mismatch import CHANNELS, FACTORS, _plant_and_model, mismatch_function

__all__ = ["POINT_NAMES", "SAMPLE_BLOCK", "TORQUES"]

#: the two torque sets of the search: the torque the sliding-mode law commands over the region
#: (saturated at +-tau_max; what enters sdot in closed loop) and any torque within +-tau_max
TORQUES = ("controller", "box")
#: the coordinates of a point of each search, in order (the NLP's decision vector)
POINT_NAMES = {
    "controller": ("v_c", "omega_c", "e_v", "e_omega", "vdot_c", "omegadot_c", "z_v", "z_omega") + FACTORS,
    "box": ("v", "omega", "tau_left", "tau_right") + FACTORS,
}


@functools.lru_cache(maxsize=2)
def _point_function(torques: str) -> ca.Function:
    """``(x, nominal, plant_scales, compensation, gains) -> (d, V, tau)`` at a point x of a search.

    ``"controller"``: x = (V_c, e_c, Vdot_c, z, factors), V = V_c + e_c and tau the law's torque
    tau_eq + tau_sw (eqs (25)-(27), exact resolution, "model" mapping; as derived in
    :func:`vrs_symbolic.symbolic.derivations.derived_l2_dot`) on the controller's model (the nominal one, its
    resistance replaced by the estimate when ``compensation`` is on), saturated at +-tau_max. ``"box"``: x = (V, tau,
    factors). ``d`` from :func:`mismatch_function`.
    """
    x = ca.SX.sym("x", len(POINT_NAMES[torques]))
    nominal, scales, comp = ca.SX.sym("nominal", ModelParams.size()), ca.SX.sym("plant_scales", 3), ca.SX.sym("c", 3)
    gv = ca.SX.sym("gains", ModuleGains.size())
    factors = x[-len(FACTORS):]
    if torques == "controller":
        ins, _, _, extra = derivations.derived_l2_dot("model")
        law_torque = ca.Function("asmc_torque", ins, [extra["tau"]])  # ins: V, V_c, Vdot_c, z, gains, model
        V = x[0:2] + x[2:4]
        _, model = _plant_and_model(factors, nominal, scales, comp)  # the controller's model (with an estimate)
        tau = saturate_torque(law_torque(V, x[0:2], x[4:6], x[6:8], gv, model), unpack(nominal, ModelParams).tau_max)
    elif torques == "box":
        V, tau = x[0:2], x[2:4]
    else:
        raise ValueError(f"torques: expected one of {TORQUES}, got {torques!r}")
    d = mismatch_function()(V, tau, factors, nominal, scales, comp)
    return ca.Function(f"uncertainty_mismatch_{torques}", [x, nominal, scales, comp, gv], [d, V, tau],
                       ["x", "nominal", "plant_scales", "compensation", "gains"], ["d", "V", "tau"])


@functools.lru_cache(maxsize=2)
def _evaluator(torques: str) -> ColumnEvaluator:
    return ColumnEvaluator(_point_function(torques))


@functools.lru_cache(maxsize=2)
def _adversarial_solver(torques: str):
    """ipopt maximising w . d(x) over the box of x (w picks a channel and a sign)."""
    fn = _point_function(torques)
    x = ca.SX.sym("x", fn.size1_in(0))
    n, ng = ModelParams.size(), ModuleGains.size()
    p = ca.SX.sym("p", n + 3 + 3 + ng + 2)
    d = fn(x=x, nominal=p[:n], plant_scales=p[n:n + 3], compensation=p[n + 3:n + 6], gains=p[n + 6:n + 6 + ng])["d"]
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 200,
            "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8}
    return ca.nlpsol(f"uncertainty_adversary_{torques}", "ipopt", {"x": x, "p": p, "f": -ca.dot(p[-2:], d)}, opts)


def _box(torques: str, gs: GainSet, region: OperatingRegion, ranges) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of a search's point: the sliding-mode region of ``vrs verify`` (V = V_c + e_c)."""
    r = region
    if torques == "controller":
        hi = [r.vr_max, r.omega_r_max, r.ec_v_max, r.ec_w_max, r.vdot_c_max, r.omegadot_c_max, r.z_max, r.z_max]
        lo = [r.vr_min] + [-h for h in hi[1:]]
    else:
        tau_max = gs.plant_model.tau_max
        hi = [r.vr_max + r.ec_v_max, r.omega_r_max + r.ec_w_max, tau_max, tau_max]
        lo = [r.vr_min - r.ec_v_max, -hi[1], -tau_max, -tau_max]
    lo = lo + [ranges[n][0] for n in FACTORS]
    hi = hi + [ranges[n][1] for n in FACTORS]
    return np.array(lo, float), np.array(hi, float)


def _vertices(lo, hi) -> np.ndarray:
    return np.array(list(itertools.product(*[sorted({a, b}) for a, b in zip(lo, hi)]))).T


#: uniform samples evaluated at once (bounds the memory whatever --samples is)
SAMPLE_BLOCK = 250_000


def _structured_points(lo, hi, plant_scales, compensation) -> np.ndarray:
    """Every vertex of the box and, with a compensated range, the vertices moved onto the kinks
    R = r_min, r_max of the projection."""
    vertices = _vertices(lo, hi)
    parts = [vertices]
    if compensation is not None:
        i_r, i_g = lo.size - len(FACTORS) + FACTORS.index("resistance"), lo.size - len(FACTORS) + FACTORS.index("ground")
        for bound in compensation:
            moved = vertices.copy()
            with np.errstate(divide="ignore", invalid="ignore"):
                moved[i_r] = bound / (plant_scales[2] * moved[i_g])
            keep = np.isfinite(moved[i_r]) & (moved[i_r] >= lo[i_r]) & (moved[i_r] <= hi[i_r])
            parts.append(moved[:, keep])
    return np.hstack(parts)


def _point_blocks(structured: np.ndarray, lo, hi, rng, n_samples: int):
    """The structured points, then ``n_samples`` uniform samples of the box in blocks."""
    yield structured
    for start in range(0, n_samples, SAMPLE_BLOCK):
        n = min(SAMPLE_BLOCK, n_samples - start)
        yield lo[:, None] + (hi - lo)[:, None] * rng.random((lo.size, n))


@functools.lru_cache(maxsize=1)
def _surface_evaluator() -> ColumnEvaluator:
    """s of eq (22) at (e_c, z) for the gains: where the layer's edges are (the kinks of sat)."""
    e_c, z, gv = ca.SX.sym("e_c", 2), ca.SX.sym("z", 2), ca.SX.sym("gains", ModuleGains.size())
    g = unpack(gv, ModuleGains)
    return ColumnEvaluator(ca.Function("sliding_surface", [e_c, z, gv], [sliding_surface(e_c, z, g.k_s0, g.k_s1)]))


def _on_layer_edges(X: np.ndarray, gs: GainSet, lo, hi, iterations: int = 60) -> np.ndarray:
    """Controller-search points moved onto the edges s_i = +-eps_i of the boundary layer.

    sat(s, eps) has kinks there, where a maximum of the mismatch can sit between vertices (the
    commanded acceleration is full from the edge on, the resistance changes with e_c) and
    where ipopt's gradients do not lead. For each channel and edge, e_c,i is found by
    bisection on s (increasing in e_c while D > 0), for every point whose e_c range holds it.
    """
    ev, gv = _surface_evaluator(), gs.module.to_vector()
    eps = np.array([gs.module.eps_v, gs.module.eps_w])
    parts = []
    for i in range(2):
        for sign in (1.0, -1.0):
            a, b = np.full(X.shape[1], lo[2 + i]), np.full(X.shape[1], hi[2 + i])
            moved = X.copy()
            for _ in range(iterations):
                moved[2 + i] = (a + b) / 2
                s = ev(moved[2:4], moved[6:8], gv)[0][i]
                below = s < sign * eps[i]
                a, b = np.where(below, moved[2 + i], a), np.where(below, b, moved[2 + i])
            moved[2 + i] = (a + b) / 2
            s = ev(moved[2:4], moved[6:8], gv)[0][i]
            parts.append(moved[:, np.abs(s - sign * eps[i]) <= 1e-9 * max(1.0, eps[i])])
    return np.hstack(parts)


def _worst(torques, gs, lo, hi, blocks, comp_vec, rng, n_starts: int, n_refine: int) -> dict[str, Any]:
    """Per channel, the largest |d_i|: over the points of ``blocks``, then ipopt from the
    ``n_refine`` best of them and from ``n_starts`` random starts, for each sign."""
    ev, solver = _evaluator(torques), _adversarial_solver(torques)
    nominal, scales, gv = gs.model.to_vector(), _plant_scales(gs), gs.module.to_vector()
    directions = [(i, sign) for i in range(len(CHANNELS)) for sign in (1.0, -1.0)]
    keep = max(1, n_refine)
    top = {k: (np.empty(0), np.empty((lo.size, 0))) for k in directions}  # best values and points so far
    n_points = 0
    for X in blocks:
        n_points += X.shape[1]
        d = ev.named(x=X, nominal=nominal, plant_scales=scales, compensation=comp_vec, gains=gv)["d"]
        for i, sign in directions:
            block = sign * d[i]
            mine = np.argpartition(block, -keep)[-keep:] if block.size > keep else np.arange(block.size)
            values, points = top[(i, sign)]
            values, points = np.concatenate([values, block[mine]]), np.hstack([points, X[:, mine]])
            best = np.argsort(values, kind="stable")[-keep:]
            top[(i, sign)] = (values[best], points[:, best])
    names = POINT_NAMES[torques]
    out: dict[str, Any] = {}
    n_solves = n_converged = 0
    for i, ch in enumerate(CHANNELS):
        best = dict(sampled=-np.inf, sampled_at=None, adversarial=-np.inf, adversarial_at=None)
        for sign in (1.0, -1.0):
            values, points = top[(i, sign)]
            if values[-1] > best["sampled"]:
                best["sampled"], best["sampled_at"] = float(values[-1]), points[:, -1].copy()
            starts = list(points[:, -n_refine:].T) if n_refine else []
            starts += list((lo[:, None] + (hi - lo)[:, None] * rng.random((lo.size, n_starts))).T)
            w = np.zeros(2)
            w[i] = sign
            p = np.concatenate([nominal, scales, comp_vec, gv, w])
            for x0 in starts:
                sol = solver(x0=np.clip(x0, lo, hi), p=p, lbx=lo, ubx=hi)
                n_solves += 1
                n_converged += bool(solver.stats().get("success", False))
                x = np.clip(np.array(sol["x"]).ravel(), lo, hi)
                value = float(sign * ev.named(x=x, nominal=nominal, plant_scales=scales, compensation=comp_vec,
                                              gains=gv)["d"][i, 0])
                if value > best["adversarial"]:
                    best["adversarial"], best["adversarial_at"] = value, x
        at = best["adversarial_at"] if best["adversarial"] >= best["sampled"] else best["sampled_at"]
        point = ev.named(x=at, nominal=nominal, plant_scales=scales, compensation=comp_vec, gains=gv)
        V, tau = point["V"], point["tau"]
        where = {k: float(v) for k, v in zip(names, at)}
        where.update({"v": float(V[0, 0]), "omega": float(V[1, 0]), "tau_left": float(tau[0, 0]),
                      "tau_right": float(tau[1, 0])})
        out[ch] = dict(max_abs=max(best["sampled"], best["adversarial"]), where=where,
                       sampled=best["sampled"], adversarial=best["adversarial"])
    out["n_points"], out["n_solves"], out["n_converged"] = n_points, n_solves, n_converged
    return out


def _plant_scales(gs: GainSet) -> np.ndarray:
    return np.array([gs.plant.mass_scale, gs.plant.inertia_scale, gs.plant.friction_scale])
