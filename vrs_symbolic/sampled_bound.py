"""The analytic stability bound of the sampled kinematic loop about straight motion (a closed form).

:func:`analytic_straight_line_condition` is the bound on the module reference speed below which
the one-period error map of the kinematic loop (zero-order hold, ideal velocity tracking) is
stable about straight motion. It sits below the verifier, which checks it against the sampled
map (:mod:`vrs_symbolic.verify.discrete` re-exports it), and below the slot-schedule planner,
which plans the module speeds under it (:func:`vrs_symbolic.schedule.planner.certified_module_speed`):
numbers only, no CasADi, no file I/O, so that the planner does not import the verifier (issue 22).
"""

from __future__ import annotations

import math
from typing import Any

from vrs_symbolic.param_blocks import ModuleGains

__all__ = ["analytic_straight_line_condition"]


def _positive_finite(name: str, value) -> float:
    """``value`` as a float, or ValueError naming ``name`` unless it is finite and > 0."""
    try:
        value = float(value)
    except OverflowError:  # an integer beyond a double
        raise ValueError(f"{name}: expected a finite number > 0, got an integer of {len(str(value))} digits") from None
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r:.60}") from None
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return value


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
