"""What the gains can absorb: the worst acceleration mismatch over an uncertainty set, per channel.

``vrs verify --uncertainty mass=0.3,inertia=0.3,resistance=0.4`` (issue 20). The set is given in
the syntax of ``vrs campaign --vary`` and parsed by the same parser
(:func:`vrs_symbolic.variation_spec.parse_variations`), with the campaign's meaning of each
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

The mismatch and the factor ranges are :mod:`vrs_symbolic.verify.mismatch`, the search
:mod:`vrs_symbolic.verify.uncertainty_search`; their public names are re-exported here.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vrs_symbolic.variation_spec import VariationSpec, parse_variations
from vrs_symbolic.scenarios import Scenario, load_scenario
from vrs_symbolic.verify.inputs import OperatingRegion, _positive_finite, _positive_int, resolve_gains
from vrs_symbolic.verify.mismatch import (
    CHANNELS,
    FACTORS,
    UNITS,
    channel_authority,
    compensated_resistance,
    discrete_condition,
    ground_resistance_range,
    mismatch_function,
    uncertainty_factor_ranges,
)
from vrs_symbolic.verify.results import _jsonable
from vrs_symbolic.verify.uncertainty_search import (
    POINT_NAMES,
    _box,
    _on_layer_edges,
    _plant_scales,
    _point_blocks,
    _structured_points,
    _vertices,
    _worst,
)

__all__ = ["CHANNELS", "FACTORS", "POINT_NAMES", "UncertaintyResult", "channel_authority",
           "compensated_resistance", "discrete_condition", "ground_resistance_range", "mismatch_function",
           "uncertainty_check", "uncertainty_factor_ranges"]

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
