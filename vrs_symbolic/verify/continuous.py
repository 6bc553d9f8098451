"""Checks in continuous time: W1dot <= 0 along the derived error model under the law.

W1dot is eq (19)'s gradient times the derived eq (18) under the kinematic law
(``w1_dot_function``). :func:`continuous_check` samples it over the
operating region (>= 10^6 samples for the published check) and compares it with eq (20);
:func:`adversarial_search` maximises it with ipopt from many starts;
:func:`definiteness_analysis` decides whether it is negative definite, only negative
*semi*-definite (zero on e_x = 0, e_th = 0 for every e_y, as for eq (21)) or indefinite.
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any, Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.symbolic import derivations
from vrs_symbolic.interrupts import deferred_signals
from vrs_symbolic.params import ModuleGains
from vrs_symbolic.verify.evaluator import ColumnEvaluator
from vrs_symbolic.verify.inputs import OperatingRegion, named_point, resolve_law

__all__ = ["W1DOT_TOL", "DEV_TOL", "continuous_check", "adversarial_search", "definiteness_analysis"]

W1DOT_TOL = 1e-9  # W1dot above this counts as a violation (abs units of W1 per second)
DEV_TOL = 1e-9  # relative tolerance of the derived W1dot vs eq (20)


@functools.lru_cache(maxsize=32)
def _w1_dot_evaluator(law) -> ColumnEvaluator:
    return ColumnEvaluator(derivations.w1_dot_function(law))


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
        ``closed_form_max_rel_dev`` (derived vs eq (20), absolute and relative to 1 + abs(eq (20));
        meaningful for eq (21)), ``n_samples``, ``seconds`` (and ``binned``).
    """
    fn, _ = resolve_law(law)
    evaluator = _w1_dot_evaluator(derivations.law_key(fn))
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
    out = dict(max_w1dot=best, where=named_point(best_at), fraction_positive=positive / int(n_samples),
               closed_form_max_abs_dev=dev_abs, closed_form_max_rel_dev=dev, n_samples=int(n_samples),
               seconds=time.perf_counter() - t0)
    if bins:
        out["binned"] = binned
    return out


@functools.lru_cache(maxsize=32)
def _adversarial_solver(law):
    x = ca.SX.sym("x", 5)
    k = ca.SX.sym("k", 3)
    e = derivations.named_symbols("e_x", "e_y", "e_th")
    V_r = derivations.named_symbols("v_r", "omega_r")
    w1_dot = derivations.derived_w1_dot(e, V_r, k[0], k[1], k[2], law)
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
    solver, value = _adversarial_solver(derivations.law_key(fn))
    rng = np.random.default_rng(seed + 1)
    starts = list(region.sample(rng, int(n_starts)).T) + [np.asarray(s, float) for s in extra_starts]
    lo, hi = region.lower, region.upper
    t0 = time.perf_counter()
    best, best_at, converged = -np.inf, None, 0
    k = module.kinematic
    for x0 in starts:
        x0 = np.clip(x0, lo, hi)
        with deferred_signals():  # casadi would swallow a Ctrl-C or SIGTERM inside ipopt and run on
            sol = solver(x0=x0, p=k, lbx=lo, ubx=hi)
        stats = solver.stats()
        converged += bool(stats.get("success", False))
        x = np.clip(np.array(sol["x"]).ravel(), lo, hi)
        f = float(value(x, k))
        if f > best:
            best, best_at = f, x
    return dict(max_w1dot=best, where=named_point(best_at), n_starts=len(starts), n_converged=converged,
                seconds=time.perf_counter() - t0)


@functools.lru_cache(maxsize=32)
def _hessian_function(law):
    e = derivations.named_symbols("e_x", "e_y", "e_th")
    V_r = derivations.named_symbols("v_r", "omega_r")
    k = derivations.named_symbols("K_x", "K_y", "K_th")
    w1_dot = derivations.derived_w1_dot(e, V_r, k[0], k[1], k[2], law)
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
    hess = _hessian_function(derivations.law_key(fn))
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
    evaluator = _w1_dot_evaluator(derivations.law_key(fn))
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


