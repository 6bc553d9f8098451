"""The kinematic layer alone: a run's references tracked by an ideal torque layer.

Each module's velocity is the V_c of eq (21) that its own ``module_step`` commands at every
control instant, held over the period (:func:`vrs_symbolic.symbolic.module.velocity_hold_step_function`),
with exact sensing. What is left is the sampled kinematic loop's error at the control rate: the
error a torque layer approaches when it tracks V_c perfectly, whatever plant it drives. The
controller is the same compiled ``module_step`` the simulator runs (its V_c output); only the
dynamics of eq (16) are taken away.
"""

from __future__ import annotations

import numpy as np

from vrs_symbolic.sim import law_options
from vrs_symbolic.sim.compiled import prepare
from vrs_symbolic.sim.modules import LoopParameters, position_error
from vrs_symbolic.symbolic.controllers import STEP_OUTPUTS, LawOptions
from vrs_symbolic.symbolic.layouts import PLANT_STATE
from vrs_symbolic.symbolic.module import velocity_hold_step_function

__all__ = ["ideal_velocity_tracking", "ideal_velocity_tracking_of"]

_Q, _V = PLANT_STATE.slice("q"), PLANT_STATE.slice("V")


def ideal_velocity_tracking(q_r, V_r, X0, C0, options: LawOptions, parameters: LoopParameters, *, dt: float,
                            substeps: int = 20) -> np.ndarray:
    """Position error (K, N) of modules whose velocity equals their commanded V_c (eq (21)).

    Parameters
    ----------
    q_r, V_r : (K, N, 3), (K, N, 2) array_like
        The module references at the control instants (``ModuleTrajectory.logs["q_r"]``, ``["V_r"]``).
    X0 : (N, 5) array_like
        Initial plant states (pose and velocity).
    C0 : (N, n_ctrl) array_like
        Initial controller states (the layout of ``options``' controller).
    options : LawOptions
        The law whose ``module_step`` commands V_c.
    parameters : LoopParameters
        Its gains and nominal model (the plant's numbers are not used: there is no plant dynamics).
    dt : float
        Control period, s (> 0).
    substeps : int
        RK4 steps of the held-velocity kinematics per period.

    Returns
    -------
    ndarray
        (K, N) |p_i - p_i^d| at t_k, m.
    """
    if not isinstance(options, LawOptions):
        raise TypeError(f"options: expected a LawOptions, got {type(options).__name__}")
    if not isinstance(parameters, LoopParameters):
        raise TypeError(f"parameters: expected a LoopParameters, got {type(parameters).__name__}")
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a finite control period > 0 s, got {dt!r}")
    q_r, V_r = np.asarray(q_r, float), np.asarray(V_r, float)
    if q_r.ndim != 3 or q_r.shape[2] != 3:
        raise ValueError(f"q_r: expected shape (K, N, 3), got {q_r.shape}")
    K, N = q_r.shape[:2]
    if V_r.shape != (K, N, 2):
        raise ValueError(f"V_r: expected shape {(K, N, 2)} (as q_r), got {V_r.shape}")
    X = np.array(X0, float)
    C = np.array(C0, float)
    if X.shape != (N, PLANT_STATE.size):
        raise ValueError(f"X0: expected shape {(N, PLANT_STATE.size)}, got {X.shape}")
    ctrl_fn = options.controller_function()
    if C.shape != (N, ctrl_fn.size1_in(4)):
        raise ValueError(f"C0: expected shape {(N, ctrl_fn.size1_in(4))}, got {C.shape}")
    for name, a in (("q_r", q_r), ("V_r", V_r), ("X0", X), ("C0", C)):
        if not np.isfinite(a).all():
            raise ValueError(f"{name}: expected finite values, got NaN or inf")
    ctrl = prepare(ctrl_fn.map(N), "compiled")
    hold = prepare(velocity_hold_step_function(substeps).map(N), "compiled")
    gains, model = parameters.controller_vector(options), parameters.model.to_vector()
    i_vc, i_c = STEP_OUTPUTS.index("V_c"), STEP_OUTPUTS.index("ctrl_state_next")
    err = np.full((K, N), np.nan)
    for k in range(K):
        err[k] = position_error(X, q_r[k])
        out = ctrl(X[:, _Q].T, X[:, _V].T, q_r[k].T, V_r[k].T, C.T, gains, model, dt)
        V_c, C = np.array(out[i_vc]).T, np.array(out[i_c]).T
        if not (np.isfinite(V_c).all() and np.isfinite(C).all()):
            break  # the kinematic loop itself diverged: the rest stays NaN
        X[:, _Q] = np.array(hold(X[:, _Q].T, V_c.T, dt)).T
        X[:, _V] = V_c
    return err


def ideal_velocity_tracking_of(result) -> np.ndarray:
    """:func:`ideal_velocity_tracking` on the references of an unlinked simulated run (a SimResult).

    A linked run's references depend on the measured link forces of its own modules (eqs (9)-(10)),
    so they are not the ideal run's: refused.
    """
    mods = getattr(result, "modules", None)
    if mods is None:
        raise ValueError("result: expected a run with a formation (its module references), got a VRS-only run")
    if mods.links is not None:
        raise ValueError("result: the references of a linked run depend on its link forces; "
                         "simulate it with links=False for the kinematic layer alone")
    plan = getattr(result, "plan", None)  # the law that ran; a result put together by hand: rebuilt
    options = plan.law_options if plan is not None else law_options(result.scenario, result.gains)
    return ideal_velocity_tracking(mods.logs["q_r"], mods.logs["V_r"], mods.X[0], mods.C[0], options,
                                   LoopParameters.from_gain_set(result.gains), dt=result.scenario.dt)
