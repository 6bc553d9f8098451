"""What a campaign varies, and the draws of trial k from (seed, k) alone.

A variation is a named spread (``mass=0.3``: the plant mass uniform in +-30 % of the
scenario's plant). Every trial owns a :class:`numpy.random.SeedSequence`, the k-th child that
``SeedSequence(seed).spawn`` would give (built directly, so trial k costs the same whatever
k), and that child spawns one stream per name of :data:`STREAMS`, always in that order: a
variation draws from its own stream only, so adding or removing a variation leaves the draws
of the others unchanged, and trial k never depends on how many trials the campaign has or on
which worker runs it.

The draws are applied to the scenario and the gain set, so a trial *is* a
(:class:`~vrs_symbolic.scenarios.Scenario`, :class:`~vrs_symbolic.params.GainSet`) pair that
:func:`vrs_symbolic.sim.simulate` runs on its own (the exact replay of ``vrs simulate
--campaign DIR --trial K``):

- ``mass``, ``inertia``: multiply the plant's mass and yaw inertia (``PlantParams.mass_scale``,
  ``inertia_scale``); relative (default) or absolute (kg, kg m^2).
- ``resistance``: multiplies the plant's resistance force and moment at equal velocity
  (``PlantParams.friction_scale``, the meaning of :meth:`ModelParams.scaled`); relative only.
- ``offset_m``, ``offset_rad``: each module's start pose moved by dx, dy uniform in +-spread (m)
  and its heading by dth uniform in +-spread (rad); absolute only. With physical links the
  perturbed poses are then moved to the nearest poses at which every connector is at its rest
  length (:func:`rest_length_poses`), so a linked trial does not start with its links
  stretched; the flag ``stretched_starts`` in the spec (``--vary ...,stretched_starts``) keeps
  the perturbed poses as drawn. Unlinked formations start as drawn either way.
- ``link_stiffness``: (relative) multiplies the stiffness of the formation's physical links. It applies
  only to a formation that has links (:func:`formation_links` finds them); without links it is
  drawn and recorded but changes nothing. The hook that applies it to a linked formation is
  :func:`apply_link_stiffness`.

Every draw is uniform on [-spread, +spread] about the scenario's value; the noise seed of
the scenario is replaced by one drawn per trial.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from vrs_symbolic.params import GainSet, ParamError
# the --vary syntax (below the campaign and the verifier, which both read it), re-exported
from vrs_symbolic.variation_spec import (ABSOLUTE, RELATIVE, STRETCHED_STARTS, VARIATIONS, Variation,  # noqa: F401
                                         VariationSpec, parse_variations)

__all__ = ["STREAMS", "VARIATIONS", "Variation", "VariationSpec", "parse_variations", "trial_seed_sequence",
           "trial_streams", "TrialDraw", "draw_trial", "apply_draw", "formation_links", "apply_link_stiffness",
           "STRETCHED_STARTS", "rest_length_poses", "link_consistent_draw"]

#: the random streams of a trial, in spawn order (append only: a new name must go last)
STREAMS = ("noise", "mass", "inertia", "resistance", "offset_m", "offset_rad", "link_stiffness", "sensors")


def trial_seed_sequence(seed: int, trial: int) -> np.random.SeedSequence:
    """Trial ``trial``'s SeedSequence: the child ``SeedSequence(seed).spawn(trial + 1)[trial]``."""
    for name, value in (("seed", seed), ("trial", trial)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ParamError(f"{name}: expected an integer >= 0, got {value!r}")
    return np.random.SeedSequence(int(seed), spawn_key=(int(trial),))


def trial_streams(seed: int, trial: int) -> dict[str, np.random.Generator]:
    """One generator per name of :data:`STREAMS` for trial ``trial`` (children of its SeedSequence)."""
    children = trial_seed_sequence(seed, trial).spawn(len(STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(STREAMS, children)}


def formation_links(formation, scenario=None) -> tuple:
    """The physical links ``formation`` is simulated with (empty for free modules, or when
    ``scenario`` switches its links off: ``links_enabled``).

    Read generically (an attribute ``links``), so that any formation with ``[[link]]`` tables
    is recognised.
    """
    if scenario is not None and not getattr(scenario, "links_enabled", True):
        return ()
    return tuple(getattr(formation, "links", None) or ())


def apply_link_stiffness(scenario, gains: GainSet, formation, factor: float):
    """The ``link_stiffness`` variation: ``(scenario, gains)`` with the stiffness of every link
    of the formation multiplied by ``factor`` (the scenario's ``[links] stiffness_scale``).

    A run without links is returned unchanged (the draw is then recorded and has no effect).
    """
    if not formation_links(formation, scenario):
        return scenario, gains
    return scenario.replace(link_stiffness_scale=scenario.link_stiffness_scale * float(factor)), gains


@dataclass(frozen=True)
class TrialDraw:
    """The draws of one trial: what ``trials.csv`` records, and what is applied to the run."""

    trial: int
    noise_seed: int
    scales: Mapping[str, float]  # mass / inertia / resistance / link_stiffness factors drawn (1: not varied)
    offsets: np.ndarray | None  # (N, 3) start pose offsets (dx, dy, dth), or None

    def columns(self, module_names) -> dict[str, float]:
        """The ``trials.csv`` columns of the draws, in a fixed order."""
        out: dict[str, float] = {"noise_seed": self.noise_seed}
        for name, value in self.scales.items():
            out[f"{name}_scale"] = value
        if self.offsets is not None:
            out["offset_m_max"] = float(np.max(np.hypot(self.offsets[:, 0], self.offsets[:, 1])))
            out["offset_rad_max"] = float(np.max(np.abs(self.offsets[:, 2])))
            for i, module in enumerate(module_names):
                for j, comp in enumerate(("dx_m", "dy_m", "dth_rad")):
                    out[f"{module}_{comp}"] = float(self.offsets[i, j])
        return out


def _uniform(rng: np.random.Generator, spread: float, size=None):
    return rng.uniform(-spread, spread, size=size)


def draw_trial(spec: VariationSpec, seed: int, trial: int, n_modules: int, gains: GainSet) -> TrialDraw:
    """Trial ``trial``'s draws: from (seed, trial) and the spec alone.

    Relative spreads draw a factor 1 + U(-s, s); absolute ones for mass and inertia a change
    U(-s, s) of the plant's value (kg, kg m^2), reported as the factor it amounts to.
    """
    streams = trial_streams(seed, trial)
    noise_seed = int(streams["noise"].integers(0, 2**31 - 1))
    plant = gains.plant_model
    scales: dict[str, float] = {}
    for name, base in (("mass", plant.m), ("inertia", plant.I), ("resistance", 1.0), ("link_stiffness", 1.0)):
        v = spec.get(name)
        if v is None:
            continue
        delta = float(_uniform(streams[name], v.spread))
        if v.kind == RELATIVE:
            scales[name] = 1.0 + delta
        else:
            if base + delta <= 0:
                raise ParamError(f"vary: absolute {name} spread {v.spread!r} makes the plant value <= 0 ({base!r})")
            scales[name] = (base + delta) / base
    offsets = None
    dm, dr = spec.get("offset_m"), spec.get("offset_rad")
    if dm is not None or dr is not None:
        offsets = np.zeros((n_modules, 3))
        if dm is not None:
            offsets[:, :2] = _uniform(streams["offset_m"], dm.spread, (n_modules, 2))
        if dr is not None:
            offsets[:, 2] = _uniform(streams["offset_rad"], dr.spread, n_modules)
    return TrialDraw(int(trial), noise_seed, scales, offsets)


def apply_draw(draw: TrialDraw, scenario, gains: GainSet, formation, base_poses: np.ndarray):
    """``(scenario, gains)`` of the trial: the plant scaled, the start poses moved, its noise seed.

    ``base_poses`` (N, 3) are the scenario's module start poses (listed, or in the slots).
    """
    plant = gains.plant
    changes = {}
    for name, field in (("mass", "mass_scale"), ("inertia", "inertia_scale"), ("resistance", "friction_scale")):
        if name in draw.scales:
            changes[field] = getattr(plant, field) * draw.scales[name]
    trial_gains = dataclasses.replace(gains, plant=plant.replace(**changes)) if changes else gains
    poses = np.asarray(base_poses, float)
    if draw.offsets is not None:
        poses = poses + draw.offsets
    trial_scenario = scenario.replace(module_initial_poses=tuple(tuple(float(c) for c in p) for p in poses),
                                      seed=draw.noise_seed)
    if "link_stiffness" in draw.scales:
        trial_scenario, trial_gains = apply_link_stiffness(trial_scenario, trial_gains, formation,
                                                           draw.scales["link_stiffness"])
    return trial_scenario, trial_gains


#: connector length error allowed of a rest-length start, m (the solve reaches ~1e-12)
REST_LENGTH_TOL_M = 1e-9


@functools.lru_cache(maxsize=8)
def _rest_length_solver(n_modules: int, pairs: tuple, pins: tuple):
    """The NLP of :func:`rest_length_poses` for one link structure (``pins``: per link, L0 = 0),
    and the connector-length constraint Function."""
    import casadi as ca

    from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS
    from vrs_symbolic.symbolic.links import attachment_point

    x, x0 = ca.SX.sym("x", 3 * n_modules), ca.SX.sym("x0", 3 * n_modules)
    links = ca.SX.sym("links", LINK_PARAMETERS.size, len(pairs))
    poses = ca.reshape(x, 3, n_modules)
    g = []
    for j, (a, b) in enumerate(pairs):
        lp = LINK_PARAMETERS.unpack(links[:, j])
        d = attachment_point(poses[:, b], lp.attach_b) - attachment_point(poses[:, a], lp.attach_a)
        # |d|^2 = L0^2 (smooth); a pin (L0 = 0) as d = 0, whose gradient does not vanish at the solution
        g.append(d if pins[j] else ca.sumsqr(d) - lp.L0 ** 2)
    p = ca.vertcat(x0, ca.vec(links))
    nlp = {"x": x, "p": p, "f": ca.sumsqr(x - x0), "g": ca.vertcat(*g)}
    options = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-14,
               "ipopt.constr_viol_tol": 1e-14, "ipopt.max_iter": 200}
    return ca.nlpsol("rest_length_starts", "ipopt", nlp, options)


def rest_length_poses(poses, formation) -> np.ndarray:
    """The module poses nearest ``poses`` at which every connector of ``formation`` is at rest length.

    Solves min sum_i |q_i - q_i0|^2 (q = (x, y, th) in m and rad) subject to |P_b - P_a| = L0 for
    every link, P = p + R(th) r the attachment points of :func:`vrs_symbolic.symbolic.links.attachment_point`
    (the plant's own geometry), with ipopt.

    Parameters
    ----------
    poses : (N, 3) array
        The perturbed start poses.
    formation : Formation
        The formation, with at least one link.

    Returns
    -------
    (N, 3) array
        The poses; every connector length within :data:`REST_LENGTH_TOL_M` of its rest length.

    Raises
    ------
    ParamError
        When no such poses are found (a link structure that cannot be at rest everywhere).
    """
    from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS

    poses = np.asarray(poses, float)
    N = formation.n_modules
    if poses.shape != (N, 3) or not np.all(np.isfinite(poses)):
        raise ParamError(f"poses: expected finite values of shape ({N}, 3), got shape {poses.shape}")
    params = formation.link_parameters().copy()
    params[LINK_PARAMETERS.index("f_max")] = 0.0  # not read by the geometry; ipopt takes finite parameters only
    L0 = params[LINK_PARAMETERS.index("L0")]
    pins = tuple(bool(v == 0.0) for v in L0)
    solver = _rest_length_solver(N, tuple(formation.link_pairs()), pins)
    sol = solver(x0=poses.ravel(), p=np.concatenate([poses.ravel(), params.ravel(order="F")]), lbg=0, ubg=0)
    out = np.asarray(sol["x"], float).reshape(N, 3)
    lengths = _connector_lengths(out, formation)
    worst = float(np.max(np.abs(lengths - L0)))
    if not solver.stats().get("success", False) or not worst <= REST_LENGTH_TOL_M:
        raise ParamError(f"poses: no start poses with every connector of formation {formation.name!r} at rest "
                         f"length near the drawn ones (largest length error {worst:.3g} m, ipopt: "
                         f"{solver.stats().get('return_status')}); use the {STRETCHED_STARTS} flag to start as drawn")
    return out


def _connector_lengths(poses, formation) -> np.ndarray:
    """(L,) |P_b - P_a| of each connector with the modules at ``poses`` (N, 3), m."""
    out = []
    for (a, b), link in zip(formation.link_pairs(), formation.links):
        ends = []
        for i, r in ((a, link.attach_a), (b, link.attach_b)):
            c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
            ends.append(poses[i, :2] + np.array([c * r[0] - s * r[1], s * r[0] + c * r[1]]))
        out.append(float(np.hypot(*(ends[1] - ends[0]))))
    return np.array(out)


def link_consistent_draw(draw: TrialDraw, spec: VariationSpec, scenario, formation, base_poses) -> TrialDraw:
    """``draw`` with its start offsets replaced by those of :func:`rest_length_poses` (the perturbed
    poses moved so that every connector starts at rest length), when the trial runs linked
    (:func:`formation_links`), has offsets and ``spec`` does not ask for stretched starts;
    otherwise ``draw`` itself (unlinked trials start exactly as drawn)."""
    if draw.offsets is None or spec.stretched_starts or not formation_links(formation, scenario):
        return draw
    base = np.asarray(base_poses, float)
    return dataclasses.replace(draw, offsets=rest_length_poses(base + draw.offsets, formation) - base)
