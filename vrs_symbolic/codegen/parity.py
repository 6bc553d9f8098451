"""Parity of the generated C with the CasADi virtual machine over random inputs.

Method
------
* **Inputs** are drawn in a physical region (:func:`sample_inputs`): poses within +-50 m,
  angles in (-pi, pi], the reference within a few metres and +-pi/2 of the module, speeds
  within +-6 m/s, the gain set's gains and model each perturbed by +-20 %, ``ctrl_state`` with
  small integrals, the previous V_c one plausible acceleration step away, ``started`` = 1 in
  90 % of the samples, dt in [0.01, 0.1] s.
* For the float profile the inputs are rounded to float **before** both evaluations, so the C
  and the reference see the same numbers and the error measures the float arithmetic only.
* **Reference**: the very Function the C was generated from, evaluated by CasADi's virtual
  machine in double (``Function.map`` over all samples).
* **Metric**, per output entry: ``err = |c - ref| / max(|ref|, 1)`` (relative above 1,
  absolute below, so entries near zero do not blow up). The figure reported is the maximum
  over all entries and samples.
* **Tolerances**: double ``err <= 1e-12`` everywhere. Float ``err <= 1e-5`` for every
  well-conditioned entry, i.e. one whose componentwise relative condition number with respect
  to the inputs, ``kappa = sum_i |d y / d x_i| |x_i| / max(|y|, 1)`` (from the Jacobian of the
  same Function), is at most ``KAPPA_WELL`` = 100: for those, rounding the inputs alone moves the
  entry by at most 100 float ulps. Beyond that the bound scales with the conditioning,
  ``err <= 1e-5 * kappa / KAPPA_WELL``. The torques of ``module_step`` are the ill-conditioned
  case: ``tau_eq`` contains the backward difference (V_c - V_c,prev) / dt, which amplifies the
  float rounding of a large V_c by M / (r dt); no float evaluation of that law can do better.
  The report gives the worst error over well-conditioned entries and the count of the others.
* **Discontinuities**: ``sign()`` in the ASMC (at e_c = 0) and the PID anti-windup switch
  (at |a_raw| = a_max, or e = 0) jump; an input within rounding
  distance of one may take the other branch in float. Samples within a margin of a switching
  point are left out and counted (:func:`switching_guard`). The margins are read from the
  reference outputs (e_c is ``ctrl_state_next[4:6]``) and, for the
  anti-windup switch, by re-evaluating the reference with a_max moved by +-1e-4 (relative);
  the estimator's chi-square gate (d2 <= gamma) from its ``gate`` output, 100 times the margin
  relative to gamma: nothing is re-typed. ``fmin`` / ``fmax`` / ``sat`` are continuous and need no margin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from vrs_symbolic.params import GainSet, PursuitGains, RateAwareGains, RobustGains

__all__ = ["TOLERANCES", "ParityResult", "sample_inputs", "reference_outputs", "switching_guard",
           "compare", "pack_records", "unpack_records", "SWITCH_MARGIN", "KAPPA_WELL",
           "condition_numbers", "round_to_float", "SAMPLE_CAPS", "sample_count"]

#: Maximum of |c - ref| / max(|ref|, 1) allowed, by precision profile.
TOLERANCES = {"double": 1e-12, "float": 1e-5}
#: Distance to a switching point below which a sample is left out (see module docstring).
SWITCH_MARGIN = 1e-5
#: Condition number up to which a float output entry must meet the flat 1e-5.
KAPPA_WELL = 100.0


@dataclass
class ParityResult:
    """Parity of one function on one target: worst errors, where, and how many samples counted.

    ``max_error`` is the worst ``|c - ref| / max(|ref|, 1)`` over all kept samples and entries;
    ``max_error_well_conditioned`` the same over entries with kappa <= KAPPA_WELL (all entries for
    double); ``worst_ratio`` the worst error divided by its bound: the check passes when it is <= 1.
    """

    function: str
    precision: str
    n_samples: int
    n_excluded: int
    max_error: float
    worst_output: str
    worst_sample: int
    max_error_well_conditioned: float
    worst_ratio: float
    n_ill_conditioned: int = 0
    n_entries: int = 0
    per_output: dict[str, float] = field(default_factory=dict)
    target: str = "host"

    @property
    def tolerance(self) -> float:
        return TOLERANCES[self.precision]

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.worst_ratio) and self.worst_ratio <= 1.0)

    def as_dict(self) -> dict:
        return {"function": self.function, "precision": self.precision, "target": self.target,
                "n_samples": self.n_samples, "n_excluded": self.n_excluded, "max_error": self.max_error,
                "max_error_well_conditioned": self.max_error_well_conditioned, "tolerance": self.tolerance,
                "worst_ratio_to_bound": self.worst_ratio, "n_ill_conditioned_entries": self.n_ill_conditioned,
                "n_entries": self.n_entries, "passed": self.passed, "worst_output": self.worst_output,
                "worst_sample": self.worst_sample, "per_output": self.per_output}

    def line(self) -> str:
        verdict = "ok" if self.passed else "FAIL"
        text = (f"{self.target:<5} {self.function:<14} {self.precision:<6} max err {self.max_error:.2e} "
                f"({self.worst_output})")
        if self.precision == "float":
            text += (f", well-conditioned {self.max_error_well_conditioned:.2e} <= {self.tolerance:.0e}; "
                     f"{self.n_ill_conditioned}/{self.n_entries} entries with kappa > {KAPPA_WELL:g} "
                     f"held to 1e-5*kappa/{KAPPA_WELL:g}")
        else:
            text += f" <= {self.tolerance:.0e}"
        return text + f"; {self.n_samples} samples, {self.n_excluded} near a switch left out: {verdict}"


def _wrap(angle):
    return np.arctan2(np.sin(angle), np.cos(angle))


def _perturbed(vector: np.ndarray, n: int, rng: np.random.Generator, rel: float = 0.2) -> np.ndarray:
    return vector[None, :] * rng.uniform(1 - rel, 1 + rel, size=(n, vector.size))


@dataclass
class _Draws:
    """The draws every sampler starts from, made in one order (so a seed gives the same inputs)."""

    n: int
    rng: np.random.Generator
    gains: GainSet
    dt: np.ndarray
    pose: np.ndarray
    pose_r: np.ndarray
    V: np.ndarray
    V_r: np.ndarray
    module_gains: np.ndarray
    model: np.ndarray
    pursuit: np.ndarray

    def ctrl_state(self, V_c: np.ndarray) -> np.ndarray:
        n, rng, dt = self.n, self.rng, self.dt
        z = rng.uniform(-0.5, 0.5, size=(n, 2))
        accel = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)])
        Vc_prev = V_c - dt * accel  # one plausible acceleration step before
        e_c = self.V - V_c
        ec_prev = e_c - dt * np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)])
        started = (rng.uniform(size=(n, 1)) < 0.9).astype(float)
        return np.column_stack([z, Vc_prev, ec_prev, started])


def _draws(n: int, rng: np.random.Generator, gains: GainSet) -> _Draws:
    dt = rng.uniform(0.01, 0.1, size=(n, 1))
    pose = np.column_stack([rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-np.pi, np.pi, n)])
    pose_r = np.column_stack([pose[:, 0] + rng.uniform(-2, 2, n), pose[:, 1] + rng.uniform(-2, 2, n),
                              _wrap(pose[:, 2] + rng.uniform(-np.pi / 2, np.pi / 2, n))])
    V = np.column_stack([rng.uniform(-6, 6, n), rng.uniform(-3, 3, n)])
    V_r = np.column_stack([rng.uniform(0, 6, n), rng.uniform(-2, 2, n)])
    module_gains = _perturbed(gains.module.to_vector(), n, rng)
    model = _perturbed(gains.model.to_vector(), n, rng)
    pursuit = _perturbed(gains.pursuit.to_vector(), n, rng)
    pursuit[:, PursuitGains.layout().index("k_d")] = rng.uniform(0, 0.1, n)  # the paper's 0 perturbed stays 0
    return _Draws(n, rng, gains, dt, pose, pose_r, V, V_r, module_gains, model, pursuit)


def _kinematic_law(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    return [d.pose, d.pose_r, d.V_r, d.module_gains[:, :3]]


def _asmc_step(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    n, rng = d.n, d.rng
    V_c = d.V + np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)])
    return [d.V, V_c, d.ctrl_state(V_c), d.module_gains, d.model, d.dt]


def _module_step(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    n, rng, gains = d.n, d.rng, d.gains
    V_c = reference_outputs(function_for_key("kinematic_law"), [d.pose, d.pose_r, d.V_r, d.module_gains[:, :3]])[0]
    module_gains = d.module_gains
    extra_gains = function.size1_in(5) - module_gains.shape[1]
    if extra_gains in (RateAwareGains.size(), RateAwareGains.size() + RobustGains.size()):
        # the rate-aware layer's numbers follow
        module_gains = np.column_stack([module_gains, _perturbed(gains.rate_aware.to_vector(), n, rng)])
    if function.size1_in(5) > module_gains.shape[1]:  # then the robust layer's
        module_gains = np.column_stack([module_gains, _perturbed(gains.robust.to_vector(), n, rng)])
    state = d.ctrl_state(V_c)
    if function.size1_in(4) > state.shape[1]:  # the robust layer's state (its size tells which switches)
        from vrs_symbolic.symbolic.layouts import ROBUST_OBSERVER_STATE, ROBUST_RESISTANCE_STATE

        extra_state = function.size1_in(4) - state.shape[1]
        names = ((ROBUST_RESISTANCE_STATE if extra_state != len(ROBUST_OBSERVER_STATE) else ())
                 + (ROBUST_OBSERVER_STATE if extra_state != len(ROBUST_RESISTANCE_STATE) else ()))
        ranges = {"theta_roll": (0.5, 2.0), "theta_turn": (0.5, 2.0), "d_v": (-3, 3), "d_omega": (-3, 3),
                  "tau_prev_left": (-20, 20), "tau_prev_right": (-20, 20)}
        state = np.column_stack([state] + [rng.uniform(*ranges[e], n) for e in names])
    return [d.pose, d.V, d.pose_r, d.V_r, state, module_gains, d.model, d.dt]


def _ppc_pid_step(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    n, rng, pose = d.n, d.rng, d.pose
    distance = rng.uniform(0.5, 20, n)
    behind = rng.uniform(size=n) < 0.1
    bearing = pose[:, 2] + np.where(behind, rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi / 2, np.pi / 2, n))
    target = pose[:, :2] + distance[:, None] * np.column_stack([np.cos(bearing), np.sin(bearing)])
    v_F = rng.uniform(-1, 6, size=(n, 1))
    s_remaining = np.where(rng.uniform(size=n) < 0.3, np.inf, rng.uniform(0, 200, n))[:, None]
    pid_state = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-3, 3, n)])
    inputs = [pose, v_F, target, s_remaining, pid_state, d.pursuit, d.dt]
    if function.n_in() > len(inputs):  # the formation-aware speed cap (v_module_max, l_max, kappa_j, d_j)
        P = (function.size1_in(len(inputs)) - 2) // 2
        inputs.append(np.column_stack([rng.uniform(2, 15, n), rng.uniform(0, 6, n),
                                       10 ** rng.uniform(-4, 0, (n, P)), np.sort(rng.uniform(0, 20, (n, P)), axis=1)]))
    return inputs


def _vrs_step(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    # ppc_pid_step's inputs (with the speed cap when vrs_step has it), the VRS state [q_F, v_F] in one vector
    from vrs_symbolic.symbolic.pursuit import ppc_pid_step_function

    q, v_F, *rest = sample_inputs("ppc_pid_step", ppc_pid_step_function(function.n_in() > 6), d.n, d.rng, d.gains)
    return [np.column_stack([q, v_F]), *rest]


def _lookahead(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    n, rng = d.n, d.rng
    v_F = rng.uniform(-1, 6, size=(n, 1))
    magnitude = 10 ** rng.uniform(-7, np.log10(2), n)
    kappa = (np.where(rng.uniform(size=n) < 0.5, -1, 1) * magnitude)[:, None]
    kappa[rng.uniform(size=n) < 0.02] = 0.0
    return [v_F, kappa, d.pursuit]


def _admittance_step(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    n, rng = d.n, d.rng
    links = function.numel_in(1)
    v_a = rng.uniform(-1, 1, size=(n, 2))
    F = rng.uniform(0, 300, size=(n, links)) * (rng.uniform(size=(n, links)) < 0.8)  # some connectors unused
    phi = rng.uniform(-np.pi, np.pi, size=(n, links))
    adm = _perturbed(d.gains.admittance.to_vector(), n, rng)
    return [v_a, F, phi, d.pose[:, 2:3], adm, d.dt]


def _estimator_step(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    from vrs_symbolic.symbolic.estimator import EstimatorParams

    n, rng, pose = d.n, d.rng, d.pose
    # a filter some periods in: the estimate within a few cm of the truth, its covariance that of a
    # filter near its steady state (sigmas of cm and cm/s, correlations within +-0.5), readings
    # that pass the gate and outliers that do not; started = 1 in 90 % of the samples
    v = rng.uniform(-1, 6, size=(n, 1))
    th = pose[:, 2:3]
    s = np.column_stack([pose[:, :2], v * np.cos(th), v * np.sin(th)])
    s += rng.normal(0, 1, size=(n, 4)) * np.array([0.03, 0.03, 0.05, 0.05])
    sig = np.column_stack([10 ** rng.uniform(-2.5, -0.5, (n, 2)), 10 ** rng.uniform(-2.5, -0.5, (n, 2))])
    rho = rng.uniform(-0.5, 0.5, size=(n, 4, 4))
    rho = (rho + rho.transpose(0, 2, 1)) / 2
    rho[:, np.arange(4), np.arange(4)] = 1.0
    rho /= np.maximum(1.0, np.abs(rho).sum(axis=2, keepdims=True) - 1.0 + 1e-3)  # diagonally dominant: PD
    rho[:, np.arange(4), np.arange(4)] = 1.0
    P = sig[:, :, None] * rho * sig[:, None, :]
    iu = np.triu_indices(4)
    cov = P[:, iu[0], iu[1]]
    started = (rng.uniform(size=(n, 1)) < 0.9).astype(float)
    state = np.column_stack([s, started]) * np.where(started > 0, 1.0, rng.uniform(size=(n, 1)) < 0.5)
    outlier = rng.uniform(size=(n, 1)) < 0.1
    p_meas = pose[:, :2] + rng.normal(0, 1, size=(n, 2)) * np.where(outlier, 1.0, 0.05)
    th_meas = _wrap(th + rng.normal(0, 0.02, size=(n, 1)))
    v_meas = v + rng.normal(0, 0.02, size=(n, 1))
    params = _perturbed(EstimatorParams(lead_periods=1.0).to_vector(), n, rng)
    gate = EstimatorParams.layout().index("gate_probability")
    params[:, gate] = rng.uniform(0.9, 0.999, n)
    return [state, cov, p_meas, th_meas, v_meas, params, d.dt]


def _reference_draws(d: _Draws):
    # the VRS anywhere, moving at up to 6 m/s and 1.5 rad/s; slots up to 6 m out; a force of up to 300 N;
    # the previous th_r any heading; v_a of up to 1 m/s; the measured module velocity within 2 m/s of eq (8)'s
    n, rng = d.n, d.rng
    V_F = np.column_stack([rng.uniform(-1, 6, n), rng.uniform(-1.5, 1.5, n)])
    slot = np.column_stack([rng.uniform(0, 6, n), rng.uniform(-np.pi, np.pi, n)])
    force = np.column_stack([rng.uniform(0, 300, n) * (rng.uniform(size=n) < 0.8), rng.uniform(-np.pi, np.pi, n)])
    adm = _perturbed(d.gains.admittance.to_vector(), n, rng)
    v_hold = np.full((n, 1), 1e-3)
    th_prev = rng.uniform(-np.pi, np.pi, size=(n, 1))
    return V_F, slot, force, adm, v_hold, th_prev


def _module_reference(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    V_F, slot, force, adm, v_hold, th_prev = _reference_draws(d)
    return [d.pose, V_F, slot, force, np.column_stack([th_prev, d.rng.uniform(-1, 1, d.n)]), adm, d.dt, v_hold]


def _admitted_reference(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    V_F, slot, force, adm, v_hold, th_prev = _reference_draws(d)
    ref_state = np.column_stack([th_prev, d.rng.uniform(0, 1, d.n), d.rng.uniform(-1, 1, (d.n, 2))])
    V_module = d.rng.uniform(-6, 6, size=(d.n, 2))
    return [d.pose, V_F, slot, force, ref_state, V_module, adm, d.dt, v_hold]


def _path_search(d: _Draws, function: ca.Function) -> list[np.ndarray]:
    return _path_search_inputs(function, d.n, d.rng, d.pursuit)


#: The sampler of each exported function: its inputs drawn from the common draws (a physical region).
SAMPLERS = {"kinematic_law": _kinematic_law, "asmc_step": _asmc_step, "module_step": _module_step,
            "ppc_pid_step": _ppc_pid_step, "vrs_step": _vrs_step, "lookahead": _lookahead,
            "admittance_step": _admittance_step, "estimator_step": _estimator_step,
            "module_reference": _module_reference, "admitted_reference": _admitted_reference,
            "path_search": _path_search}


def sample_inputs(key: str, function: ca.Function, n: int, rng: np.random.Generator,
                  gains: GainSet | None = None) -> list[np.ndarray]:
    """Random inputs of exported function ``key``: one (n, size) array per input, in order (:data:`SAMPLERS`)."""
    sampler = SAMPLERS.get(key)
    if sampler is None:
        raise KeyError(f"parity: no sampler for {key!r}")
    return sampler(_draws(n, rng, gains or GainSet()), function)


#: Samples of a function whose inputs are large (a path table per record) are capped at this many.
SAMPLE_CAPS = {"path_search": 500}


def sample_count(key: str, samples: int) -> int:
    """Samples the parity check draws for ``key`` (``samples``, capped by :data:`SAMPLE_CAPS`)."""
    return min(samples, SAMPLE_CAPS.get(key, samples))


def _parity_paths():
    from vrs_symbolic.paths import Path

    closed = Path.from_spec({"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1})  # fig10's path
    x = np.linspace(0, 60, 40)
    return closed, Path.from_waypoints(np.column_stack([x, 6 * np.sin(x / 8)]), ds=0.25)


def _path_search_inputs(function: ca.Function, n: int, rng: np.random.Generator, pursuit: np.ndarray) -> list[np.ndarray]:
    """path_search: fig10's closed figure eight (two laps of unwrapped progress) and an open path (to past its
    end), the VRS within about a metre of the previous projection's point, 5 % of the samples far off the path."""
    from vrs_symbolic.paths.table import default_window, path_table

    n_max = function.numel_in(3) // 2
    rows = []
    for path in _parity_paths():
        xy, info = path_table(path, n_max)
        span = 2 * path.length if path.closed else path.length + 3
        s_prev = rng.uniform(0, span, n)
        spread = np.where(rng.uniform(size=n) < 0.05, 20.0, 1.0)[:, None]
        p = path.point_at(s_prev) + spread * rng.normal(0, 1, size=(n, 2))
        rows.append([p, rng.uniform(-0.5, 5, (n, 1)), s_prev[:, None], np.tile(xy, (n, 1)), np.tile(info, (n, 1)),
                     np.tile(default_window(path), (n, 1))])
    closed = rng.uniform(size=n) < 0.5
    inputs = [np.where(closed[:, None], a, b) for a, b in zip(*rows)]
    return inputs + [pursuit]


def function_for_key(key: str) -> ca.Function:
    from vrs_symbolic.codegen.functions import exported_functions

    for exported in exported_functions():
        if exported.key == key:
            return exported.function
    raise KeyError(key)


def round_to_float(inputs: list[np.ndarray]) -> list[np.ndarray]:
    """Inputs rounded to float32 and back: what the float C will actually see."""
    return [np.asarray(a, np.float32).astype(np.float64) for a in inputs]


def reference_outputs(function: ca.Function, inputs: list[np.ndarray]) -> list[np.ndarray]:
    """Evaluate ``function`` on every sample with the CasADi VM: one (n, size) array per output."""
    n = inputs[0].shape[0]
    mapped = function.map(n)
    out = mapped(*[ca.DM(np.ascontiguousarray(a.T)) for a in inputs])
    if not isinstance(out, (list, tuple)):
        out = [out]
    return [np.asarray(o, float).reshape(-1, n).T for o in out]


def switching_guard(key: str, function: ca.Function, inputs: list[np.ndarray], reference: list[np.ndarray],
                    margin: float = SWITCH_MARGIN) -> np.ndarray:
    """Boolean mask of the samples kept: those at least ``margin`` from a discontinuity."""
    n = inputs[0].shape[0]
    keep = np.ones(n, bool)
    names = [function.name_out(j) for j in range(function.n_out())]
    if key in ("asmc_step", "module_step"):
        e_c = reference[names.index("ctrl_state_next")][:, 4:6]  # sign(e_c) in eqs (22)-(25)
        keep &= np.all(np.abs(e_c) >= margin, axis=1)
    if key == "estimator_step":
        # the gate d2 <= gamma switches the position update on and off: leave out samples whose d2
        # is within a relative margin of gamma (gamma from the sampled gate probability, as the Function has it)
        from vrs_symbolic.symbolic.estimator import EstimatorParams, chi_square_gate_function

        d2 = reference[names.index("gate")][:, 1]
        probability = inputs[5][:, EstimatorParams.layout().index("gate_probability")]
        gamma = reference_outputs(chi_square_gate_function(), [probability[:, None]])[0][:, 0]
        # d2 is ill-conditioned (nu is a small difference of large positions): a margin 100 times wider
        keep &= np.abs(d2 - gamma) >= 100 * margin * np.maximum(gamma, 1.0)
    if key in ("module_reference", "admitted_reference"):
        # eq (13) holds th_r below v_hold, and th_r = th_prev + wrap(.) jumps by 2 pi where the turn is +-pi:
        # leave out samples within a margin of either (angles 100 times wider: float rounding of pi-sized values)
        v_r = reference[names.index("V_r")][:, 0]
        v_hold = inputs[names_in(function).index("v_hold")][:, 0]
        keep &= np.abs(v_r - v_hold) >= margin * np.maximum(v_hold, 1.0)
        turn = reference[names.index("q_r")][:, 2] - inputs[names_in(function).index("ref_state")][:, 0]
        keep &= np.abs(np.abs(turn) - np.pi) >= 100 * margin
    if key == "path_search":
        # argmin switches between segments and the branches of the look-ahead jump: leave out the samples whose
        # outputs move by more than 100 times a 1e-4 m step of the position (read from the reference itself)
        base = np.hstack(reference)
        for axis in (0, 1):
            for step in (-1e-4, 1e-4):
                moved = [a.copy() for a in inputs]
                moved[0][:, axis] += step
                with np.errstate(invalid="ignore"):  # inf - inf: s_remaining on a closed path
                    jump = np.abs(np.hstack(reference_outputs(function, moved)) - base)
                    keep &= np.all(np.where(np.isfinite(base), jump, 0.0) <= 100 * abs(step), axis=1)
    if key in ("ppc_pid_step", "vrs_step"):
        i_pid, i_pursuit = names_in(function).index("pid_state"), names_in(function).index("pursuit")
        pid_next = reference[names.index("pid_state_next")]
        keep &= np.abs(pid_next[:, 1]) >= margin  # e = v_set - v_F in the anti-windup condition
        frozen = pid_next[:, 0] == inputs[i_pid][:, 0]
        i_a_max = PursuitGains.layout().index("a_max")
        for factor in (1 - 10 * margin, 1 + 10 * margin):
            moved = [a.copy() for a in inputs]
            moved[i_pursuit][:, i_a_max] *= factor
            moved_next = reference_outputs(function, moved)[names.index("pid_state_next")]
            keep &= (moved_next[:, 0] == moved[i_pid][:, 0]) == frozen
    return keep


def names_in(function: ca.Function) -> list[str]:
    """The input names of ``function``, in order."""
    return [function.name_in(i) for i in range(function.n_in())]


def pack_records(inputs: list[np.ndarray]) -> bytes:
    """Inputs as the harness reads them: per sample, all inputs concatenated, little-endian double."""
    return np.ascontiguousarray(np.hstack(inputs), dtype="<f8").tobytes()


def unpack_records(data: bytes, function: ca.Function, n: int) -> list[np.ndarray]:
    """Harness output bytes back to one (n, size) array per output."""
    sizes = [function.numel_out(j) for j in range(function.n_out())]
    flat = np.frombuffer(data, dtype="<f8")
    if flat.size != n * sum(sizes):
        raise ValueError(f"parity: harness wrote {flat.size} values, expected {n} x {sum(sizes)}")
    table = flat.reshape(n, sum(sizes))
    return np.split(table, np.cumsum(sizes)[:-1], axis=1)


def condition_numbers(function: ca.Function, inputs: list[np.ndarray], outputs: list[np.ndarray]) -> list[np.ndarray]:
    """Componentwise relative condition number of every output entry w.r.t. the inputs.

    ``kappa_k = sum_i |d y_k / d x_i| |x_i| / max(|y_k|, 1)``, with the Jacobian of ``function``
    itself (CasADi's algorithmic differentiation of the same graph), one (n, size) array per
    output. Non-finite inputs (s_remaining = +inf) contribute nothing.
    """
    n = inputs[0].shape[0]
    if function.is_a("MXFunction"):
        return _condition_numbers_mx(function, inputs, outputs)
    x = function.sx_in()
    y = function.call(x)
    jac = ca.Function("parity_jacobian", x, [ca.densify(ca.jacobian(ca.vertcat(*y), ca.vertcat(*x)))])
    n_out, n_in = jac.size1_out(0), jac.size2_out(0)
    J = np.asarray(jac.map(n)(*[ca.DM(np.ascontiguousarray(a.T)) for a in inputs]), float)
    J = J.reshape(n_out, n, n_in).transpose(1, 0, 2)  # (n, outputs, inputs)
    X = np.hstack(inputs)  # (n, inputs)
    with np.errstate(invalid="ignore"):
        contrib = np.abs(J) * np.abs(X)[:, None, :]
    contrib[~np.isfinite(contrib)] = 0.0
    contrib[np.broadcast_to(~np.isfinite(X)[:, None, :], contrib.shape)] = 0.0
    Y = np.hstack(outputs)
    with np.errstate(invalid="ignore"):
        kappa = contrib.sum(axis=2) / np.maximum(np.abs(Y), 1.0)
    sizes = [o.shape[1] for o in outputs]
    return np.split(kappa, np.cumsum(sizes)[:-1], axis=1)


def _condition_numbers_mx(function: ca.Function, inputs: list[np.ndarray], outputs: list[np.ndarray]) -> list[np.ndarray]:
    """condition_numbers for an MX Function (the path search: its table is indexed by value, no SX graph).

    The sum ``sum_i |J_ki| |x_i|`` is formed inside CasADi, so the Jacobian with respect to the
    whole table (2 n_max columns per output entry) is never stored for all samples at once.
    Non-finite entries (s_remaining = +inf on a closed path) get kappa 0.
    """
    n = inputs[0].shape[0]
    x = function.mx_in()
    y = ca.vertcat(*function.call(x))
    sums = ca.mtimes(ca.fabs(ca.jacobian(y, ca.vertcat(*x))), ca.fabs(ca.vertcat(*x)))
    contraction = ca.Function("parity_condition", x, [sums])
    S = np.asarray(contraction.map(n)(*[ca.DM(np.ascontiguousarray(a.T)) for a in inputs]), float).T
    S[~np.isfinite(S)] = 0.0
    Y = np.hstack(outputs)
    with np.errstate(invalid="ignore"):
        kappa = S / np.maximum(np.abs(Y), 1.0)
    kappa[~np.isfinite(kappa)] = 0.0
    sizes = [o.shape[1] for o in outputs]
    return np.split(kappa, np.cumsum(sizes)[:-1], axis=1)


def compare(key: str, function: ca.Function, precision: str, c_out: list[np.ndarray], reference: list[np.ndarray],
            keep: np.ndarray, kappa: list[np.ndarray] | None = None, target: str = "host") -> ParityResult:
    """Errors of the C outputs against the reference over the kept samples (see the module doc).

    ``kappa`` (from :func:`condition_numbers`) is needed for the float profile only.
    """
    tol = TOLERANCES[precision]
    if precision == "float" and kappa is None:
        raise ValueError("compare: the float profile needs the condition numbers (kappa)")
    worst, worst_name, worst_sample = -1.0, "", -1
    worst_well, worst_ratio = 0.0, 0.0
    n_ill, n_entries = 0, 0
    per_output: dict[str, float] = {}
    kept_index = np.flatnonzero(keep)
    for j, (c, ref) in enumerate(zip(c_out, reference)):
        with np.errstate(invalid="ignore"):
            err = np.abs(c - ref) / np.maximum(np.abs(ref), 1.0)
        same_special = (~np.isfinite(ref)) & ((c == ref) | (np.isnan(c) & np.isnan(ref)))
        err = np.where(same_special, 0.0, err)
        err = np.where(np.isnan(err), np.inf, err)[keep]
        if precision == "float":
            k = kappa[j][keep]
            bound = tol * np.maximum(1.0, k / KAPPA_WELL)
            well = k <= KAPPA_WELL
        else:
            bound = np.full_like(err, tol)
            well = np.ones_like(err, bool)
        name = function.name_out(j)
        n_entries += err.size
        n_ill += int((~well).sum())
        if err.size == 0:
            per_output[name] = 0.0
            continue
        flat = int(np.argmax(err))
        per_output[name] = float(err.flat[flat])
        if per_output[name] > worst:
            worst, worst_name = per_output[name], f"{name}[{flat % err.shape[1]}]"
            worst_sample = int(kept_index[flat // err.shape[1]])
        if well.any():
            worst_well = max(worst_well, float(err[well].max()))
        worst_ratio = max(worst_ratio, float((err / bound).max()))
    return ParityResult(key, precision, int(keep.size), int((~keep).sum()), max(worst, 0.0), worst_name,
                        worst_sample, worst_well, worst_ratio, n_ill, n_entries, per_output, target)
