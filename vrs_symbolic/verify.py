"""Lyapunov verification of the module controller, in continuous time and at the control rate.

Everything is evaluated from the toolkit's CasADi expressions (one source of truth): the
derived error model eq (18) and W1dot (:mod:`vrs_symbolic.derive`), the kinematic law eq (21)
(:mod:`vrs_symbolic.symbolic.backstepping`) and the sliding mode eqs (22)-(27)
(:mod:`vrs_symbolic.symbolic.smc`). Sampled checks run the CasADi instruction list of each
``SXFunction`` on numpy columns (:class:`ColumnEvaluator`), so 10^6 samples take well under a
second.

What is checked (``vrs verify`` / :func:`verify`)
-------------------------------------------------
a. continuous time: W1dot <= 0 (eq (19) along the derived eq (18) under eq (21)) on >= 10^6
   random samples of the operating region, plus an adversarial search (ipopt maximises W1dot
   from many starts); the derived W1dot is compared with eq (20); the definiteness of W1dot is
   analysed (it is only negative *semi*-definite: zero on e_x = 0, e_th = 0 for every e_y).
b. at the control rate: the sampled-data loop (V = V_c held over one period, zero-order hold;
   reference (v_r, omega_r) constant over the period; error model integrated with RK4
   substeps). W1 change per step over the region (a diagnostic), the spectral radius of the
   exact-Jacobian linearisation of the one-period map about e = 0 as a function of v_r and
   omega_r, the largest stable reference speed, checked against the analytic condition for
   straight motion (:func:`analytic_straight_line_condition`), and sampled closed-loop
   trajectories.
c. sliding mode: s_i sdot_i on the nominal model outside the boundary layer, the largest
   acceleration-level model mismatch that gamma tolerates, a sampled mismatch set and the
   mismatch of the configured plant.

Analytic condition at the control rate (derived in :func:`analytic_straight_line_condition`)
------------------------------------------------------------------------------------------
About straight motion (omega_r = 0), with a = v_r T, the linearised one-period map is block
diagonal: e_x -> (1 - K_x T) e_x and, for (e_y, e_th),
``M = [[1 - a^2 K_y / 2, a - a^2 K_th / 2], [-a K_y, 1 - a K_th]]`` with
``tr M = 2 - a K_th - a^2 K_y / 2`` and ``det M = 1 - a K_th + a^2 K_y / 2``. Jury's conditions
give ``1 - tr + det = a^2 K_y > 0``, ``1 + tr + det = 4 - 2 a K_th > 0`` and ``det < 1``, so
the loop is asymptotically stable iff ``0 < K_x T < 2`` and
``0 < v_r T < min(2 K_th / K_y, 2 / K_th)`` (``det > -1`` never binds first). v_r = 0 is
marginal (double eigenvalue 1), as in continuous time.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import casadi as ca
import numpy as np

from vrs_symbolic import derive
from vrs_symbolic.params import GainSet, ModelParams, ModuleGains, ParamError, atomic_write_text, display_path, load_gains
from vrs_symbolic.symbolic._util import unpack, wrap_angle
from vrs_symbolic.symbolic.backstepping import kinematic_law, lyapunov_W1
from vrs_symbolic.symbolic.module import velocity_dynamics, zoh_integrator_function
from vrs_symbolic.symbolic.smc import MAPPINGS

__all__ = [
    "ColumnEvaluator",
    "OperatingRegion",
    "VerificationResult",
    "LAWS",
    "resolve_law",
    "resolve_gains",
    "check_kinematic_gains",
    "continuous_check",
    "adversarial_search",
    "definiteness_analysis",
    "sampled_step_function",
    "linearised_step_function",
    "discrete_transition_matrices",
    "spectral_radius",
    "max_stable_reference_speed",
    "analytic_straight_line_condition",
    "analytic_spectral_radius_straight",
    "stable_at_speeds",
    "scenario_speed_stability",
    "report_section",
    "discrete_w1_step_check",
    "discrete_trajectory_check",
    "smc_check",
    "verify",
    "write_region_figure",
    "add_arguments",
    "run",
]

W1DOT_TOL = 1e-9  # W1dot above this counts as a violation (abs units of W1 per second)
RHO_TOL = 1e-9  # spectral radius >= 1 - RHO_TOL counts as not asymptotically stable
DEV_TOL = 1e-9  # relative tolerance of the derived W1dot vs eq (20)
DEFAULT_SUBSTEPS = 10  # RK4 substeps per control period for the sampled-data map


# --------------------------------------------------------------------------------------------
# numpy evaluation of CasADi SX Functions
# --------------------------------------------------------------------------------------------

def _np_if_else_zero(c, x, out):
    out[:] = np.where(c != 0, x, 0.0)
    return out


def _bool_op(fn):
    def op(a, b, out):
        out[:] = fn(a, b)
        return out
    return op


def _unary_bool(fn):
    def op(a, out):
        out[:] = fn(a)
        return out
    return op


_UNARY = {
    ca.OP_NEG: np.negative, ca.OP_EXP: np.exp, ca.OP_LOG: np.log, ca.OP_SQRT: np.sqrt, ca.OP_SQ: np.square,
    ca.OP_SIN: np.sin, ca.OP_COS: np.cos, ca.OP_TAN: np.tan, ca.OP_ASIN: np.arcsin, ca.OP_ACOS: np.arccos,
    ca.OP_ATAN: np.arctan, ca.OP_FLOOR: np.floor, ca.OP_CEIL: np.ceil, ca.OP_FABS: np.abs, ca.OP_SIGN: np.sign,
    ca.OP_SINH: np.sinh, ca.OP_COSH: np.cosh, ca.OP_TANH: np.tanh, ca.OP_ASINH: np.arcsinh,
    ca.OP_ACOSH: np.arccosh, ca.OP_ATANH: np.arctanh, ca.OP_LOG1P: np.log1p, ca.OP_EXPM1: np.expm1,
    ca.OP_NOT: _unary_bool(np.logical_not),
    ca.OP_TWICE: lambda a, out: np.multiply(a, 2.0, out=out),
    ca.OP_INV: lambda a, out: np.divide(1.0, a, out=out),
    ca.OP_ASSIGN: lambda a, out: np.copyto(out, a) or out,
}
_BINARY = {
    ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
    ca.OP_POW: np.power, ca.OP_CONSTPOW: np.power, ca.OP_FMIN: np.fmin, ca.OP_FMAX: np.fmax,
    ca.OP_ATAN2: np.arctan2, ca.OP_FMOD: np.fmod, ca.OP_COPYSIGN: np.copysign, ca.OP_HYPOT: np.hypot,
    ca.OP_LT: _bool_op(np.less), ca.OP_LE: _bool_op(np.less_equal), ca.OP_EQ: _bool_op(np.equal),
    ca.OP_NE: _bool_op(np.not_equal), ca.OP_AND: _bool_op(np.logical_and), ca.OP_OR: _bool_op(np.logical_or),
    ca.OP_IF_ELSE_ZERO: _np_if_else_zero,
}


class ColumnEvaluator:
    """Evaluate a CasADi ``SXFunction`` on many samples at once with numpy.

    The function's own instruction list (``instruction_id`` / ``_input`` / ``_output``) is
    replayed with numpy ufuncs on arrays of samples, so the arithmetic is exactly the CasADi
    expression's (no re-typed law), without the cost of converting 10^6-column ``DM`` s.

    Parameters
    ----------
    fun : casadi.Function
        An SX function (MX functions are expanded).
    chunk : int
        Samples per pass (bounds the work memory to ``sz_w * chunk`` doubles).

    Calling it with one array per input, each of shape ``(n_i,)`` / ``(n_i, 1)`` (broadcast) or
    ``(n_i, N)``, returns a list of ``(numel_out_i, N)`` arrays.
    """

    def __init__(self, fun: ca.Function, chunk: int = 32768):
        f = fun if fun.is_a("SXFunction") else fun.expand()
        self.fun = f
        self.chunk = int(chunk)
        self.n_in, self.n_out = f.n_in(), f.n_out()
        self.in_sizes = [f.numel_in(i) for i in range(self.n_in)]
        self.in_nz = [np.array(f.sparsity_in(i).find(), dtype=int) for i in range(self.n_in)]
        self.out_sizes = [f.numel_out(i) for i in range(self.n_out)]
        self.out_nz = [np.array(f.sparsity_out(i).find(), dtype=int) for i in range(self.n_out)]
        self.sz_w = max(1, f.sz_w())
        program = []
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins, outs = f.instruction_input(k), f.instruction_output(k)
            if op == ca.OP_CONST:
                program.append(("const", outs[0], float(f.instruction_constant(k))))
            elif op == ca.OP_INPUT:
                program.append(("input", outs[0], ins[0], int(self.in_nz[ins[0]][ins[1]])))
            elif op == ca.OP_OUTPUT:
                program.append(("output", ins[0], outs[0], int(self.out_nz[outs[0]][outs[1]])))
            elif op in _UNARY:
                program.append(("unary", outs[0], _UNARY[op], ins[0]))
            elif op in _BINARY:
                program.append(("binary", outs[0], _BINARY[op], ins[0], ins[1]))
            else:
                raise ValueError(f"ColumnEvaluator: CasADi operation {op} of {f.name()} is not supported")
        self.program = program

    def __call__(self, *inputs) -> list[np.ndarray]:
        if len(inputs) != self.n_in:
            raise ValueError(f"{self.fun.name()}: expected {self.n_in} inputs, got {len(inputs)}")
        arrays, n = [], 1
        for i, x in enumerate(inputs):
            a = np.asarray(x, dtype=float)
            if a.ndim <= 1:
                a = a.reshape(-1, 1)
            if a.shape[0] != self.in_sizes[i]:
                raise ValueError(f"{self.fun.name()}: input {i} needs {self.in_sizes[i]} rows, got {a.shape}")
            arrays.append(a)
            if a.shape[1] != 1:
                if n not in (1, a.shape[1]):
                    raise ValueError(f"{self.fun.name()}: inconsistent sample counts {n} and {a.shape[1]}")
                n = a.shape[1]
        outs = [np.zeros((size, n)) for size in self.out_sizes]
        for start in range(0, n, self.chunk):
            stop = min(n, start + self.chunk)
            self._run(arrays, outs, start, stop)
        return outs

    def _run(self, arrays, outs, start, stop):
        m = stop - start
        w = np.empty((self.sz_w, m))
        for instr in self.program:
            kind = instr[0]
            if kind == "binary":
                _, o, fn, i0, i1 = instr
                fn(w[i0], w[i1], out=w[o])
            elif kind == "unary":
                _, o, fn, i0 = instr
                fn(w[i0], out=w[o])
            elif kind == "const":
                w[instr[1]].fill(instr[2])
            elif kind == "input":
                _, o, i, row = instr
                a = arrays[i]
                w[o] = a[row, 0] if a.shape[1] == 1 else a[row, start:stop]
            else:  # output
                _, i0, j, row = instr
                outs[j][row, start:stop] = w[i0]


# --------------------------------------------------------------------------------------------
# inputs: gains, region, laws
# --------------------------------------------------------------------------------------------

def _law_kx_flipped(e, V_r, K_x, K_y, K_th):
    """Deliberately wrong: eq (21) with the sign of K_x flipped (for tests and demonstrations)."""
    return kinematic_law(e, V_r, -K_x, K_y, K_th)


def _law_ky_without_vr(e, V_r, K_x, K_y, K_th):
    """Deliberately wrong: omega_c = omega_r + K_y e_y + v_r K_th sin e_th (the v_r factor of K_y dropped)."""
    paper = kinematic_law(e, V_r, K_x, K_y, K_th)
    return ca.vertcat(paper[0], V_r[1] + K_y * e[1] + V_r[0] * K_th * ca.sin(e[2]))


#: named kinematic laws: the paper's eq (21) and two deliberately wrong ones
LAWS: dict[str, Callable] = {
    "paper": kinematic_law,
    "kx_flipped": _law_kx_flipped,
    "ky_without_vr": _law_ky_without_vr,
}


def resolve_law(law) -> tuple[Callable, str]:
    """(law callable, name) from None, a name in :data:`LAWS` or a callable."""
    if law is None:
        return kinematic_law, "paper"
    if isinstance(law, str):
        if law not in LAWS:
            raise ValueError(f"law: expected one of {sorted(LAWS)}, got {law!r}")
        return LAWS[law], law
    if callable(law):
        for name, fn in LAWS.items():
            if fn is law:
                return fn, name
        return law, getattr(law, "__name__", "custom")
    raise ValueError(f"law: expected a name {sorted(LAWS)} or a callable law(e, V_r, K_x, K_y, K_th), got {law!r}")


def resolve_gains(gains=None) -> GainSet:
    """A :class:`GainSet` from None (the paper's), a name/path of a gain file, a GainSet or ModuleGains."""
    if gains is None:
        gains = "paper"
    if isinstance(gains, GainSet):
        return gains
    if isinstance(gains, ModuleGains):
        return GainSet(module=gains, source="ModuleGains")
    if isinstance(gains, (str, os.PathLike)):
        try:
            return load_gains(gains)
        except ParamError:
            if str(gains) == "paper":  # no gains/paper.toml: the defaults are the paper's values
                return GainSet(source="defaults (paper values)")
            raise
    raise ValueError(f"gains: expected a gain file, GainSet or ModuleGains, got {type(gains).__name__}")


def check_kinematic_gains(module: ModuleGains) -> None:
    """Refuse gains for which the Lyapunov conditions of eqs (19)-(21) cannot hold.

    Raises
    ------
    ParamError
        If K_x, K_y or K_th is not > 0 (named, with the value).
    """
    for name in ("K_x", "K_y", "K_th"):
        value = getattr(module, name)
        if not (math.isfinite(value) and value > 0):
            raise ParamError(f"{name} must be > 0 for the Lyapunov conditions of eqs (19)-(21) "
                             f"(W1 needs K_y > 0, eq (20) needs K_x > 0 and K_th > 0); got {name} = {value!r}")


def _positive_finite(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return value


@dataclass(frozen=True)
class OperatingRegion:
    """The operating region the conditions are checked over.

    Kinematic part: e_x, e_y in [-e_xy_max, e_xy_max] m, e_th in [-e_th_max, e_th_max] rad,
    v_r in [vr_min, vr_max] m/s, omega_r in [-omega_r_max, omega_r_max] rad/s. Sliding-mode
    part: velocity errors e_c in [-ec_v_max, ec_v_max] x [-ec_w_max, ec_w_max], surface
    integral z in [-z_max, z_max]^2, commanded accelerations |vdot_c| <= vdot_c_max,
    |omegadot_c| <= omegadot_c_max; module speeds V = V_c + e_c with V_c from the kinematic box.
    """

    e_xy_max: float = 2.0
    e_th_max: float = math.pi
    vr_min: float = 0.0
    vr_max: float = 5.0
    omega_r_max: float = 1.0
    ec_v_max: float = 1.0
    ec_w_max: float = 1.0
    z_max: float = 2.0
    vdot_c_max: float = 3.0
    omegadot_c_max: float = 3.0

    def __post_init__(self):
        for name in ("e_xy_max", "e_th_max", "vr_max", "omega_r_max", "ec_v_max", "ec_w_max", "z_max",
                     "vdot_c_max", "omegadot_c_max"):
            object.__setattr__(self, name, _positive_finite(f"region.{name}" if name != "vr_max" else "--vr-max",
                                                            getattr(self, name)))
        vr_min = float(self.vr_min)
        if not math.isfinite(vr_min) or vr_min > self.vr_max:
            raise ValueError(f"region.vr_min: expected a finite number <= vr_max ({self.vr_max}), got {self.vr_min!r}")
        object.__setattr__(self, "vr_min", vr_min)
        if self.e_th_max > math.pi:
            raise ValueError(f"region.e_th_max: expected <= pi, got {self.e_th_max!r}")

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of (e_x, e_y, e_th, v_r, omega_r)."""
        return np.array([-self.e_xy_max, -self.e_xy_max, -self.e_th_max, self.vr_min, -self.omega_r_max])

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of (e_x, e_y, e_th, v_r, omega_r)."""
        return np.array([self.e_xy_max, self.e_xy_max, self.e_th_max, self.vr_max, self.omega_r_max])

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(5, n) uniform samples of (e_x, e_y, e_th, v_r, omega_r)."""
        lo, hi = self.lower, self.upper
        return lo[:, None] + (hi - lo)[:, None] * rng.random((5, n))


# --------------------------------------------------------------------------------------------
# a. continuous time
# --------------------------------------------------------------------------------------------

_POINT_NAMES = ("e_x", "e_y", "e_th", "v_r", "omega_r")


def _point(x) -> dict[str, float]:
    return {k: float(v) for k, v in zip(_POINT_NAMES, np.asarray(x, dtype=float).ravel())}


@functools.lru_cache(maxsize=32)
def _w1_dot_evaluator(law) -> ColumnEvaluator:
    return ColumnEvaluator(derive.w1_dot_function(law))


def continuous_check(module: ModuleGains, region: OperatingRegion, law=None, *, n_samples: int = 10**6,
                     seed: int = 0, bins: int = 0) -> dict[str, Any]:
    """Sampled check of W1dot <= 0 (eq (19) along the derived eq (18) under ``law``).

    Parameters
    ----------
    module : ModuleGains
        Gains (K_x, K_y, K_th are used).
    region : OperatingRegion
    law : callable or str, optional
        Kinematic law (default eq (21)).
    n_samples : int
        Uniform random samples of (e, v_r, omega_r).
    seed : int
    bins : int
        If > 0, also return the max of W1dot binned on a ``bins x bins`` grid of (e_x, e_th)
        (for the region figure).

    Returns
    -------
    dict
        ``max_w1dot`` and ``where``, ``fraction_positive``, ``closed_form_max_abs_dev`` and
        ``closed_form_max_rel_dev`` (derived vs eq (20), absolute and relative to 1 + |eq (20)|;
        meaningful for eq (21)), ``n_samples``, ``seconds`` (and ``binned``).
    """
    fn, _ = resolve_law(law)
    evaluator = _w1_dot_evaluator(derive._law_key(fn))
    rng = np.random.default_rng(seed)
    k = module.kinematic
    t0 = time.perf_counter()
    best, best_at, positive, dev, dev_abs = -np.inf, None, 0, 0.0, 0.0
    binned = np.full((bins, bins), -np.inf) if bins else None
    block = 250_000
    for start in range(0, int(n_samples), block):
        n = min(block, int(n_samples) - start)
        x = region.sample(rng, n)
        w1_dot, eq20 = evaluator(x[:3], x[3:5], k)
        w1_dot, eq20 = w1_dot[0], eq20[0]
        i = int(np.argmax(w1_dot))
        if w1_dot[i] > best:
            best, best_at = float(w1_dot[i]), x[:, i].copy()
        positive += int(np.count_nonzero(w1_dot > W1DOT_TOL))
        dev = max(dev, float(np.max(np.abs(w1_dot - eq20) / (1.0 + np.abs(eq20)))))
        dev_abs = max(dev_abs, float(np.max(np.abs(w1_dot - eq20))))
        if bins:
            ix = np.clip(((x[0] + region.e_xy_max) / (2 * region.e_xy_max) * bins).astype(int), 0, bins - 1)
            it = np.clip(((x[2] + region.e_th_max) / (2 * region.e_th_max) * bins).astype(int), 0, bins - 1)
            np.maximum.at(binned, (it, ix), w1_dot)
    out = dict(max_w1dot=best, where=_point(best_at), fraction_positive=positive / int(n_samples),
               closed_form_max_abs_dev=dev_abs, closed_form_max_rel_dev=dev, n_samples=int(n_samples),
               seconds=time.perf_counter() - t0)
    if bins:
        out["binned"] = binned
    return out


@functools.lru_cache(maxsize=32)
def _adversarial_solver(law):
    x = ca.SX.sym("x", 5)
    k = ca.SX.sym("k", 3)
    e = derive.named_symbols("e_x", "e_y", "e_th")
    V_r = derive.named_symbols("v_r", "omega_r")
    w1_dot = derive.derived_w1_dot(e, V_r, k[0], k[1], k[2], law)
    w1_dot = ca.substitute(w1_dot, ca.vertcat(e, V_r), x)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 300,
            "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-10}
    solver = ca.nlpsol("w1dot_adversary", "ipopt", {"x": x, "p": k, "f": -w1_dot}, opts)
    value = ca.Function("w1_dot_x", [x, k], [w1_dot])
    return solver, value


def adversarial_search(module: ModuleGains, region: OperatingRegion, law=None, *, n_starts: int = 32,
                       seed: int = 0, extra_starts: Sequence[Sequence[float]] = ()) -> dict[str, Any]:
    """Maximise W1dot over the region with ipopt from many starts.

    Starts are uniform random points of the region plus ``extra_starts`` (e.g. the best
    sampled points). Returns the largest value found, where, and how many runs converged.
    """
    fn, _ = resolve_law(law)
    solver, value = _adversarial_solver(derive._law_key(fn))
    rng = np.random.default_rng(seed + 1)
    starts = list(region.sample(rng, int(n_starts)).T) + [np.asarray(s, float) for s in extra_starts]
    lo, hi = region.lower, region.upper
    t0 = time.perf_counter()
    best, best_at, converged = -np.inf, None, 0
    k = module.kinematic
    for x0 in starts:
        x0 = np.clip(x0, lo, hi)
        sol = solver(x0=x0, p=k, lbx=lo, ubx=hi)
        stats = solver.stats()
        converged += bool(stats.get("success", False))
        x = np.clip(np.array(sol["x"]).ravel(), lo, hi)
        f = float(value(x, k))
        if f > best:
            best, best_at = f, x
    return dict(max_w1dot=best, where=_point(best_at), n_starts=len(starts), n_converged=converged,
                seconds=time.perf_counter() - t0)


@functools.lru_cache(maxsize=32)
def _hessian_function(law):
    e = derive.named_symbols("e_x", "e_y", "e_th")
    V_r = derive.named_symbols("v_r", "omega_r")
    k = derive.named_symbols("K_x", "K_y", "K_th")
    w1_dot = derive.derived_w1_dot(e, V_r, k[0], k[1], k[2], law)
    H = ca.substitute(ca.hessian(w1_dot, e)[0], e, ca.DM.zeros(3))
    return ca.Function("w1_dot_hessian_at_0", [V_r, k], [H])


def definiteness_analysis(module: ModuleGains, region: OperatingRegion, law=None, *, sampled_max: float | None = None,
                          seed: int = 0, n_line: int = 20000) -> dict[str, Any]:
    """Is W1dot negative definite, only negative semi-definite, or indefinite over the region?

    Method: the exact Hessian of W1dot at e = 0 (``casadi.hessian``) for v_r across the region
    finds the directions in which the quadratic part vanishes; along each such direction W1dot
    is then sampled at finite amplitude (with random v_r, omega_r). If it is zero there to
    rounding, W1dot is zero on that whole line: negative *semi*-definite. ``sampled_max``
    (largest value found by the sampled / adversarial search) decides "indefinite".

    Returns
    -------
    dict
        ``definiteness`` ("negative definite", "negative semidefinite", "indefinite"),
        ``semidefinite`` (bool), ``null_directions`` (unit vectors in (e_x, e_y, e_th)),
        ``null_line_max_abs_w1dot``, ``hessian_eigenvalues`` (at v_r = the region's vr_max),
        ``extra_zero_set`` notes, and ``what_it_proves`` / ``what_it_does_not_prove`` texts.
    """
    fn, _ = resolve_law(law)
    hess = _hessian_function(derive._law_key(fn))
    k = module.kinematic
    vr_pos = max(region.vr_min, 0.0)
    vr_values = np.unique(np.clip(np.linspace(max(vr_pos, 1e-3 * region.vr_max), region.vr_max, 5), 1e-12, None))
    nulls: list[np.ndarray] = []
    eig_at_max = None
    for vr in vr_values:
        for w in (-region.omega_r_max, 0.0, region.omega_r_max):
            H = np.array(hess([vr, w], k))
            lam, vec = np.linalg.eigh(H)
            if vr == vr_values[-1] and w == 0.0:
                eig_at_max = lam
            scale = max(1.0, float(np.max(np.abs(lam))))
            for j in np.nonzero(np.abs(lam) <= 1e-9 * scale)[0]:
                n = vec[:, j] / np.linalg.norm(vec[:, j])
                n = n * np.sign(n[np.argmax(np.abs(n))])
                if not any(abs(abs(float(n @ m)) - 1) < 1e-6 for m in nulls):
                    nulls.append(n)
    evaluator = _w1_dot_evaluator(derive._law_key(fn))
    rng = np.random.default_rng(seed + 2)
    null_max = 0.0
    for n in nulls:
        amp = rng.uniform(-1, 1, n_line) * region.e_xy_max
        e = n[:, None] * amp[None, :]
        e[2] = np.clip(e[2], -region.e_th_max, region.e_th_max)
        V_r = np.vstack([rng.uniform(vr_pos, region.vr_max, n_line), rng.uniform(-1, 1, n_line) * region.omega_r_max])
        (w1_dot, _) = evaluator(e, V_r, k)
        null_max = max(null_max, float(np.max(np.abs(w1_dot))))
    scale = max(1.0, module.K_x * region.e_xy_max**2)
    if sampled_max is not None and sampled_max > W1DOT_TOL:
        definiteness = "indefinite"
    elif nulls and null_max <= 1e-12 * scale:
        definiteness = "negative semidefinite"
    elif nulls:
        definiteness = "undetermined (quadratic part degenerate, higher-order terms nonzero)"
    else:
        definiteness = "negative definite"
    # a second zero set of eq (20): sin^2 e_th = 0 also at e_th = +-pi, and at v_r = 0 every e_th
    extra = []
    if region.e_th_max >= math.pi - 1e-12:
        extra.append("W1dot (eq (20)) also vanishes on e_x = 0, e_th = pi for every e_y (sin^2 pi = 0): "
                     "there W1 = e_y^2/2 + 2/K_y, the largest heading error")
    if region.vr_min <= 0.0:
        extra.append("at v_r = 0 W1dot = -K_x e_x^2 vanishes on e_x = 0 for every (e_y, e_th)")
    proves = ("W1 is non-increasing along every closed-loop trajectory with V = V_c (ideal velocity tracking), so "
              "e = 0 is Lyapunov stable and the errors stay in the sublevel set {W1 <= W1(0)}; if W1(0) < 2/K_y the "
              "heading error stays below pi. With v_r, omega_r and their rates bounded, W1dot is uniformly continuous "
              "and Barbalat's lemma gives e_x -> 0 and v_r sin e_th -> 0.")
    not_proves = ("It does not prove e_y -> 0 (W1dot is zero for e_x = e_th = 0 and any e_y): that needs a further "
                  "Barbalat step on e_thdot with v_r bounded away from 0 (persistent excitation); nothing at all is "
                  "shown for v_r -> 0. It gives no convergence rate (no exponential stability), and it says nothing "
                  "about the loop at the control rate, with velocity tracking errors of the ASMC or with reverse "
                  "motion (v_r < 0 makes the sin^2 e_th term positive).")
    return dict(definiteness=definiteness, semidefinite=definiteness == "negative semidefinite",
                null_directions=[[float(v) for v in n] for n in nulls], null_line_max_abs_w1dot=null_max,
                hessian_eigenvalues_at_vr_max=None if eig_at_max is None else [float(v) for v in eig_at_max],
                extra_zero_set=extra, what_it_proves=proves, what_it_does_not_prove=not_proves)


# --------------------------------------------------------------------------------------------
# b. at the control rate
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def _sampled_step(law, substeps: int) -> ca.Function:
    e = derive.named_symbols("e_x", "e_y", "e_th")
    V_r = derive.named_symbols("v_r", "omega_r")
    k = derive.named_symbols("K_x", "K_y", "K_th")
    T = ca.SX.sym("T")
    dV = derive.named_symbols("dv", "domega")
    law = kinematic_law if law is None else law
    e_wrapped = ca.vertcat(e[0], e[1], wrap_angle(e[2]))
    V = law(e_wrapped, V_r, k[0], k[1], k[2]) + dV  # eq (21) at the sample, held over the period (ZOH)
    ode = derive.error_model_function()  # derived eq (18): ode(e, V, V_r)
    zoh = zoh_integrator_function(ode, substeps, "error_zoh")  # RK4 substeps, input held
    e_next = zoh(e, V, V_r, T)
    e_next = ca.vertcat(e_next[0], e_next[1], wrap_angle(e_next[2]))
    return ca.Function("sampled_error_step", [e, V_r, k, T, dV], [e_next], ["e", "V_r", "gains", "T", "dV"], ["e_next"])


def sampled_step_function(law=None, substeps: int = DEFAULT_SUBSTEPS) -> ca.Function:
    """``sampled_error_step(e[3], V_r[2], gains[3], T, dV[2]) -> e_next[3]``.

    One control period of the kinematic loop: V = V_c(e) of the law (eq (21) by default) plus
    a velocity tracking error ``dV``, held constant over ``T`` (zero-order hold); reference
    (v_r, omega_r) constant over the period; the derived error model eq (18) integrated with
    ``substeps`` RK4 steps (``module.zoh_integrator_function``). e_th is wrapped.
    """
    fn, _ = resolve_law(law)
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps: expected a positive integer, got {substeps!r}")
    return _sampled_step(derive._law_key(fn), int(substeps))


@functools.lru_cache(maxsize=32)
def _linearised_step(law, substeps: int) -> ca.Function:
    step = _sampled_step(law, substeps)
    e, V_r, k, T, dV = (ca.SX.sym("e", 3), ca.SX.sym("V_r", 2), ca.SX.sym("gains", 3), ca.SX.sym("T"), ca.SX.sym("dV", 2))
    e_next = step(e, V_r, k, T, dV)
    at0 = [ca.vertcat(e, dV), ca.DM.zeros(5)]
    A = ca.substitute(ca.jacobian(e_next, e), *at0)
    B = ca.substitute(ca.jacobian(e_next, dV), *at0)
    return ca.Function("linearised_error_step", [V_r, k, T], [A, B], ["V_r", "gains", "T"], ["A_d", "B_d"])


def linearised_step_function(law=None, substeps: int = DEFAULT_SUBSTEPS) -> ca.Function:
    """``linearised_error_step(V_r[2], gains[3], T) -> (A_d[3x3], B_d[3x2])``.

    Exact Jacobians (``casadi.jacobian``) of :func:`sampled_step_function` at e = 0, dV = 0:
    the discrete error dynamics e+ = A_d e + B_d dV about the reference motion.
    """
    fn, _ = resolve_law(law)
    return _linearised_step(derive._law_key(fn), int(substeps))


def discrete_transition_matrices(module: ModuleGains, rate_hz: float, vr, omega_r=0.0, law=None,
                                 substeps: int = DEFAULT_SUBSTEPS) -> np.ndarray:
    """A_d for each (v_r, omega_r) pair (broadcast), shape (N, 3, 3)."""
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    vr, omega_r = np.broadcast_arrays(np.atleast_1d(np.asarray(vr, float)), np.atleast_1d(np.asarray(omega_r, float)))
    fn, _ = resolve_law(law)
    ev = _lin_evaluator(derive._law_key(fn), int(substeps))
    A, _ = ev(np.vstack([vr.ravel(), omega_r.ravel()]), module.kinematic, [T])
    return A.T.reshape(-1, 3, 3).transpose(0, 2, 1)  # CasADi is column-major


@functools.lru_cache(maxsize=32)
def _lin_evaluator(law, substeps) -> ColumnEvaluator:
    return ColumnEvaluator(_linearised_step(law, substeps))


@functools.lru_cache(maxsize=32)
def _step_evaluator(law, substeps) -> ColumnEvaluator:
    return ColumnEvaluator(_sampled_step(law, substeps))


def spectral_radius(module: ModuleGains, rate_hz: float, vr, omega_r=0.0, law=None,
                    substeps: int = DEFAULT_SUBSTEPS) -> np.ndarray:
    """Spectral radius of the linearised one-period map for each (v_r, omega_r) (broadcast)."""
    A = discrete_transition_matrices(module, rate_hz, vr, omega_r, law, substeps)
    return np.max(np.abs(np.linalg.eigvals(A)), axis=1)


def analytic_straight_line_condition(module: ModuleGains, rate_hz: float) -> dict[str, Any]:
    """The analytic stability condition of the sampled loop about straight motion (omega_r = 0).

    Derivation (ZOH, ideal velocity tracking, linearised about e = 0, V = (v_r, 0)): the
    continuous error dynamics are edot = A e + B dV with A = [[0,0,0],[0,0,v_r],[0,0,0]]
    (nilpotent), B = -I on (v, omega); over one period e+ = (I + A T) e + (T I + A T^2/2) B V,
    V = V_c(e). With a = v_r T this is e_x+ = (1 - K_x T) e_x and (e_y, e_th)+ = M (e_y, e_th),
    M = [[1 - a^2 K_y/2, a - a^2 K_th/2], [-a K_y, 1 - a K_th]], characteristic polynomial
    z^2 - (2 - a K_th - a^2 K_y/2) z + (1 - a K_th + a^2 K_y/2). Jury: 1 - tr + det = a^2 K_y > 0,
    1 + tr + det = 4 - 2 a K_th > 0, det < 1 <=> a < 2 K_th / K_y; det > -1 can only fail for
    a > 4/(K_th + sqrt(K_th^2 - 4 K_y)) > 2/K_th, i.e. never first.

    Returns
    -------
    dict
        ``vr_bound_mps`` = min(2 K_th/K_y, 2/K_th) / T (0 if K_x T is outside (0, 2)),
        ``det_bound_mps`` (2 K_th/(K_y T)), ``trace_bound_mps`` (2/(K_th T)), ``K_x_T``,
        ``e_x_stable`` and the limiting condition.
    """
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    det_bound = 2 * module.K_th / (module.K_y * T)
    trace_bound = 2 / (module.K_th * T)
    ex_stable = 0.0 < module.K_x * T < 2.0
    bound = min(det_bound, trace_bound) if ex_stable else 0.0
    limiting = ("K_x T < 2 (e_x channel)" if not ex_stable else
                ("det < 1: v_r T < 2 K_th / K_y" if det_bound <= trace_bound else "1 + tr + det > 0: v_r T < 2 / K_th"))
    return dict(vr_bound_mps=bound, det_bound_mps=det_bound, trace_bound_mps=trace_bound, K_x_T=module.K_x * T,
                e_x_stable=ex_stable, limiting_condition=limiting, T_s=T,
                condition="0 < K_x T < 2 and 0 < v_r T < min(2 K_th / K_y, 2 / K_th)")


def analytic_spectral_radius_straight(module: ModuleGains, rate_hz: float, vr) -> np.ndarray:
    """Spectral radius from the analytic characteristic polynomial (omega_r = 0), for tests."""
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    out = []
    for v in np.atleast_1d(np.asarray(vr, float)):
        a = v * T
        roots = np.roots([1.0, -(2 - a * module.K_th - a**2 * module.K_y / 2), 1 - a * module.K_th + a**2 * module.K_y / 2])
        out.append(max(abs(1 - module.K_x * T), float(np.max(np.abs(roots)))))
    return np.array(out)


def max_stable_reference_speed(module: ModuleGains, rate_hz: float, omega_r_values=(0.0,), law=None, *,
                               v_upper: float | None = None, n_grid: int = 400,
                               substeps: int = DEFAULT_SUBSTEPS) -> dict[str, Any]:
    """Largest v_r such that the linearised sampled loop is asymptotically stable on (0, v_r].

    For each omega_r, a grid on (0, v_upper] finds the first v_r with spectral radius >= 1, and
    bisection refines it. The answer is the minimum over ``omega_r_values``.

    Returns
    -------
    dict
        ``max_stable_vr_mps``, ``is_lower_bound`` (stable on the whole scan),
        ``limiting_omega_r``, ``per_omega`` (list of dicts), ``v_upper``.
    """
    fn, _ = resolve_law(law)
    if v_upper is None:
        v_upper = max(2.0 * analytic_straight_line_condition(module, rate_hz)["vr_bound_mps"], 1.0)
    v_upper = _positive_finite("v_upper", v_upper)
    omegas = np.atleast_1d(np.asarray(omega_r_values, float))
    grid = np.linspace(v_upper / n_grid, v_upper, n_grid)
    per = []
    for w in omegas:
        rho = spectral_radius(module, rate_hz, grid, w, fn, substeps)
        bad = np.nonzero(rho >= 1.0 - RHO_TOL)[0]
        if bad.size == 0:
            per.append(dict(omega_r=float(w), max_stable_vr_mps=float(v_upper), is_lower_bound=True))
            continue
        i = int(bad[0])
        lo, hi = (0.0, grid[0]) if i == 0 else (grid[i - 1], grid[i])
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if spectral_radius(module, rate_hz, [mid], w, fn, substeps)[0] >= 1.0 - RHO_TOL:
                hi = mid
            else:
                lo = mid
            if hi - lo < 1e-10 * max(1.0, hi):
                break
        per.append(dict(omega_r=float(w), max_stable_vr_mps=float(lo), is_lower_bound=False))
    worst = min(per, key=lambda d: d["max_stable_vr_mps"])
    return dict(max_stable_vr_mps=worst["max_stable_vr_mps"], is_lower_bound=worst["is_lower_bound"],
                limiting_omega_r=worst["omega_r"], per_omega=per, v_upper=float(v_upper))


def stable_at_speeds(gains, rate_hz: float, vr_values, omega_r_values=0.0, law=None, *,
                     substeps: int = DEFAULT_SUBSTEPS) -> dict[str, Any]:
    """Is the sampled kinematic loop stable at the given module reference speeds?

    Parameters
    ----------
    gains : GainSet, ModuleGains, gain-file name/path or None (the paper's)
    rate_hz : float
        Control rate.
    vr_values : array-like
        Module reference speeds v_r (m/s), e.g. measured in a simulation.
    omega_r_values : float or array-like
        Matching reference yaw rates (broadcast against ``vr_values``), default 0 (straight).
    law : optional kinematic law (default eq (21)).

    Returns
    -------
    dict
        ``vr_mps``, ``omega_r_radps``, ``spectral_radius``, ``stable`` (per point),
        ``all_stable``, ``max_spectral_radius``, ``first_unstable_vr_mps`` (smallest unstable
        v_r given, or None), ``analytic_straight_bound_mps`` and the condition text.
    """
    gs = resolve_gains(gains)
    check_kinematic_gains(gs.module)
    vr, w = np.broadcast_arrays(np.atleast_1d(np.asarray(vr_values, float)), np.atleast_1d(np.asarray(omega_r_values, float)))
    if vr.size == 0 or not np.all(np.isfinite(vr)) or not np.all(np.isfinite(w)):
        raise ValueError("vr_values / omega_r_values: expected a non-empty array of finite numbers")
    rho = spectral_radius(gs.module, rate_hz, vr.ravel(), w.ravel(), law, substeps)
    stable = (rho < 1.0 - RHO_TOL) & (vr.ravel() > 0)
    unstable_v = vr.ravel()[~stable & (vr.ravel() > 0)]
    analytic = analytic_straight_line_condition(gs.module, rate_hz)
    return dict(rate_hz=float(rate_hz), vr_mps=vr.ravel().tolist(), omega_r_radps=w.ravel().tolist(),
                spectral_radius=rho.tolist(), stable=stable.tolist(), all_stable=bool(np.all(stable[vr.ravel() > 0])),
                max_spectral_radius=float(rho.max()),
                first_unstable_vr_mps=None if unstable_v.size == 0 else float(unstable_v.min()),
                analytic_straight_bound_mps=analytic["vr_bound_mps"], condition=analytic["condition"],
                note="v_r = 0 is marginal (eigenvalue 1) and is not counted as unstable")


@functools.lru_cache(maxsize=32)
def _w1_step(law, substeps) -> ca.Function:
    step = _sampled_step(law, substeps)
    e, V_r, k, T = ca.SX.sym("e", 3), ca.SX.sym("V_r", 2), ca.SX.sym("gains", 3), ca.SX.sym("T")
    e_next = step(e, V_r, k, T, ca.DM.zeros(2))
    return ca.Function("w1_step", [e, V_r, k, T], [lyapunov_W1(e, k[1]), lyapunov_W1(e_next, k[1])])  # eq (19)


def discrete_w1_step_check(module: ModuleGains, region: OperatingRegion, rate_hz: float, law=None, *,
                           n_samples: int = 200_000, seed: int = 0, substeps: int = DEFAULT_SUBSTEPS,
                           bins: int = 0) -> dict[str, Any]:
    """W1 change over one control period, sampled over the region (a diagnostic).

    At the control rate W1 is not a Lyapunov function of the sampled loop: on the e_y axis
    (where W1dot = 0) the held command turns the module and W1 grows by about
    W1 (v_r T)^4 K_y^2 / 4 per step. The check reports the largest increase, where, the
    largest relative increase and the fraction of samples where W1 grows.
    """
    fn, _ = resolve_law(law)
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    ev = ColumnEvaluator(_w1_step(derive._law_key(fn), int(substeps)))
    rng = np.random.default_rng(seed + 3)
    x = region.sample(rng, int(n_samples))
    w0, w1 = ev(x[:3], x[3:5], module.kinematic, [T])
    dW = (w1 - w0)[0]
    rel = dW / np.maximum(w0[0], 1e-12)
    i, j = int(np.argmax(dW)), int(np.argmax(rel))
    out = dict(max_increase=float(dW[i]), where=_point(x[:, i]), max_relative_increase=float(rel[j]),
               where_relative=_point(x[:, j]), fraction_increasing=float(np.mean(dW > 1e-12)),
               n_samples=int(n_samples))
    if bins:
        binned = np.full((bins, bins), -np.inf)
        iy = np.clip(((x[1] + region.e_xy_max) / (2 * region.e_xy_max) * bins).astype(int), 0, bins - 1)
        it = np.clip(((x[2] + region.e_th_max) / (2 * region.e_th_max) * bins).astype(int), 0, bins - 1)
        np.maximum.at(binned, (it, iy), rel)
        out["binned_relative"] = binned
    return out


@functools.lru_cache(maxsize=1)
def _w1_evaluator() -> ColumnEvaluator:
    e, K_y = ca.SX.sym("e", 3), ca.SX.sym("K_y")
    return ColumnEvaluator(ca.Function("W1", [e, K_y], [lyapunov_W1(e, K_y)]))  # eq (19)


def discrete_trajectory_check(module: ModuleGains, region: OperatingRegion, rate_hz: float, law=None, *,
                              n_starts: int = 2000, duration_s: float = 60.0, seed: int = 0,
                              substeps: int = DEFAULT_SUBSTEPS, vr_floor: float | None = None) -> dict[str, Any]:
    """Iterate the sampled-data loop from random initial errors of the region.

    Reference speeds are drawn from [max(vr_min, vr_floor), vr_max] (default floor 10 % of
    vr_max: with v_r near 0 nothing converges, as in continuous time), e and omega_r from the
    region; the loop is the one of :func:`sampled_step_function` (no velocity error). A run
    *fails* when W1 at the end exceeds W1 at the start (the continuous-time loop never does
    that: W1 is non-increasing there); it is *slow* when W1 did not shrink 10x.

    Returns
    -------
    dict
        ``fraction_failing``, ``min_failing_vr_mps`` (smallest v_r of a failing run, None if
        none), ``fraction_not_converging`` (W1 not shrunk 10x), ``max_w1_ratio`` and ``where``,
        ``max_final_error``, ``n_starts``, ``duration_s``, ``vr_range``.
    """
    fn, _ = resolve_law(law)
    T = 1.0 / _positive_finite("rate_hz", rate_hz)
    ev = _step_evaluator(derive._law_key(fn), int(substeps))
    rng = np.random.default_rng(seed + 4)
    x = region.sample(rng, int(n_starts))
    floor = 0.1 * region.vr_max if vr_floor is None else float(vr_floor)
    v_lo = min(max(region.vr_min, floor), region.vr_max)
    x[3] = rng.uniform(v_lo, region.vr_max, int(n_starts))
    e = x[:3].copy()
    k = module.kinematic
    w_fn = _w1_evaluator()
    (w_start,) = w_fn(e, [module.K_y])  # eq (19)
    n_steps = int(round(duration_s / T))
    zero = np.zeros(2)
    for _ in range(n_steps):
        (e,) = ev(e, x[3:5], k, [T], zero)
        e[~np.isfinite(e)] = 1e6
        np.clip(e, -1e6, 1e6, out=e)
    (w_end,) = w_fn(e, [module.K_y])
    ratio = (w_end / np.maximum(w_start, 1e-300))[0]
    failing = ratio > 1.0
    i = int(np.argmax(ratio))
    return dict(fraction_failing=float(np.mean(failing)),
                min_failing_vr_mps=float(x[3][failing].min()) if failing.any() else None,
                fraction_not_converging=float(np.mean(ratio > 0.1)), max_w1_ratio=float(ratio[i]), where=_point(x[:, i]),
                max_final_error=float(np.max(np.abs(e[:2]))), n_starts=int(n_starts), duration_s=float(duration_s),
                vr_range=[float(v_lo), region.vr_max])


# --------------------------------------------------------------------------------------------
# c. sliding mode
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _smc_function(mapping: str) -> ca.Function:
    ins, _, _, extra = derive.derived_l2_dot(mapping, with_mismatch=True)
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
    return ca.Function("plant_mismatch", [V, tau, nominal, plant], [d])  # eq (16), plant minus nominal


def smc_check(gains: GainSet, region: OperatingRegion, mapping: str = "model", *, n_samples: int = 200_000,
              seed: int = 0) -> dict[str, Any]:
    """Sliding-mode reaching condition and the model mismatch that gamma tolerates.

    On the nominal model with tau = tau_eq + tau_sw (eqs (25)-(27)) and an additive acceleration
    mismatch d (plant minus nominal acceleration), s_i sdot_i = D_i s_i (d_i - gamma sat(s_i)),
    so outside the boundary layer each channel reaches it iff |d_i| < gamma (D_i > 0). The tool
    computes, from the expressions, the smallest over samples of
    -(s_i sdot_i at d = 0) / |d(s_i sdot_i)/d d_i| outside the layer: the tolerated |d_i|.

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
    zero = np.zeros(2)
    s, s_dot, prod, dprod, D, tau = ev(V, V_c, Vdot_c, z, gv, mv, zero)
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
    _, _, prod_in, _, _, _ = ev(V, V_c, Vdot_c, z, gv, mv, d_in)
    ok = all(not outside[i].any() or float(prod_in[i][outside[i]].max()) < 0 for i in range(2))
    # and just above it with the worst sign the condition fails somewhere (the bound is tight)
    d_out = 1.02 * np.array(bounds)[:, None] * np.sign(s)
    _, _, prod_out, _, _, _ = ev(V, V_c, Vdot_c, z, gv, mv, d_out)
    over = [float(np.mean(prod_out[i][outside[i]] > 0)) if outside[i].any() else 0.0 for i in range(2)]
    # mismatch of the configured plant (mass, inertia, friction scales) for the same torques
    plant_ev = ColumnEvaluator(_plant_mismatch_function())
    (d_plant,) = plant_ev(V, tau, mv, gains.plant_model.to_vector())
    _, _, prod_plant, _, _, _ = ev(V, V_c, Vdot_c, z, gv, mv, d_plant)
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


# --------------------------------------------------------------------------------------------
# everything together
# --------------------------------------------------------------------------------------------


@dataclass
class VerificationResult:
    """Result of :func:`verify` (see :meth:`to_dict` for the JSON layout)."""

    gains: GainSet
    law: str
    mapping: str
    rate_hz: float
    region: OperatingRegion
    continuous: dict
    adversarial: dict
    definiteness: dict
    discrete: dict
    smc: dict
    violations: list[dict]
    warnings: list[str]
    timings_s: dict
    figure_data: dict = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        return not self.violations

    @property
    def continuous_max_w1dot(self) -> float:
        return max(self.continuous["max_w1dot"], self.adversarial["max_w1dot"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the keys of ``vrs verify --json``)."""
        cont_best = self.adversarial if self.adversarial["max_w1dot"] >= self.continuous["max_w1dot"] else self.continuous
        disc = self.discrete
        return _jsonable(dict(
            gains_source=self.gains.source, module_gains=self.gains.module.to_dict(), law=self.law,
            mapping=self.mapping, region=asdict(self.region),
            continuous_max_w1dot=self.continuous_max_w1dot,
            continuous_max_w1dot_at=cont_best["where"],
            continuous_sampled_max_w1dot=self.continuous["max_w1dot"],
            continuous_samples=self.continuous["n_samples"],
            continuous_fraction_positive=self.continuous["fraction_positive"],
            adversarial_max_w1dot=self.adversarial["max_w1dot"],
            adversarial_max_w1dot_at=self.adversarial["where"],
            adversarial_starts=self.adversarial["n_starts"], adversarial_converged=self.adversarial["n_converged"],
            closed_form_max_abs_dev=self.continuous["closed_form_max_abs_dev"],
            closed_form_max_rel_dev=self.continuous["closed_form_max_rel_dev"],
            closed_form_note="largest deviation of the derived W1dot from eq (20) over the continuous samples "
                             "(absolute, and relative to 1 + |eq (20)|); eq (20) holds for the law eq (21) only",
            semidefinite=self.definiteness["semidefinite"], definiteness=self.definiteness["definiteness"],
            null_directions=self.definiteness["null_directions"],
            null_line_max_abs_w1dot=self.definiteness["null_line_max_abs_w1dot"],
            semidefinite_extra_zero_sets=self.definiteness["extra_zero_set"],
            what_it_proves=self.definiteness["what_it_proves"],
            what_it_does_not_prove=self.definiteness["what_it_does_not_prove"],
            discrete_rate_hz=self.rate_hz,
            discrete_max_stable_vr_mps=disc["max_stable"]["max_stable_vr_mps"],
            discrete_max_stable_vr_is_lower_bound=disc["max_stable"]["is_lower_bound"],
            discrete_limiting_omega_r=disc["max_stable"]["limiting_omega_r"],
            discrete_max_stable_vr_straight_mps=disc["straight"]["max_stable_vr_mps"],
            discrete_analytic_straight_vr_bound_mps=disc["analytic"]["vr_bound_mps"],
            discrete_analytic_condition=disc["analytic"]["condition"],
            discrete_analytic_limiting=disc["analytic"]["limiting_condition"],
            discrete_max_spectral_radius_in_region=disc["region_max_rho"],
            discrete_max_spectral_radius_at=disc["region_max_rho_at"],
            discrete_spectral_radius_curve=disc["curve"],
            discrete_w1_step=disc["w1_step"], discrete_trajectories=disc["trajectories"],
            discrete_trajectory_min_failing_vr_mps=(disc["trajectories"] or {}).get("min_failing_vr_mps"),
            discrete_substeps=disc["substeps"],
            smc_max_mismatch=self.smc["max_mismatch"],
            smc_max_mismatch_per_channel=self.smc["max_mismatch_per_channel"],
            smc=self.smc,
            violations=self.violations, warnings=self.warnings, ok=self.ok, timings_s=self.timings_s,
        ))

    def summary(self) -> str:
        """Short human-readable summary."""
        d = self.to_dict()
        r = self.region
        lines = [
            f"vrs verify: gains {self.gains.source} (K_x {self.gains.module.K_x:g}, K_y {self.gains.module.K_y:g}, "
            f"K_th {self.gains.module.K_th:g}), law {self.law}, rate {self.rate_hz:g} Hz",
            f"  region: |e_x|,|e_y| <= {r.e_xy_max:g} m, |e_th| <= {r.e_th_max:.4g} rad, v_r in [{r.vr_min:g}, "
            f"{r.vr_max:g}] m/s, |omega_r| <= {r.omega_r_max:g} rad/s",
            f"  continuous: max W1dot = {d['continuous_max_w1dot']:.3g} ({d['continuous_samples']} samples + "
            f"{d['adversarial_starts']} ipopt starts) at {_fmt_point(d['continuous_max_w1dot_at'])}",
            f"  derived W1dot vs eq (20): max abs. deviation {d['closed_form_max_abs_dev']:.2g}"
            + ("" if self.law == "paper" else " (eq (20) is for the law eq (21): a large value is expected)"),
            f"  definiteness: {d['definiteness']}"
            + (f" (W1dot = 0 along {', '.join(_fmt_dir(n) for n in d['null_directions'])})" if d["null_directions"] else ""),
            f"  at {self.rate_hz:g} Hz: stable for v_r < {d['discrete_max_stable_vr_mps']:.4g} m/s over |omega_r| <= "
            f"{r.omega_r_max:g} (limiting omega_r {d['discrete_limiting_omega_r']:+.3g}); straight: "
            f"{d['discrete_max_stable_vr_straight_mps']:.4g} m/s, analytic {d['discrete_analytic_straight_vr_bound_mps']:.4g}"
            f" m/s ({d['discrete_analytic_limiting']})",
            f"  max spectral radius in region: {d['discrete_max_spectral_radius_in_region']:.6g}; W1 per step grows on "
            f"{100 * d['discrete_w1_step']['fraction_increasing']:.2g} % of samples (max rel. "
            f"{d['discrete_w1_step']['max_relative_increase']:.3g})",
            f"  sliding mode ({self.mapping}): max s^T sdot = {self.smc['nominal_max_s_sdot']:.3g}; gamma = "
            f"{self.smc['gamma']:g} tolerates |d_v| < {self.smc['max_mismatch_per_channel'][0]:.4g} m/s^2, |d_omega| < "
            f"{self.smc['max_mismatch_per_channel'][1]:.4g} rad/s^2; configured plant: |d| up to "
            f"{self.smc['plant']['max_abs_mismatch'][0]:.3g}, {self.smc['plant']['max_abs_mismatch'][1]:.3g}",
        ]
        if self.violations:
            lines.append(f"  VIOLATIONS ({len(self.violations)}):")
            lines += [f"    - [{v['check']}] {v['message']}" for v in self.violations]
        else:
            lines.append("  no violations")
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def _fmt_point(p: Mapping[str, float]) -> str:
    return "(" + ", ".join(f"{k} {v:+.3g}" for k, v in p.items()) + ")"


def _fmt_dir(n) -> str:
    names = ("e_x", "e_y", "e_th")
    parts = [f"{c:+.3g} {names[i]}" for i, c in enumerate(n) if abs(c) > 1e-9]
    return "[" + " ".join(parts) + "]"


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def verify(gains=None, *, rate_hz: float = 10.0, region: OperatingRegion | None = None, law=None,
           mapping: str = "model", n_samples: int = 10**6, n_starts: int = 64, seed: int = 0,
           substeps: int = DEFAULT_SUBSTEPS, n_omega: int = 9, trajectories: bool = True,
           figure_bins: int = 60) -> VerificationResult:
    """Check the paper's stability claims for a gain set over an operating region.

    Parameters
    ----------
    gains : GainSet, ModuleGains, gain-file name/path or None
        Default the paper's gains (``gains/paper.toml``).
    rate_hz : float
        Control rate for the sampled-data checks (> 0).
    region : OperatingRegion, optional
        Default ``OperatingRegion(vr_max=gains.pursuit.v_max)``.
    law : str or callable, optional
        Kinematic law hook ``law(e, V_r, K_x, K_y, K_th) -> V_c`` or a name of :data:`LAWS`;
        default eq (21).
    mapping : str
        Switching-term mapping of eq (26) (``smc.MAPPINGS``).
    n_samples : int
        Continuous-time samples (>= 10^6 for the published check).
    n_starts : int
        Random ipopt starts (the 8 best samples are added).
    seed, substeps, n_omega, trajectories, figure_bins
        Sampling seed; RK4 substeps per period; omega_r grid size of the discrete scan;
        whether to iterate sampled trajectories; resolution of the figure's binned maps.

    Returns
    -------
    VerificationResult

    Raises
    ------
    ParamError, ValueError
        Non-positive K_x, K_y or K_th; bad rate, region or mapping.
    """
    gs = resolve_gains(gains)
    check_kinematic_gains(gs.module)
    rate_hz = _positive_finite("--rate", rate_hz)
    if mapping not in MAPPINGS:
        raise ValueError(f"mapping: expected one of {MAPPINGS}, got {mapping!r}")
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError(f"n_samples: expected a positive integer, got {n_samples!r}")
    region = OperatingRegion(vr_max=gs.pursuit.v_max) if region is None else region
    fn, law_name = resolve_law(law)
    g = gs.module
    timings: dict[str, float] = {}
    violations: list[dict] = []
    warnings: list[str] = []

    t = time.perf_counter()
    cont = continuous_check(g, region, fn, n_samples=n_samples, seed=seed, bins=figure_bins)
    timings["continuous_samples"] = time.perf_counter() - t
    t = time.perf_counter()
    extra = [[cont["where"][k] for k in _POINT_NAMES]]
    adv = adversarial_search(g, region, fn, n_starts=n_starts, seed=seed, extra_starts=extra)
    timings["adversarial"] = time.perf_counter() - t
    best = max(cont["max_w1dot"], adv["max_w1dot"])
    t = time.perf_counter()
    definite = definiteness_analysis(g, region, fn, sampled_max=best, seed=seed)
    timings["definiteness"] = time.perf_counter() - t
    if best > W1DOT_TOL:
        where = adv["where"] if adv["max_w1dot"] >= cont["max_w1dot"] else cont["where"]
        violations.append(dict(check="continuous_w1dot", value=best, where=where,
                               message=f"W1dot reaches {best:.4g} > 0 at {_fmt_point(where)} "
                                       f"({100 * cont['fraction_positive']:.3g} % of samples positive)"))
    if law_name == "paper" and cont["closed_form_max_rel_dev"] > DEV_TOL:
        violations.append(dict(check="closed_form", value=cont["closed_form_max_abs_dev"],
                               message=f"derived W1dot differs from eq (20) by {cont['closed_form_max_abs_dev']:.3g}"))

    t = time.perf_counter()
    analytic = analytic_straight_line_condition(g, rate_hz)
    omegas = np.linspace(-region.omega_r_max, region.omega_r_max, n_omega if n_omega % 2 else n_omega + 1)
    v_upper = max(2.0 * region.vr_max, 1.5 * analytic["vr_bound_mps"], 1.0)
    max_stable = max_stable_reference_speed(g, rate_hz, omegas, fn, v_upper=v_upper, substeps=substeps)
    straight = max_stable_reference_speed(g, rate_hz, [0.0], fn, v_upper=v_upper, substeps=substeps)
    vr_grid = np.linspace(max(region.vr_min, 0.0), v_upper, 161)
    vr_grid = vr_grid[vr_grid > 0]
    rho_map = np.vstack([spectral_radius(g, rate_hz, vr_grid, w, fn, substeps) for w in omegas])
    in_region = (vr_grid <= region.vr_max) & (vr_grid >= region.vr_min)
    region_rho = rho_map[:, in_region]
    # the region's own end points matter (the boundary may sit exactly at vr_max)
    rho_end = spectral_radius(g, rate_hz, np.full(omegas.shape, region.vr_max), omegas, fn, substeps)
    i_w, i_v = np.unravel_index(int(np.argmax(region_rho)), region_rho.shape) if region_rho.size else (0, 0)
    region_max_rho = float(region_rho[i_w, i_v]) if region_rho.size else 0.0
    region_max_at = dict(v_r=float(vr_grid[in_region][i_v]) if region_rho.size else None, omega_r=float(omegas[i_w]))
    if float(rho_end.max()) >= region_max_rho:
        region_max_rho = float(rho_end.max())
        region_max_at = dict(v_r=region.vr_max, omega_r=float(omegas[int(np.argmax(rho_end))]))
    w1_step = discrete_w1_step_check(g, region, rate_hz, fn, n_samples=200_000, seed=seed, substeps=substeps,
                                     bins=figure_bins)
    traj = (discrete_trajectory_check(g, region, rate_hz, fn, seed=seed, substeps=substeps) if trajectories else None)
    timings["discrete"] = time.perf_counter() - t
    curve_rows = [0, len(omegas) // 2, len(omegas) - 1]
    discrete = dict(
        analytic=analytic, max_stable=max_stable, straight=straight, region_max_rho=region_max_rho,
        region_max_rho_at=region_max_at, substeps=int(substeps),
        curve=dict(vr_mps=vr_grid[::4].tolist(), omega_r_radps=[float(omegas[i]) for i in curve_rows],
                   spectral_radius=[rho_map[i, ::4].tolist() for i in curve_rows]),
        w1_step={k: v for k, v in w1_step.items() if k != "binned_relative"}, trajectories=traj,
    )
    if region_max_rho >= 1.0 - RHO_TOL:
        violations.append(dict(
            check="discrete_stability", value=region_max_rho, where=region_max_at,
            message=(f"at {rate_hz:g} Hz the linearised sampled loop is not asymptotically stable in the region: "
                     f"spectral radius {region_max_rho:.6g} at v_r {region_max_at['v_r']:.4g} m/s, omega_r "
                     f"{region_max_at['omega_r']:+.3g} rad/s; stable only for v_r < "
                     f"{max_stable['max_stable_vr_mps']:.4g} m/s (region up to {region.vr_max:g})")))
    if traj is not None and traj["fraction_failing"] > 0:
        violations.append(dict(
            check="discrete_trajectories", value=traj["fraction_failing"], where=traj["where"],
            message=(f"at {rate_hz:g} Hz {100 * traj['fraction_failing']:.3g} % of sampled-data runs from the region end "
                     f"with W1 larger than at the start after {traj['duration_s']:g} s (worst W1 ratio "
                     f"{traj['max_w1_ratio']:.3g} from {_fmt_point(traj['where'])}); failing runs from v_r = "
                     f"{traj['min_failing_vr_mps']:.3g} m/s up")))
    elif traj is not None and traj["fraction_not_converging"] > 0:
        warnings.append(f"sampled-data trajectories: {100 * traj['fraction_not_converging']:.3g} % of runs from the region "
                        f"did not shrink W1 by 10x in {traj['duration_s']:g} s (max W1 ratio {traj['max_w1_ratio']:.3g})")
    if w1_step["fraction_increasing"] > 0:
        warnings.append("W1 is not a Lyapunov function of the sampled loop: it grows over one period on "
                        f"{100 * w1_step['fraction_increasing']:.3g} % of samples (largest relative growth "
                        f"{w1_step['max_relative_increase']:.3g} at {_fmt_point(w1_step['where_relative'])}); stability at "
                        "the rate is decided by the spectral radius of the linearised one-period map")

    t = time.perf_counter()
    smc = smc_check(gs, region, mapping, seed=seed)
    timings["smc"] = time.perf_counter() - t
    for i, ch in enumerate(("v", "omega")):
        value = smc["nominal_max_channel_outside_layer"][i]
        if value is not None and value >= 0:
            violations.append(dict(check="smc_reaching", value=value,
                                   message=f"s_{ch} sdot_{ch} reaches {value:.4g} >= 0 outside the boundary layer on the "
                                           f"nominal model (mapping {mapping!r})"))
    if smc["nominal_max_s_sdot"] > 1e-9:
        violations.append(dict(check="smc_l2dot", value=smc["nominal_max_s_sdot"],
                               message=f"s^T sdot reaches {smc['nominal_max_s_sdot']:.4g} > 0 on the nominal model "
                                       f"(mapping {mapping!r})"))
    for i, ch in enumerate(("d_v [m/s^2]", "d_omega [rad/s^2]")):
        if not smc["plant"]["within_tolerance"][i]:
            warnings.append(f"configured plant mismatch {ch} up to {smc['plant']['max_abs_mismatch'][i]:.3g} exceeds what "
                            f"gamma tolerates ({smc['max_mismatch_per_channel'][i]:.3g}): reaching fails on "
                            f"{100 * smc['plant']['fraction_reaching_fails'][i]:.3g} % of samples outside the layer")
    if smc["torque_saturated_fraction"] > 0:
        warnings.append(f"{100 * smc['torque_saturated_fraction']:.3g} % of the sliding-mode samples need |tau| > tau_max "
                        "(the reaching analysis assumes unsaturated torques)")
    timings["total"] = sum(timings.values())
    figure_data = dict(w1dot_binned=cont.get("binned"), w1_step_binned=w1_step.get("binned_relative"),
                       vr_grid=vr_grid, omegas=omegas, rho_map=rho_map)
    return VerificationResult(gains=gs, law=law_name, mapping=mapping, rate_hz=rate_hz, region=region,
                              continuous={k: v for k, v in cont.items() if k != "binned"}, adversarial=adv,
                              definiteness=definite, discrete=discrete, smc=smc, violations=violations,
                              warnings=warnings, timings_s=timings, figure_data=figure_data)


# --------------------------------------------------------------------------------------------
# REPORT.md section (called by vrs_symbolic.report)
# --------------------------------------------------------------------------------------------


def scenario_speed_stability(result, *, max_points: int = 50_000) -> dict[str, Any] | None:
    """:func:`stable_at_speeds` on the module references (v_r, omega_r) logged by a simulation.

    ``result`` is a :class:`vrs_symbolic.sim.SimResult`; every control instant of every module
    is one point (subsampled evenly to at most ``max_points``). Returns None without modules.
    """
    modules = getattr(result, "modules", None)
    if modules is None or "V_r" not in modules.logs:
        return None
    V_r = np.asarray(modules.logs["V_r"])[: modules.k_end]
    v, w = V_r[:, :, 0].ravel(), V_r[:, :, 1].ravel()
    keep = np.isfinite(v) & np.isfinite(w)
    v, w = v[keep], w[keep]
    if v.size == 0:
        return None
    if v.size > max_points:
        idx = np.linspace(0, v.size - 1, max_points).astype(int)
        v, w = v[idx], w[idx]
    rate = float(result.scenario.control_rate_hz)
    s = stable_at_speeds(result.gains, rate, v, w)
    stable = np.asarray(s["stable"])
    moving = v > 0
    bound = max_stable_reference_speed(result.gains.module, rate, [0.0, float(np.max(np.abs(w)))])
    rho = np.asarray(s["spectral_radius"])
    return dict(rate_hz=rate, vr_max_mps=float(v.max()), vr_p95_mps=float(np.percentile(v, 95)),
                omega_r_max_radps=float(np.max(np.abs(w))), fraction_unstable=float(np.mean(~stable[moving]))
                if moving.any() else 0.0,
                max_spectral_radius=float(rho[moving].max()) if moving.any() else float(rho.max()),
                all_stable=s["all_stable"], analytic_straight_bound_mps=s["analytic_straight_bound_mps"],
                max_stable_vr_mps=bound["max_stable_vr_mps"], n_points=int(v.size),
                diverged=bool(getattr(result, "diverged", False)))


def report_section(results: Mapping[str, Any], gains=None, **verify_options) -> str:
    """Markdown for REPORT.md: the verifier's answers for the paper's gains and scenarios.

    Parameters
    ----------
    results : mapping
        ``{scenario name: (SimResult, metrics)}`` as :func:`vrs_symbolic.report.run_scenarios`
        returns it.
    gains : optional gain set (default the paper's).
    **verify_options
        Passed to :func:`verify` (e.g. ``n_samples``).
    """
    gs = resolve_gains(gains)
    res = verify(gs, **verify_options)
    d = res.to_dict()
    m = gs.module
    lines = [
        f"Gains `{display_path(gs.source)}`: K_x = {m.K_x:g}, K_y = {m.K_y:g}, K_th = {m.K_th:g}; region |e_x|, |e_y| <= "
        f"{res.region.e_xy_max:g} m, |e_th| <= pi, v_r in [{res.region.vr_min:g}, {res.region.vr_max:g}] m/s, "
        f"|omega_r| <= {res.region.omega_r_max:g} rad/s (`vrs verify`).",
        "",
        f"- **Continuous time.** W1dot <= 0 on {d['continuous_samples']} samples and {d['adversarial_starts']} ipopt "
        f"starts (largest value {d['continuous_max_w1dot']:.2g}); the derived W1dot equals eq (20) to "
        f"{d['closed_form_max_abs_dev']:.1g}. It is only negative **semi**-definite (zero on e_x = e_th = 0 for any "
        "e_y): W1 bounds the errors and gives e_x -> 0, but e_y -> 0 needs a Barbalat argument with v_r bounded "
        "away from 0; the paper's 'negative definite' is not what the algebra shows.",
        f"- **At the control rate** (ZOH, ideal velocity tracking): the linearised loop about straight motion is "
        f"stable iff {d['discrete_analytic_condition']}; the tool agrees (straight: "
        f"{d['discrete_max_stable_vr_straight_mps']:.4g} m/s vs analytic {d['discrete_analytic_straight_vr_bound_mps']:.4g}"
        f" m/s at {res.rate_hz:g} Hz; {d['discrete_max_stable_vr_mps']:.4g} m/s when |omega_r| <= "
        f"{res.region.omega_r_max:g} rad/s). With the paper's gains at 10 Hz, v_r = 5 m/s is exactly the boundary.",
    ]
    traj = d.get("discrete_trajectories") or {}
    if traj.get("min_failing_vr_mps") is not None:
        lines.append(f"- **Nonlinear sampled loop.** From initial errors up to {res.region.e_xy_max:g} m, "
                     f"{100 * traj['fraction_failing']:.3g} % of sampled-data runs do not converge (bounded erratic "
                     f"motion: the yaw-rate command v_r K_y e_y is not rate-limited), the lowest reference speed among "
                     f"them {traj['min_failing_vr_mps']:.3g} m/s: at {res.rate_hz:g} Hz the region of attraction "
                     "shrinks well below the linear bound.")
    lines.append(f"- **Sliding mode.** s^T sdot < 0 outside the boundary layer on the nominal model; gamma = "
                 f"{m.gamma:g} tolerates an acceleration mismatch |d_i| < {d['smc_max_mismatch']:.3g} per channel; "
                 f"the configured plant differs by up to {res.smc['plant']['max_abs_mismatch'][0]:.3g} m/s^2 and "
                 f"{res.smc['plant']['max_abs_mismatch'][1]:.3g} rad/s^2 over the sampled set.")
    rows = []
    for name, value in results.items():
        result = value[0] if isinstance(value, (tuple, list)) else value
        info = scenario_speed_stability(result)
        if info is None:
            continue
        rows.append((name, info))
    if rows:
        lines += ["", "Module reference speeds measured in the simulations, checked at each scenario's control rate "
                  "(`verify.stable_at_speeds` on every module and control instant):", "",
                  "| scenario | rate Hz | max v_r m/s | 95 % v_r m/s | max abs omega_r rad/s | stable bound m/s | "
                  "share of instants unstable | max spectral radius (v_r > 0) | simulation diverged |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for name, i in rows:
            lines.append(f"| {name} | {i['rate_hz']:g} | {i['vr_max_mps']:.3g} | {i['vr_p95_mps']:.3g} | "
                         f"{i['omega_r_max_radps']:.3g} | {i['max_stable_vr_mps']:.3g} | {100 * i['fraction_unstable']:.3g} % | "
                         f"{i['max_spectral_radius']:.4g} | {'yes' if i['diverged'] else 'no'} |")
        answers = []
        for fig, key in (("Fig. 9", "fig9"), ("Fig. 10", "fig10")):
            info = dict(rows).get(key)
            if info is None:
                continue
            verdict = "yes" if info["all_stable"] else "no"
            answers.append(f"{fig} at {info['rate_hz']:g} Hz: **{verdict}** (module v_r up to {info['vr_max_mps']:.3g} "
                           f"m/s, stable below {info['max_stable_vr_mps']:.3g} m/s; "
                           f"{100 * info['fraction_unstable']:.3g} % of instants outside)")
        if answers:
            lines += ["", "Are the paper's gains stable at the module reference speeds? " + "; ".join(answers) + "."]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# figure
# --------------------------------------------------------------------------------------------


def write_region_figure(result: VerificationResult, path: str | os.PathLike) -> Path:
    """Four panels over the operating region, written atomically as PNG (matplotlib Agg).

    (a) max sampled W1dot over (e_x, e_th); (b) spectral radius vs v_r at the control rate;
    (c) largest relative W1 growth per step over (e_y, e_th); (d) stability map in (v_r, omega_r).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    r, fd, d = result.region, result.figure_data, result.to_dict()
    fig = Figure(figsize=(12, 9), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2)
    ext_x = [-r.e_xy_max, r.e_xy_max, -r.e_th_max, r.e_th_max]
    ax = axes[0, 0]
    wb = fd.get("w1dot_binned")
    if wb is not None:
        im = ax.imshow(np.where(np.isfinite(wb), wb, np.nan), origin="lower", aspect="auto", extent=ext_x, cmap="viridis")
        fig.colorbar(im, ax=ax, label="max sampled W1dot")
    at = d["continuous_max_w1dot_at"]
    ax.plot([at["e_x"]], [at["e_th"]], "r*", ms=12, label=f"max {d['continuous_max_w1dot']:.2g}")
    ax.set(xlabel="e_x [m]", ylabel="e_th [rad]", title=f"(a) W1dot, law {result.law} ({d['definiteness']})")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[0, 1]
    for i, w in enumerate(fd["omegas"]):
        if i in (0, len(fd["omegas"]) // 2, len(fd["omegas"]) - 1):
            ax.plot(fd["vr_grid"], fd["rho_map"][i], label=f"omega_r = {w:+.2g} rad/s")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axvline(d["discrete_analytic_straight_vr_bound_mps"], color="C3", ls="--",
               label=f"analytic straight bound {d['discrete_analytic_straight_vr_bound_mps']:.3g} m/s")
    ax.axvspan(r.vr_min, r.vr_max, color="0.9", zorder=0, label="region v_r")
    rho_lo, rho_hi = float(np.min(fd["rho_map"])), float(np.max(fd["rho_map"]))
    ax.set(xlabel="v_r [m/s]", ylabel="spectral radius", title=f"(b) linearised sampled loop at {result.rate_hz:g} Hz",
           ylim=(max(0.0, rho_lo - 0.02), min(2.0, max(1.05, rho_hi + 0.02))))
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    sb = fd.get("w1_step_binned")
    if sb is not None:
        im = ax.imshow(np.where(np.isfinite(sb), sb, np.nan), origin="lower", aspect="auto",
                       extent=[-r.e_xy_max, r.e_xy_max, -r.e_th_max, r.e_th_max], cmap="magma")
        fig.colorbar(im, ax=ax, label="max relative W1 change per step")
    ax.set(xlabel="e_y [m]", ylabel="e_th [rad]", title=f"(c) W1(k+1)/W1(k) - 1 at {result.rate_hz:g} Hz")
    ax = axes[1, 1]
    V, W = np.meshgrid(fd["vr_grid"], fd["omegas"])
    from matplotlib.colors import TwoSlopeNorm

    hi = max(1.05, min(2.0, rho_hi))
    lo = min(0.95, rho_lo)
    levels = np.unique(np.concatenate([np.linspace(lo, 1.0, 11), np.linspace(1.0, hi, 11)]))
    cs = ax.contourf(V, W, np.clip(fd["rho_map"], lo, hi), levels=levels, cmap="coolwarm",
                     norm=TwoSlopeNorm(vmin=lo, vcenter=1.0, vmax=hi))
    ax.contour(V, W, fd["rho_map"], levels=[1.0], colors="k")
    fig.colorbar(cs, ax=ax, label="spectral radius", format="%.2f")
    ax.add_patch(__import__("matplotlib.patches", fromlist=["Rectangle"]).Rectangle(
        (r.vr_min, -r.omega_r_max), r.vr_max - r.vr_min, 2 * r.omega_r_max, fill=False, ec="g", lw=2, label="region"))
    ax.set(xlabel="v_r [m/s]", ylabel="omega_r [rad/s]",
           title=f"(d) stable where < 1: v_r < {d['discrete_max_stable_vr_mps']:.3g} m/s over the region")
    ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"vrs verify: {result.gains.source}, K = ({result.gains.module.K_x:g}, {result.gains.module.K_y:g}, "
                 f"{result.gains.module.K_th:g}), {'OK' if result.ok else f'{len(result.violations)} violation(s)'}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd_tmp, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
    os.close(fd_tmp)
    try:
        fig.savefig(tmp, dpi=110, format="png")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs verify``."""
    parser.add_argument("--gains", default="paper", metavar="FILE", help="gain file or name (default: paper)")
    parser.add_argument("--rate", type=float, default=10.0, metavar="HZ", help="control rate in Hz (default 10)")
    parser.add_argument("--vr-max", type=float, default=None, metavar="V",
                        help="largest module reference speed of the region, m/s (default: the gain set's v_max)")
    parser.add_argument("--vr-min", type=float, default=0.0, metavar="V", help="smallest reference speed, m/s (default 0)")
    parser.add_argument("--omega-max", type=float, default=1.0, metavar="W", help="largest |omega_r|, rad/s (default 1)")
    parser.add_argument("--e-max", type=float, default=2.0, metavar="E", help="largest |e_x|, |e_y|, m (default 2)")
    parser.add_argument("--samples", type=int, default=10**6, metavar="N", help="continuous-time samples (default 10^6)")
    parser.add_argument("--starts", type=int, default=64, metavar="N", help="random ipopt starts (default 64)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--substeps", type=int, default=DEFAULT_SUBSTEPS, help="RK4 substeps per control period")
    parser.add_argument("--law", default="paper", choices=sorted(LAWS),
                        help="kinematic law: paper eq (21), or a deliberately wrong one for demonstration")
    parser.add_argument("--mapping", default="model", choices=list(MAPPINGS), help="switching-term mapping of eq (26)")
    parser.add_argument("--json", default=None, metavar="FILE", help="write the results as JSON")
    parser.add_argument("--figure", default=None, metavar="FILE",
                        help="write the region figure (PNG); default: next to --json, FILE.png")
    parser.add_argument("--no-figure", action="store_true", help="do not write the figure")


def run(args) -> int:
    """Run ``vrs verify``: 0 when no violation is found, 1 otherwise."""
    rate = _positive_finite("--rate", args.rate)
    gs = resolve_gains(args.gains)
    vr_max = gs.pursuit.v_max if args.vr_max is None else _positive_finite("--vr-max", args.vr_max)
    if args.samples < 1:
        raise ValueError(f"--samples: expected a positive integer, got {args.samples}")
    if args.starts < 0:
        raise ValueError(f"--starts: expected a non-negative integer, got {args.starts}")
    region = OperatingRegion(e_xy_max=_positive_finite("--e-max", args.e_max), vr_min=args.vr_min, vr_max=vr_max,
                             omega_r_max=_positive_finite("--omega-max", args.omega_max))
    result = verify(gs, rate_hz=rate, region=region, law=args.law, mapping=args.mapping, n_samples=args.samples,
                    n_starts=args.starts, seed=args.seed, substeps=args.substeps)
    print(result.summary())
    if args.json:
        atomic_write_text(args.json, json.dumps(result.to_dict(), indent=2, allow_nan=False) + "\n")
        print(f"  wrote {args.json}")
    figure = args.figure or (str(Path(args.json).with_suffix(".png")) if args.json else None)
    if figure and not args.no_figure:
        write_region_figure(result, figure)
        print(f"  wrote {figure}")
    return 0 if result.ok else 1
