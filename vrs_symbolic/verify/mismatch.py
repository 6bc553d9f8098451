"""The acceleration mismatch of the uncertainty check: plant minus nominal acceleration of eq (16), the
factor ranges of an uncertainty set, the channels' authority and the condition at the control rate
(:mod:`vrs_symbolic.verify.uncertainty` has the why).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import casadi as ca

from vrs_symbolic.variation_spec import RELATIVE, parse_variations
from vrs_symbolic.params import GainSet, ModelParams, ParamError
from vrs_symbolic.symbolic._util import unpack
from vrs_symbolic.symbolic.module import velocity_dynamics

__all__ = ["ACCELERATION_VARIATIONS", "CHANNELS", "FACTORS", "UNITS", "channel_authority", "compensated_resistance",
           "discrete_condition", "ground_resistance_range", "mismatch_function", "uncertainty_factor_ranges"]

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
