"""What the gains can absorb: the worst acceleration mismatch over an uncertainty set, per channel.

``vrs verify --uncertainty mass=0.3,inertia=0.3,resistance=0.4`` (issue 20). The set is given in
the syntax of ``vrs campaign --vary`` and parsed by the same parser
(:func:`vrs_symbolic.campaign.variations.parse_variations`), with the campaign's meaning of each
spread: a factor on the gain set's ``[plant]`` scales (``mass_scale``, ``inertia_scale``,
``friction_scale``), so the plant is ``model.scaled(mass=mass_scale f_m, inertia=inertia_scale
f_i, friction=friction_scale f_r g)`` (:meth:`~vrs_symbolic.params.ModelParams.scaled`), ``g`` the
ground's stick-slip factor of a scenario (:func:`ground_resistance_range`).

Why the acceleration mismatch: with the "model" mapping of eq (26) and the exact resolution of
eq (25), the torque tau = tau_eq + tau_sw applied to the *plant* gives

    sdot = D (d - gamma sat(s, eps)),   D = 1 + k_s1 sgn(e_c) z,
    d = Mbar_p^-1 (Bbar tau - fbar_p(V)) - Mbar^-1 (Bbar tau - fbar(V))

(plant minus nominal acceleration of eq (16) at the same velocity and torques; the derivation is
:func:`vrs_symbolic.symbolic.derivations.derived_l2_dot` with its mismatch input). Channel by channel, s_i
sdot_i < 0 outside the boundary layer iff |d_i| < gamma_i (D_i > 0): the worst |d_i| over the
set is what gamma_i must exceed. :func:`uncertainty_check` computes it from
:func:`~vrs_symbolic.symbolic.module.velocity_dynamics` with the plant and model parameter
vectors (:func:`mismatch_function`), on points of the region and then refined by ipopt from
adversarial starts, as the continuous check does
(:func:`~vrs_symbolic.verify.continuous.adversarial_search`). The points: every vertex of the
region (the factors at the vertices of the set), uniform samples inside it, and the vertices
moved onto the kinks where a maximum can sit between vertices (the edges s = +-eps of the
boundary layer; with an estimate, the projection bounds); the best points and random ones
start ipopt, per channel and sign.

The region is that of the sliding-mode check of ``vrs verify`` (:class:`OperatingRegion`): V_c
within v_r in [vr_min, vr_max] (``--vr-max``), |omega_r| <= omega_r_max (``--omega-max``), V =
V_c + e_c, commanded accelerations Vdot_c and the integral z within their bounds. The torque is
the one the law commands there (tau_eq + tau_sw, saturated at +-tau_max): the mismatch that
enters sdot in closed loop, and what decides. Note that it grows with gamma (tau_sw commands
gamma of acceleration, and a mass or inertia error scales every commanded acceleration). As a
bound, the mismatch for *any* torque within +-tau_max (and V in the same box) is also reported
(``any_torque_mismatch``): it is far larger (full torque commands accelerations the region
never asks for) and does not decide.

The condition at the control rate (:func:`discrete_condition`) is derived in its docstring.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from vrs_symbolic.campaign.variations import RELATIVE, VariationSpec, parse_variations
from vrs_symbolic.params import GainSet, ModelParams, ModuleGains, ParamError
from vrs_symbolic.symbolic._util import unpack
from vrs_symbolic.symbolic.module import velocity_dynamics
from vrs_symbolic.verify.evaluator import ColumnEvaluator
from vrs_symbolic.verify.inputs import OperatingRegion, _positive_finite, _positive_int, resolve_gains

__all__ = ["CHANNELS", "FACTORS", "POINT_NAMES", "UncertaintyResult", "channel_authority",
           "compensated_resistance", "discrete_condition", "ground_resistance_range", "mismatch_function",
           "uncertainty_check", "uncertainty_factor_ranges"]

#: the two channels of the sliding mode: longitudinal (s_v) and yaw (s_omega)
CHANNELS = ("v", "omega")
UNITS = {"v": "m/s^2", "omega": "rad/s^2"}
#: the factors of the plant the mismatch depends on, in the order of the ``factors`` input
FACTORS = ("mass", "inertia", "resistance", "ground")
#: the variations of ``--vary`` that change a module's accelerations (the others: start offsets,
#: link stiffness, do not enter the mismatch of one module's dynamics)
ACCELERATION_VARIATIONS = ("mass", "inertia", "resistance")


def _scaled_vector(mp, **factors):
    """The ModelParams vector of ``mp`` (an unpacked symbolic vector) scaled as ModelParams.scaled says."""
    entries = ModelParams.scaled_entries(mp, **factors)
    return ca.vertcat(*[entries.get(name, getattr(mp, name)) for name in ModelParams.layout()])


@functools.lru_cache(maxsize=1)
def mismatch_function() -> ca.Function:
    """``uncertainty_mismatch(V[2], tau[2], factors[4], nominal[13], plant_scales[3], compensation[3]) -> d[2]``.

    ``d`` is the plant's acceleration minus the controller model's (eq (16), both from
    :func:`~vrs_symbolic.symbolic.module.velocity_dynamics`) at velocity ``V`` and track
    torques ``tau``. The plant is ``nominal`` scaled (:meth:`ModelParams.scaled`) by mass
    ``plant_scales[0] f_m``, inertia ``plant_scales[1] f_i`` and resistance ``plant_scales[2] f_r
    g``, with ``factors = (f_m, f_i, f_r, g)``. ``compensation = (on, r_min, r_max)``: with ``on``
    = 0 the controller's model is ``nominal`` (the raw mismatch); with ``on`` = 1 its
    resistance is ``nominal``'s times the estimate r_hat = clip(R, r_min, r_max) of the plant's
    resistance factor R = plant_scales[2] f_r g (an online estimate with projection onto
    [r_min, r_max] that the equivalent torque compensates): what remains is the residual.
    """
    V, tau = ca.SX.sym("V", 2), ca.SX.sym("tau", 2)
    f = ca.SX.sym("factors", len(FACTORS))
    nominal = ca.SX.sym("nominal", ModelParams.size())
    scales = ca.SX.sym("plant_scales", 3)
    comp = ca.SX.sym("compensation", 3)
    plant, model = _plant_and_model(f, nominal, scales, comp)
    d = velocity_dynamics(V, tau, unpack(plant, ModelParams)) - velocity_dynamics(V, tau, unpack(model, ModelParams))
    return ca.Function("uncertainty_mismatch", [V, tau, f, nominal, scales, comp], [d],
                       ["V", "tau", "factors", "nominal", "plant_scales", "compensation"], ["d"])


def _plant_and_model(f, nominal, scales, comp):
    """The plant's and the controller model's ModelParams vectors (see :func:`mismatch_function`)."""
    nom = unpack(nominal, ModelParams)
    resistance = scales[2] * f[2] * f[3]
    plant = _scaled_vector(nom, mass=scales[0] * f[0], inertia=scales[1] * f[1], friction=resistance)
    estimate = ca.fmin(comp[2], ca.fmax(comp[1], resistance))
    model = _scaled_vector(nom, friction=ca.if_else(comp[0] > 0.5, estimate, 1.0))
    return plant, model


def ground_resistance_range(scenario) -> tuple[float, float]:
    """The range of the ground's resistance factor that a scenario's ``[ground]`` table draws.

    ``a`` is ``stick_slip_amplitude`` and ``mean`` the declared ``ground_mean``: the
    ``"zero_mean"`` model draws in [mean - a, mean + a], the ``"biased"`` one in
    [mean, mean + a] (:class:`~vrs_symbolic.scenarios.Scenario`). The factor multiplies the
    plant's resistance (the simulator scales mu_roll, mu_turn, c_v, c_w by it). The lower end is
    clipped at 0 (a resistance factor is >= 0). None or a scenario without stick-slip: (1, 1).
    """
    if scenario is None:
        return (1.0, 1.0)
    a = float(getattr(scenario, "stick_slip_amplitude", 0.0) or 0.0)
    if a == 0.0:
        return (1.0, 1.0)
    mean = float(getattr(scenario, "ground_mean", 1.0))
    low = mean if getattr(scenario, "ground_model", "zero_mean") == "biased" else mean - a
    return (max(0.0, low), mean + a)


def channel_authority(gain_set) -> dict[str, tuple[float, float]]:
    """The switching authority per channel: ``{"v": (gamma, eps_v), "omega": (gamma, eps_w)}``.

    Today one gamma of ``[module]`` for both channels, with its eps_v, eps_w. A gain set with
    per-channel values (``gain_set.robust_options.per_channel`` true) gives
    ``gain_set.robust.gamma_v, eps_v, gamma_w, eps_w`` instead.
    """
    options = getattr(gain_set, "robust_options", None)
    if getattr(options, "per_channel", False):
        r = gain_set.robust
        return {"v": (float(r.gamma_v), float(r.eps_v)), "omega": (float(r.gamma_w), float(r.eps_w))}
    m = gain_set.module
    return {"v": (float(m.gamma), float(m.eps_v)), "omega": (float(m.gamma), float(m.eps_w))}


def compensated_resistance(gain_set) -> tuple[float, float] | None:
    """The resistance-factor interval an online estimate tracks, or None without one.

    ``(gain_set.robust.resistance_min, resistance_max)`` when
    ``gain_set.robust_options.estimate_resistance`` is true (read with getattr: a gain set
    without a ``[robust]`` table has none).
    """
    options = getattr(gain_set, "robust_options", None)
    if not getattr(options, "estimate_resistance", False):
        return None
    r = gain_set.robust
    return (float(r.resistance_min), float(r.resistance_max))


def uncertainty_factor_ranges(spec, gains: GainSet, ground: tuple[float, float] = (1.0, 1.0)
                              ) -> tuple[dict[str, tuple[float, float]], tuple[str, ...]]:
    """The factor interval of each of :data:`FACTORS`, and the names of the spec that do not enter.

    A relative spread s gives [1 - s, 1 + s]; an absolute one (mass in kg, inertia in kg m^2) a
    change of +-s of the plant's value, as the factor it amounts to (the campaign's
    :func:`~vrs_symbolic.campaign.variations.draw_trial`). ``ground`` is the interval of the
    ground factor (:func:`ground_resistance_range`).

    Raises
    ------
    ParamError
        A bad spec (the campaign parser's messages, which name the variation), or an absolute
        spread that makes the plant's value <= 0.
    """
    spec = parse_variations(spec)
    plant = gains.plant_model
    ranges: dict[str, tuple[float, float]] = {}
    for name, base in (("mass", plant.m), ("inertia", plant.I), ("resistance", 1.0)):
        v = spec.get(name)
        if v is None:
            ranges[name] = (1.0, 1.0)
        elif v.kind == RELATIVE:
            ranges[name] = (1.0 - v.spread, 1.0 + v.spread)
        else:
            if base - v.spread <= 0:
                raise ParamError(f"vary: absolute {name} spread {v.spread!r} makes the plant value <= 0 ({base!r})")
            ranges[name] = ((base - v.spread) / base, (base + v.spread) / base)
    lo, hi = (float(ground[0]), float(ground[1]))
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
        raise ValueError(f"ground: expected an interval 0 <= lo <= hi, got {ground!r}")
    ranges["ground"] = (lo, hi)
    ignored = tuple(n for n in spec.names if n not in ACCELERATION_VARIATIONS)
    return ranges, ignored


def discrete_condition(gamma: float, eps: float, T: float, d_max: float, D_min: float, D_max: float) -> dict[str, Any]:
    """Whether the boundary layer |s| <= eps is reached and kept at the control period T.

    Derivation. The torque is computed at t_k and held over the period, so (to first order in
    T, with d and D as at t_k) the sampled sliding variable obeys

        s_{k+1} = s_k + T D (d - gamma sat(s_k, eps)),   |d| <= d_max,  D in [D_min, D_max].

    Outside the layer (s_k > eps; s_k < -eps alike) s decreases by T D (gamma - d) >= T D_min
    (gamma - d_max) per period, so it enters the layer after finitely many periods iff
    d_max < gamma (and D_min > 0: the continuous condition). Entering it must not carry s past
    the opposite edge: from just above eps the next value is at least eps - T D_max (gamma +
    d_max), which is >= -eps iff

        T D_max (gamma + d_max) <= 2 eps.                                         (*)

    Inside the layer s_{k+1} = (1 - a) s_k + T D d with a = T D gamma / eps: for a <= 1 the
    layer is invariant iff d_max <= gamma; for 1 < a the worst case |s_{k+1}| = (a - 1) eps +
    T D d_max <= eps is again (*). So the layer is reached and invariant iff d_max < gamma and
    (*) holds; (*) bounds the mismatch the rate allows, d_max <= 2 eps / (T D_max) - gamma, and
    needs gamma T D_max / eps < 2 even without a mismatch. With a = gamma T D_max / eps <= 1 the
    decay inside the layer is also monotone (no sign change of s: no overshoot); for 1 < a < 2
    it overshoots and still converges (reported, not a failure).

    Returns
    -------
    dict
        ``gamma_T_over_eps``, ``reaching`` (d_max < gamma and D_min > 0), ``rate_ok`` (*),
        ``monotone_in_layer`` (a <= 1), ``rate_allows`` (2 eps / (T D_max) - gamma),
        ``tolerated`` (the largest mismatch both allow: min(gamma, rate_allows)).
    """
    rate_allows = 2.0 * eps / (T * D_max) - gamma
    return dict(gamma_T_over_eps=gamma * T / eps, reaching=bool(D_min > 0 and d_max < gamma),
                rate_ok=bool(T * D_max * (gamma + d_max) <= 2.0 * eps),
                monotone_in_layer=bool(gamma * T * D_max / eps <= 1.0), rate_allows=rate_allows,
                tolerated=min(gamma, rate_allows))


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
    from vrs_symbolic.symbolic import derivations
    from vrs_symbolic.symbolic.module import saturate_torque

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
    return ca.Function(f"uncertainty_mismatch_{torques}", [x, nominal, scales, comp, gv], [d, V, tau])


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
    d = fn(x, p[:n], p[n:n + 3], p[n + 3:n + 6], p[n + 6:n + 6 + ng])[0]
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
    from vrs_symbolic.symbolic.smc import sliding_surface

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
        d = ev(X, nominal, scales, comp_vec, gv)[0]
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
                value = float(sign * ev(x, nominal, scales, comp_vec, gv)[0][i, 0])
                if value > best["adversarial"]:
                    best["adversarial"], best["adversarial_at"] = value, x
        at = best["adversarial_at"] if best["adversarial"] >= best["sampled"] else best["sampled_at"]
        _, V, tau = ev(at, nominal, scales, comp_vec, gv)
        where = {k: float(v) for k, v in zip(names, at)}
        where.update({"v": float(V[0, 0]), "omega": float(V[1, 0]), "tau_left": float(tau[0, 0]),
                      "tau_right": float(tau[1, 0])})
        out[ch] = dict(max_abs=max(best["sampled"], best["adversarial"]), where=where,
                       sampled=best["sampled"], adversarial=best["adversarial"])
    out["n_points"], out["n_solves"], out["n_converged"] = n_points, n_solves, n_converged
    return out


def _plant_scales(gs: GainSet) -> np.ndarray:
    return np.array([gs.plant.mass_scale, gs.plant.inertia_scale, gs.plant.friction_scale])


@dataclass
class UncertaintyResult:
    """What :func:`uncertainty_check` found (see :meth:`to_dict` for the JSON layout).

    ``channels[ch]`` holds, per channel of :data:`CHANNELS`: ``raw_mismatch`` (worst |d| with
    the nominal model), ``residual_mismatch`` (with the compensated resistance; equal to the raw
    one without an estimate), where each was found, the sampled and adversarial values, the
    authority (``gamma``, ``eps``) and the conditions of :func:`discrete_condition` on the
    residual, and ``covered``.
    """

    gains_source: str
    spec: str
    factors: dict[str, tuple[float, float]]
    ignored: tuple[str, ...]
    region: OperatingRegion
    rate_hz: float
    compensation: tuple[float, float] | None
    scenario: str | None
    D_range: tuple[float, float]
    channels: dict[str, dict[str, Any]]
    search: dict[str, Any] = field(default_factory=dict)

    @property
    def runs_out(self) -> tuple[str, ...]:
        """The channels whose authority does not cover the set."""
        return tuple(ch for ch in CHANNELS if not self.channels[ch]["covered"])

    @property
    def ok(self) -> bool:
        return not self.runs_out

    def to_dict(self) -> dict[str, Any]:
        """``covered``, ``runs_out``, ``channels`` (per channel: ``raw_mismatch``, ``residual_mismatch``,
        ``gamma``, ``eps``, ``tolerated_mismatch``, the conditions ...), the set and the search."""
        from vrs_symbolic.verify.results import _jsonable

        r = self.region
        return _jsonable(dict(
            check="uncertainty", covered=self.ok, runs_out=list(self.runs_out), gains=self.gains_source,
            uncertainty=self.spec, scenario=self.scenario,
            factors={k: list(v) for k, v in self.factors.items()}, ignored_variations=list(self.ignored),
            compensated_resistance=None if self.compensation is None else list(self.compensation),
            rate_hz=self.rate_hz, period_s=1.0 / self.rate_hz, D_range=list(self.D_range),
            region=dict(v=[r.vr_min - r.ec_v_max, r.vr_max + r.ec_v_max],
                        omega=[-(r.omega_r_max + r.ec_w_max), r.omega_r_max + r.ec_w_max],
                        vr_min=r.vr_min, vr_max=r.vr_max, omega_r_max=r.omega_r_max, ec_v_max=r.ec_v_max,
                        ec_w_max=r.ec_w_max, z_max=r.z_max),
            channels=self.channels, search=self.search))

    def to_json(self) -> str:
        """Strict JSON of :meth:`to_dict`, indented, final newline."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"

    def summary(self) -> str:
        """The Markdown/terminal table, one row per channel, and the verdict."""
        lines = [f"vrs verify --uncertainty {self.spec} (gains {self.gains_source}, {self.rate_hz:g} Hz"
                 + (f", scenario {self.scenario}" if self.scenario else "") + ")",
                 "  factors on the [plant] scales: " + ", ".join(f"{k} [{a:.4g}, {b:.4g}]" for k, (a, b) in self.factors.items())
                 + (f"; not in the mismatch: {', '.join(self.ignored)}" if self.ignored else "")
                 + ("" if self.compensation is None else
                    f"; estimate compensates resistance factors in [{self.compensation[0]:g}, {self.compensation[1]:g}]"),
                 "",
                 "| channel | mismatch | residual | any torque | gamma | eps | gamma T/eps | rate allows | covered |",
                 "|---|---|---|---|---|---|---|---|---|"]
        for ch in CHANNELS:
            c = self.channels[ch]
            lines.append(f"| {ch} | {c['raw_mismatch']:.4g} {c['units']} | {c['residual_mismatch']:.4g} | "
                         f"{c['any_torque_mismatch']:.4g} | {c['gamma']:g} | {c['eps']:g} | {c['gamma_T_over_eps']:.3g} | "
                         f"{c['rate_allows']:.4g} | {'yes' if c['covered'] else 'NO: ' + '; '.join(c['reasons'])} |")
        lines.append("")
        lines.append("  mismatch: worst |plant - model acceleration| under the law's torques over the region; residual: "
                     "what an estimate of the resistance leaves (= mismatch without one); any torque: any "
                     "|tau| <= tau_max (a bound, not the decision); rate allows: the largest mismatch the boundary "
                     "layer absorbs at the rate, 2 eps / (T D_max) - gamma")
        lines.append("")
        if self.ok:
            lines.append("  the switching authority covers the set in both channels")
        else:
            lines.append(f"  runs out: {', '.join(self.runs_out)} (" + "; ".join(
                f"{ch}: worst mismatch {self.channels[ch]['residual_mismatch']:.4g} {UNITS[ch]} at "
                + ", ".join(f"{k} {v:+.3g}" for k, v in self.channels[ch]["residual_where"].items()
                            if k not in FACTORS or self.factors[k][0] != self.factors[k][1])
                for ch in self.runs_out) + ")")
        return "\n".join(lines)


def uncertainty_check(gains=None, uncertainty="mass=0.3,inertia=0.3,resistance=0.4", *,
                      region: OperatingRegion | None = None, rate_hz: float = 10.0, scenario=None,
                      compensated_resistance_range: tuple[float, float] | None = None,
                      n_samples: int = 200_000, n_starts: int = 8, n_refine: int = 4,
                      seed: int = 0) -> UncertaintyResult:
    """The worst acceleration mismatch per channel over an uncertainty set, against the authority.

    Parameters
    ----------
    gains : GainSet, gain-file name/path or None
        Default the paper's gains. Its ``[plant]`` scales are what the factors multiply.
    uncertainty : str, mapping or VariationSpec
        The set, in the syntax of ``vrs campaign --vary`` (``mass=0.3,inertia=0.3,resistance=0.4``;
        ``mass=3:absolute`` kg). Offsets and link stiffness are accepted and do not enter.
    region : OperatingRegion, optional
        Default ``OperatingRegion(vr_max=gains.pursuit.v_max)``; velocities v in [vr_min -
        ec_v_max, vr_max + ec_v_max], omega in +-(omega_r_max + ec_w_max), and D = 1 + k_s1
        sgn(e_c) z with |z| <= z_max.
    rate_hz : float
        Control rate of the condition at the rate (:func:`discrete_condition`).
    scenario : Scenario, name or None
        Its overrides are applied to the gain set (as a campaign does) and its ground's
        stick-slip factor multiplies the resistance (:func:`ground_resistance_range`).
    compensated_resistance_range : (float, float), optional
        The resistance-factor interval an online estimate tracks (projection bounds); the
        residual then counts only the resistance outside it and the mass and inertia parts.
        Default: :func:`compensated_resistance` of the gain set (None today).
    n_samples, n_starts, n_refine, seed
        Uniform samples (the 2^8 vertices are always added); random ipopt starts and best
        sampled points refined, per channel and sign; sampling seed.

    Returns
    -------
    UncertaintyResult

    Raises
    ------
    ParamError, ValueError
        A bad spec (naming the variation), rate, sample count or compensated range.
    """
    from vrs_symbolic.scenarios import Scenario, load_scenario

    gs = resolve_gains(gains)
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if sc is not None and not isinstance(sc, Scenario):
        raise TypeError(f"scenario: expected a Scenario or a scenario name, got {type(scenario).__name__}")
    if sc is not None:
        gs = gs.with_overrides(sc.overrides)
    rate_hz = _positive_finite("rate_hz", rate_hz)
    n_samples = _positive_int("n_samples", n_samples)
    for name, value in (("n_starts", n_starts), ("n_refine", n_refine)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"{name}: expected an integer >= 0, got {value!r}")
    region = OperatingRegion(vr_max=gs.pursuit.v_max) if region is None else region
    spec: VariationSpec = parse_variations(uncertainty)
    ranges, ignored = uncertainty_factor_ranges(spec, gs, ground_resistance_range(sc))
    comp = compensated_resistance(gs) if compensated_resistance_range is None else compensated_resistance_range
    if comp is not None:
        try:
            comp = (float(comp[0]), float(comp[1]))
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"compensated_resistance_range: expected (r_min, r_max), got {comp!r}") from None
        if not (math.isfinite(comp[0]) and math.isfinite(comp[1]) and 0 <= comp[0] <= comp[1]):
            raise ValueError(f"compensated_resistance_range: expected 0 <= r_min <= r_max, finite, got {comp!r}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    scales = _plant_scales(gs)
    searches, counts = {}, dict(n_points=0, n_solves=0, n_converged=0)
    runs = [("raw", "controller", None), ("any_torque", "box", None)]
    if comp is not None:
        runs.insert(1, ("residual", "controller", comp))
    for label, torques, compensation in runs:
        lo, hi = _box(torques, gs, region, ranges)
        X = _structured_points(lo, hi, scales, compensation)
        if torques == "controller":
            X = np.hstack([X, _on_layer_edges(_vertices(lo, hi), gs, lo, hi)])  # the vertices, onto the edges
        comp_vec = np.array([0.0, 1.0, 1.0]) if compensation is None else np.array([1.0, *compensation])
        searches[label] = _worst(torques, gs, lo, hi, _point_blocks(X, lo, hi, rng, n_samples), comp_vec, rng,
                                 n_starts, n_refine)
        counts["n_points"] += searches[label]["n_points"]
        counts["n_solves"] += searches[label]["n_solves"]
        counts["n_converged"] += searches[label]["n_converged"]
    raw = searches["raw"]
    residual = searches.get("residual", raw)
    box = searches["any_torque"]
    T = 1.0 / rate_hz
    k_s1 = gs.module.k_s1
    D_min, D_max = 1.0 - k_s1 * region.z_max, 1.0 + k_s1 * region.z_max
    authority = channel_authority(gs)
    channels: dict[str, dict[str, Any]] = {}
    for ch in CHANNELS:
        gamma, eps = authority[ch]
        d_max = residual[ch]["max_abs"]
        cond = discrete_condition(gamma, eps, T, d_max, D_min, D_max)
        reasons = []
        if D_min <= 0:
            reasons.append(f"D = 1 + k_s1 sgn(e_c) z reaches {D_min:.3g} <= 0 (k_s1 z_max >= 1)")
        if d_max >= gamma:
            reasons.append(f"mismatch {d_max:.4g} >= gamma {gamma:g}")
        if not cond["rate_ok"]:
            reasons.append(f"at {rate_hz:g} Hz T D_max (gamma + mismatch) = {T * D_max * (gamma + d_max):.4g} > 2 eps "
                           f"= {2 * eps:g}")
        channels[ch] = dict(units=UNITS[ch], raw_mismatch=raw[ch]["max_abs"], raw_where=raw[ch]["where"],
                            raw_sampled=raw[ch]["sampled"], raw_adversarial=raw[ch]["adversarial"],
                            residual_mismatch=d_max, residual_where=residual[ch]["where"],
                            residual_sampled=residual[ch]["sampled"], residual_adversarial=residual[ch]["adversarial"],
                            any_torque_mismatch=box[ch]["max_abs"], any_torque_where=box[ch]["where"],
                            gamma=gamma, eps=eps, gamma_T_over_eps=cond["gamma_T_over_eps"],
                            reaching_ok=cond["reaching"], rate_ok=cond["rate_ok"],
                            monotone_in_layer=cond["monotone_in_layer"], rate_allows=cond["rate_allows"],
                            tolerated_mismatch=cond["tolerated"], margin=cond["tolerated"] - d_max,
                            covered=not reasons, reasons=reasons)
    search = dict(counts, n_random_samples=n_samples, n_starts=n_starts, n_refine=n_refine, seed=seed,
                  seconds=time.perf_counter() - t0)
    return UncertaintyResult(gains_source=gs.source, spec=spec.to_text(), factors=ranges, ignored=ignored,
                             region=region, rate_hz=rate_hz, compensation=comp,
                             scenario=None if sc is None else sc.name, D_range=(D_min, D_max), channels=channels,
                             search=search)
