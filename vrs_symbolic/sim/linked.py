"""The coordinated-motion loop of N physically linked modules, stepped numerically.

One control period is :func:`vrs_symbolic.symbolic.loop.linked_formation_step_function`:
connector forces sensed at t_k, each module's reference with the admittance eqs (9)-(10) and
its controller, then one plant of all modules and links over the period. It is compiled once
per (formation size, link structure, :class:`~vrs_symbolic.symbolic.controllers.LawOptions`,
plant substeps) and called once per period. ``simulate_linked_trials`` steps T independent
runs of one formation (a campaign's trials) side by side: the compiled step mapped over the
trials (:func:`~vrs_symbolic.symbolic.loop.linked_trials_step_function`), one call per period.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from vrs_symbolic.sim.compiled import FastFunction, prepare_recipe
from vrs_symbolic.params import ModelParams
from vrs_symbolic.sim.estimation import column_estimators
from vrs_symbolic.sim.modules import (DivergenceWatch, LinkLog, LoopParameters, ModuleTrajectory, _ForeignController,
                                      check_latency, checked_array, measurement_error, plant_parameters,
                                      position_error)
from vrs_symbolic.symbolic.controllers import LawOptions
from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS, LINKED_PLANT_STATE, MEASUREMENT_NOISE, PLANT_STATE, ADMITTED_REFERENCE_STATE
from vrs_symbolic.symbolic.follower import stretch_function
from vrs_symbolic.symbolic.loop import LOG_FIELDS, linked_formation_step_function, linked_trials_step_function

__all__ = ["LinkedModules", "Breakaway", "compiled_linked_step", "compiled_linked_trials_step", "simulate_linked_modules",
           "simulate_linked_trials"]


class LinkedModules:
    """The links of a formation as the linked loop takes them: structure, parameters, labels.

    Parameters
    ----------
    pairs : sequence of (int, int)
        Module indices (a, b) of each link.
    parameters : (9, L) array
        ``LINK_PARAMETERS`` columns (``Formation.link_parameters()``).
    labels : sequence of str
        A name per link (``"a-b"``).
    """

    def __init__(self, pairs, parameters, labels):
        self.pairs = tuple((int(a), int(b)) for a, b in pairs)
        self.parameters = np.asarray(parameters, float).reshape(LINK_PARAMETERS.size, -1)
        self.labels = tuple(str(x) for x in labels)
        if not (len(self.pairs) == self.parameters.shape[1] == len(self.labels)) or not self.pairs:
            raise ValueError(f"links: expected one pair, parameter column and label per link (at least one), got "
                             f"{len(self.pairs)}, {self.parameters.shape[1]}, {len(self.labels)}")

    @property
    def zero_parameters(self) -> tuple[tuple[int, str], ...]:
        """(link, name) of the parameters that are exactly zero: structure the plant folds in
        (:func:`~vrs_symbolic.symbolic.links.check_zero_parameters`)."""
        names = LINK_PARAMETERS.entries
        return tuple((j, names[r]) for j in range(self.parameters.shape[1]) for r in range(len(names))
                     if self.parameters[r, j] == 0.0)

    @classmethod
    def of_formation(cls, formation) -> "LinkedModules":
        """The links of a :class:`~vrs_symbolic.formation.Formation` (which must have some)."""
        return cls(formation.link_pairs(), formation.link_parameters(), [k.label for k in formation.links])


@functools.lru_cache(maxsize=None)
def compiled_linked_step(n_modules: int, pairs, options: LawOptions, substeps: int, backend: str = "compiled",
                         zero_parameters=(), moving_slots: bool = False) -> ca.Function:
    """The linked formation step on ``backend`` (compiled once per structure and options; ``moving_slots``:
    the step of moving slots, ``slots[6xN]``)."""
    return prepare_recipe(*linked_step_recipe(n_modules, pairs, options, substeps, zero_parameters, moving_slots),
                          backend)


def linked_step_recipe(n_modules: int, pairs, options: LawOptions, substeps: int, zero_parameters=(),
                       moving_slots: bool = False):
    """``(recipe, build)`` of the linked formation step (:func:`vrs_symbolic.sim.compiled.prepare_recipe`)."""
    recipe = (f"linked_formation_step_function({n_modules!r}, {tuple(pairs)!r}, {options!r}, {substeps!r}, "
              f"zero_parameters={tuple(zero_parameters)!r}, moving_slots={moving_slots!r})")
    return recipe, lambda: linked_formation_step_function(n_modules, pairs, options, substeps,
                                                          zero_parameters=zero_parameters, moving_slots=moving_slots)


@functools.lru_cache(maxsize=32)
def compiled_linked_trials_step(n_modules: int, pairs, options: LawOptions, substeps: int, n_trials: int,
                                backend: str = "compiled", zero_parameters=(), moving_slots: bool = False) -> ca.Function:
    """The compiled linked step mapped over ``n_trials`` trials (the same machine code per trial)."""
    return linked_trials_step_function(
        compiled_linked_step(n_modules, pairs, options, substeps, backend, zero_parameters, moving_slots), n_trials)


#: Control periods per call of the linked step in :func:`simulate_linked_trials` (``stretch_periods``).
LINKED_STRETCH = 64
_PER_PERIOD = ("q_F", "V_F", "force_noise", "noise", "slots", "plant")  # the stretch's inputs that change per period


@functools.lru_cache(maxsize=8)
def _linked_stretch(step: ca.Function, n_periods: int) -> ca.Function:
    """The linked (trials) step accumulated over ``n_periods`` periods on (X, C, R), evaluated on the VM around the
    compiled step (no build of its own)."""
    return stretch_function(step, n_periods, 3, _PER_PERIOD, f"linked_stretch{n_periods}")


class Breakaway:
    """The links that break: a link with a force limit (``f_max`` of LINK_PARAMETERS, the formation's
    ``force_limit_n``; infinite: none) breaks at the first control instant t_k at which its force
    magnitude exceeds the limit, and carries no force from then on, for the rest of the run.

    The step Function is given :attr:`columns`: the link parameters with the limits lifted (the
    force is not clipped: the breakaway replaces the clip of
    :func:`~vrs_symbolic.symbolic.links.connector_force`) and, for a broken link, stiffness,
    damping and torsion stiffness zero, so that its force and moment are zero (an intact mask
    held in the parameters the numeric loop passes each period). Without any limit the columns
    are the formation's, untouched: the run is the one without breakaway, bit for bit.

    Parameters
    ----------
    link_columns : (9, L) array
        LINK_PARAMETERS columns of every link (of every trial, side by side).
    """

    _CUT = tuple(LINK_PARAMETERS.index(name) for name in ("k", "c", "k_rot"))

    def __init__(self, link_columns):
        link_columns = np.asarray(link_columns, float)
        self.limit = link_columns[LINK_PARAMETERS.index("f_max")].copy()
        self.limited = np.isfinite(self.limit)
        self.columns = link_columns.copy()
        self.break_step = np.full(link_columns.shape[1], -1, int) if self.limited.any() else None
        if self.limited.any():
            self.columns[LINK_PARAMETERS.index("f_max")] = np.inf

    def exceeded(self, k: int, force) -> np.ndarray | None:
        """The intact links whose force (2, L) at t_k exceeds their limit, now broken at step k
        (their columns cut); None when none breaks."""
        if self.break_step is None:
            return None
        size = np.hypot(force[0], force[1])
        new = self.limited & (self.break_step < 0) & (size > self.limit)
        if not new.any():
            return None
        self.break_step[new] = k
        for row in self._CUT:
            self.columns[row, new] = 0.0
        return np.flatnonzero(new)


def simulate_linked_modules(vrs_pose, vrs_velocity, slots, X0, parameters: LoopParameters, links: LinkedModules, *,
                            dt: float, substeps: int, options: LawOptions = LawOptions(), noise=None,
                            force_noise=None, admittance_on: bool = True, resistance_scale=None, th_r0=None,
                            latency_periods: int = 0, divergence_bound_m: float = 50.0, backend: str = "compiled",
                            module_step=None, plant=None, estimator=None) -> ModuleTrajectory:
    """Simulate N linked modules tracking the VRS motion given at the control instants.

    Parameters are those of ``simulate_modules`` (``noise`` and
    ``latency_periods``: what the controllers read of X; ``plant``: (N, 13) per-module plant
    vectors instead of ``parameters.plant``; ``estimator``: the filters' EstimatorParams or None), plus
    ``links`` (``LinkedModules``), ``force_noise`` ((K, N, 2) or None: added to the world
    components of each module's sensed connector force, N) and ``admittance_on`` (the switch
    of eqs (9)-(10)). ``module_step`` (a casadi Function or a callable with the controller
    step's signature, e.g. the generated C) replaces every module's controller in the same
    formation step (then evaluated on the casadi VM). Returns a ``ModuleTrajectory`` whose
    ``links`` holds the connector forces at the control instants.

    This is ``simulate_linked_trials`` with one trial.
    """
    def one(value):  # a trials axis of length 1 (axis 1 of the per-step arrays)
        return None if value is None else np.asarray(value, float)[:, None]

    X0 = np.asarray(X0, float)
    N = np.shape(slots)[-1] if np.ndim(slots) in (2, 3) else 0
    if X0.shape != (N, PLANT_STATE.size):
        raise ValueError(f"X0: expected shape ({N}, {PLANT_STATE.size}) for {N} modules, got {X0.shape}")
    return simulate_linked_trials(
        vrs_pose, vrs_velocity, slots, X0[None], parameters, [links], dt=dt, substeps=substeps, options=options,
        noise=one(noise), force_noise=one(force_noise), admittance_on=admittance_on,
        resistance_scale=one(resistance_scale),
        th_r0=None if th_r0 is None else np.asarray(th_r0, float)[None], latency_periods=latency_periods,
        divergence_bound_m=divergence_bound_m, backend=backend, module_step=module_step,
        plant=None if plant is None else np.asarray(plant, float)[None], estimator=estimator)[0]


def simulate_linked_trials(vrs_pose, vrs_velocity, slots, X0, parameters: LoopParameters, links, *, dt: float,
                           substeps: int, options: LawOptions = LawOptions(), noise=None, force_noise=None,
                           admittance_on: bool = True, resistance_scale=None, th_r0=None, latency_periods: int = 0,
                           divergence_bound_m: float = 50.0, backend: str = "compiled", module_step=None,
                           plant=None, estimator=None, stretch_periods: int = LINKED_STRETCH) -> list[ModuleTrajectory]:
    """Simulate T independent runs of N linked modules on one VRS motion, side by side.

    The runs (a campaign's trials) share the VRS motion, the gains, the nominal model, the
    admittance and the link structure; each has its own start, plant, link parameters and
    draws. One call of the linked formation step mapped over the trials steps them all
    (:func:`compiled_linked_trials_step`); each trial's columns are computed by the same
    compiled step as a single run, so trial t's trajectory is exactly what
    :func:`simulate_linked_modules` gives for it alone. A trial that diverges is logged up to
    its own divergence step while the others run on.

    Parameters
    ----------
    vrs_pose, vrs_velocity : (K, 3), (K, 2)
        The VRS pose at t_k and its (v_F, omega_F) over step k, shared by the trials.
    slots : (2, N) or (K, 6, N)
        The slots (l_i, th_iF); or moving slots, per control period the rows of
        ``frames.MOVING_SLOT_ROWS`` (l_i, th_iF and their time derivatives, a slot schedule's
        :meth:`~vrs_symbolic.schedule.SlotSchedule.slots_at`), run by the moving-slot step.
    X0 : (T, N, 5)
        Each trial's module start (PLANT_STATE).
    parameters : LoopParameters
        Gains, nominal model, admittance (shared) and the default plant.
    links : sequence of T LinkedModules, or one
        Each trial's links: the same pairs, their own parameters (one LinkedModules: every trial's).
    dt, substeps, options, admittance_on, latency_periods, divergence_bound_m, backend, module_step, estimator
        As for :func:`simulate_linked_modules`.
    noise : (K, T, N, 5) or None
        Errors of what each trial's controllers read of X.
    force_noise : (K, T, N, 2) or None
        Added to the sensed connector forces, N.
    resistance_scale : (K, T, N) or None
        Ground resistance factors per control period.
    th_r0 : (T, N) or None
        Initial held reference headings (default: the VRS heading).
    plant : (T, N, 13) or None
        Per-trial, per-module plant vectors (``ModelParams.layout()`` order); default
        ``parameters.plant`` everywhere.
    stretch_periods : int, default LINKED_STRETCH
        Periods per call: the step accumulated over that many periods (``mapaccum`` around the
        same compiled step, so the numbers are those of one call per period), the divergence
        checks run after each call for each of its periods in order (a run that ends inside a
        stretch ends at that period, its later periods discarded). 1, and runs with filters
        (``estimator``), a latency, links with a force limit, or fewer periods than one stretch,
        step period by period; so does the tail of a run shorter than a whole stretch.

    Returns
    -------
    list of ModuleTrajectory
        One per trial, with its :class:`LinkLog`.
    """
    if not isinstance(options, LawOptions):
        raise TypeError(f"options: expected a LawOptions, got {type(options).__name__}")
    if not isinstance(parameters, LoopParameters):
        raise TypeError(f"parameters: expected a LoopParameters, got {type(parameters).__name__}")
    if isinstance(stretch_periods, bool) or not isinstance(stretch_periods, (int, np.integer)) or stretch_periods < 1:
        raise ValueError(f"stretch_periods: expected an integer >= 1, got {stretch_periods!r}")
    if not isinstance(admittance_on, (bool, np.bool_)):
        raise TypeError(f"admittance_on: expected a bool, got {admittance_on!r}")
    vrs_pose, vrs_velocity = np.asarray(vrs_pose, float), np.asarray(vrs_velocity, float)
    slots = np.asarray(slots, float)
    moving = slots.ndim == 3
    if not ((slots.ndim == 2 and slots.shape[0] == 2) or (moving and slots.shape[1] == 6 and len(slots) == len(vrs_pose))):
        raise ValueError(f"slots: expected shape (2, N) or ({len(vrs_pose)}, 6, N) (moving slots per period), got {slots.shape}")
    if not np.all(np.isfinite(slots)):
        raise ValueError("slots: expected finite values")
    K, N = len(vrs_pose), slots.shape[-1]
    X0 = np.asarray(X0, float)
    if X0.ndim != 3 or X0.shape[1:] != (N, PLANT_STATE.size) or len(X0) < 1:
        raise ValueError(f"X0: expected shape (T, {N}, {PLANT_STATE.size}) for {N} modules, got {X0.shape}")
    T = len(X0)
    links = [links] * T if isinstance(links, LinkedModules) else list(links)
    if len(links) != T or not all(isinstance(lk, LinkedModules) for lk in links):
        raise TypeError(f"links: expected a LinkedModules or one per trial ({T}), got {len(links)} of "
                        f"{sorted({type(lk).__name__ for lk in links})}")
    pairs, zeros = links[0].pairs, links[0].zero_parameters
    if any(lk.pairs != pairs or lk.zero_parameters != zeros for lk in links):
        raise ValueError("links: the trials of one batch must share the link structure (the pairs and the "
                         "parameters that are zero)")
    L = len(pairs)
    if max(max(p) for p in pairs) >= N:
        raise ValueError(f"links: a link names module index {max(max(p) for p in pairs)}, the formation has {N}")
    noise = checked_array("noise", noise, (K, T, N, MEASUREMENT_NOISE.size))
    force_noise = checked_array("force_noise", force_noise, (K, T, N, 2))
    latency_periods = check_latency(latency_periods)
    TN = T * N  # columns: trial-major, trial t's modules are t N .. t N + N - 1
    if plant is None:
        plant_cols = np.tile(parameters.plant.to_vector()[None, :], (TN, 1))
    else:
        plant_cols = checked_array("plant", plant, (T, N, ModelParams.size())).reshape(TN, -1)
    plant_steps = None
    if resistance_scale is not None:
        scale = checked_array("resistance_scale", resistance_scale, (K, T, N)).reshape(K, TN)
        plant_steps = plant_parameters(plant_cols, scale, K, TN)
    state_layout = options.controller.state
    X = np.vstack([X0.reshape(TN, -1).T, np.zeros((1, TN))])  # (6, TN): LINKED_PLANT_STATE, no lateral slip at the start
    C, R = state_layout.zeros(TN), ADMITTED_REFERENCE_STATE.zeros(TN)
    th0 = np.full((T, N), vrs_pose[0, 2]) if th_r0 is None else checked_array("th_r0", th_r0, (T, N))
    R[ADMITTED_REFERENCE_STATE.index("th_r_prev")] = th0.ravel()
    X_log = np.full((K, TN, PLANT_STATE.size), np.nan)
    C_log = np.full((K, TN, state_layout.size), np.nan)
    read_log = np.full((K, TN, MEASUREMENT_NOISE.size), np.nan)
    logs = {k: np.full((K, TN, d), np.nan) for k, d in LOG_FIELDS.items()}
    sensed, lateral = np.full((K, TN, 2), np.nan), np.full((K, TN), np.nan)
    plant_rows = LINKED_PLANT_STATE.slice("plant")
    link_force, link_sep = np.full((K, T * L, 2), np.nan), np.full((K, T * L, 2), np.nan)

    if module_step is None:
        f = FastFunction(compiled_linked_trials_step(N, pairs, options, int(substeps), T, backend, zeros, moving))
    else:
        # a Python callable goes in as a Callback, which casadi holds by a raw pointer: `foreign` keeps it alive
        foreign = module_step if isinstance(module_step, ca.Function) else _ForeignController(module_step, options)
        f = FastFunction(linked_trials_step_function(
            linked_formation_step_function(N, pairs, options, int(substeps), controller=foreign,
                                           zero_parameters=zeros, moving_slots=moving), T))
    link_columns = np.hstack([lk.parameters for lk in links])  # (9, T L)
    breakaway = Breakaway(link_columns)
    fixed = {"slots": np.tile(slots[0] if moving else slots, (1, T)), "gains": parameters.controller_vector(options),
             "model": parameters.model.to_vector(), "plant": plant_cols.T,
             "admittance": parameters.admittance.to_vector(), "admittance_on": float(bool(admittance_on)),
             "links": breakaway.columns, "dt": dt}
    for name, value in fixed.items():
        f.set(name, value)
    noise, force_noise = noise.reshape(K, TN, -1), force_noise.reshape(K, TN, 2)
    n_log = len(LOG_FIELDS)
    estimators = column_estimators(estimator, TN, dt=dt, backend=backend)
    watch = DivergenceWatch([np.arange(t * N, (t + 1) * N) for t in range(T)], K, TN, divergence_bound_m)
    k_end = K
    S = int(stretch_periods)
    if S > 1 and (estimators is not None or latency_periods > 0 or breakaway.break_step is not None or K < S):
        S = 1  # filters, delayed readings and breaking links are stepped period by period (see stretch_periods)
    sf = FastFunction(_linked_stretch(f.function, S)) if S > 1 else None
    if sf is not None:
        for name, value in fixed.items():
            if name not in _PER_PERIOD:
                sf.set(name, value)
        slot_cols = None if moving else np.tile(fixed["slots"], (1, S))
        plant_cols_S = None if plant_steps is not None else np.tile(fixed["plant"], (1, S))
        names_out = [sf.function.name_out(j) for j in range(sf.function.n_out())]
    k = 0
    while k < K:
        if sf is not None and K - k >= S:
            # S periods in one call: the same compiled step on the same inputs (the numbers of period by period)
            sl = slice(k, k + S)
            blocks = lambda a: np.transpose(a, (2, 0, 1)).reshape(a.shape[2], -1)  # noqa: E731 (S, cols, r) -> (r, S cols)
            sf.set("slots", np.concatenate([np.tile(slots[j], (1, T)) for j in range(k, k + S)], axis=1) if moving
                   else slot_cols)
            sf.set("plant", plant_cols_S if plant_steps is None else blocks(plant_steps[sl]))
            out = sf(X, C, R, vrs_pose[sl].T, vrs_velocity[sl].T, blocks(force_noise[sl]), blocks(noise[sl]))
            # output j is (rows, S cols), period-major blocks: as (rows, S, cols)
            res = {name: out[j].reshape((sf.function.size1_out(j), -1, S), order="F").transpose(0, 2, 1)
                   for j, name in enumerate(names_out)}
            Xs = np.concatenate([X[:, None, :], res["X_next"][:, :-1]], axis=1)  # (6, S, TN): the state at each t_k
            Cs = np.concatenate([C[:, None, :], res["C_next"][:, :-1]], axis=1)
            X_log[sl], C_log[sl] = Xs[plant_rows].transpose(1, 2, 0), Cs.transpose(1, 2, 0)
            lateral[sl] = Xs[LINKED_PLANT_STATE.index("v_lat")]
            read_log[sl] = noise[sl]
            for name in LOG_FIELDS:
                logs[name][sl] = res[name].transpose(1, 2, 0)
            sensed[sl] = res["force"].transpose(1, 2, 0)
            link_force[sl] = res["link_force"].transpose(1, 2, 0)
            link_sep[sl] = res["link_separation"].transpose(1, 2, 0)
            pos_err = position_error(X_log[sl], logs["q_r"][sl])
            finite = np.isfinite(res["X_next"]).all(axis=0) & np.isfinite(res["C_next"]).all(axis=0)  # (S, TN)
            ended = watch.stretch(k, finite, pos_err, res["X_next"][plant_rows])
            last = S - 1 if ended is None else ended
            X, C, R = (res[n][:, last].copy() for n in ("X_next", "C_next", "R_next"))
            if ended is not None:
                k_end = k + ended + 1
                break
            k += S
            continue
        X_log[k], C_log[k], lateral[k] = X[plant_rows].T, C.T, X[LINKED_PLANT_STATE.index("v_lat")]
        if plant_steps is not None:
            f.set("plant", plant_steps[k].T)
        if moving:
            f.set("slots", np.tile(slots[k], (1, T)))
        error = measurement_error(noise[k], X_log, k, X[plant_rows], latency_periods)
        if estimators is not None:
            error = estimators.reading_error(error, X[plant_rows])
        read_log[k] = error
        out = f(X, C, R, vrs_pose[k], vrs_velocity[k], force_noise[k].T, error.T)
        breaking = breakaway.exceeded(k, out[4 + n_log].reshape((-1, T * L), order="F"))
        if breaking is not None:
            # the links that exceed their limit at t_k break then: period k again without them (the
            # same inputs, the other links and trials get the same numbers), logging the breaking force
            f.set("links", breakaway.columns)
            breaking_force = out[4 + n_log].reshape((-1, T * L), order="F")[:, breaking].T.copy()
            out = f(X, C, R, vrs_pose[k], vrs_velocity[k], force_noise[k].T, error.T)
        X_next = out[0].reshape((-1, TN), order="F").copy()
        C = out[1].reshape((-1, TN), order="F").copy()
        R = out[2].reshape((-1, TN), order="F").copy()
        for name, val in zip(LOG_FIELDS, out[3:3 + n_log]):
            logs[name][k] = val.reshape((-1, TN), order="F").T
        sensed[k] = out[3 + n_log].reshape((-1, TN), order="F").T
        link_force[k] = out[4 + n_log].reshape((-1, T * L), order="F").T
        if breaking is not None:
            link_force[k, breaking] = breaking_force
        link_sep[k] = out[5 + n_log].reshape((-1, T * L), order="F").T
        pos_err = position_error(X[plant_rows].T, logs["q_r"][k])
        X = X_next
        finite = np.isfinite(X_next).all(axis=0) & np.isfinite(C).all(axis=0)
        if watch.step(k, finite, pos_err, X_next[plant_rows]):
            k_end = k + 1
            break
        k += 1
    watch.finish(X[plant_rows])
    rest = np.concatenate([lk.parameters[LINK_PARAMETERS.index("L0")] for lk in links])
    labels = tuple(label for lk in links for label in lk.labels)
    run = ModuleTrajectory(X_log[:k_end], {name: v[:k_end] for name, v in logs.items()}, bool(watch.diverged.all()),
                           k_end, C_log[:k_end], X[plant_rows].T.copy(),
                           LinkLog(labels, link_force[:k_end], link_sep[:k_end], sensed[:k_end], rest, lateral[:k_end],
                                   breakaway.break_step),
                           watch.diverged, watch.k_end, watch.X_end, reading_error=read_log[:k_end])
    return [run.group(t, np.arange(t * N, (t + 1) * N), np.arange(t * L, (t + 1) * L)) for t in range(T)]
