"""The coordinated-motion loop: module references, module controllers and plants, N modules.

One control period of all N modules is the casadi Function ``formation_step``: the
``module_reference`` Function mapped over the modules (eqs (1)-(14)), the ``module_step``
controller mapped (eqs (17)-(27)), and the plant ``module_ode`` (eqs (15)-(16), plant
parameters) integrated over the period with the torques held, RK4 at the plant rate, mapped.
It is compiled once per (N, substeps, readings) and called once per control period.

``module_loop="python"`` evaluates the same three Functions module by module from a Python
loop instead (the benchmark's reference, and the hook for a foreign ``module_step`` such as
the generated C).

``controller`` chooses the module controller: ``"vrs_asmc"`` (default, the paper's eq (21) +
ASMC, ``ctrl_state`` of 7) or ``"individual_pid"`` (the Fig. 11 baseline of ref. [4],
reconstructed in :mod:`vrs_symbolic.symbolic.baseline`: PID steering to the desired point, the
same ASMC below it, ``ctrl_state`` of 12, and one more ``formation_step`` input ``pid[3]``
appended after ``dt``). Both run mapped and compiled, or from the Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from vrs_symbolic.params import AdmittanceParams, ModelParams, ModuleGains
from vrs_symbolic.sim.compiled import FastFunction, prepare
from vrs_symbolic.symbolic.baseline import (BEARING_BLEND_M, BaselinePidGains, baseline_module_step_function,
                                            check_controller, ctrl_state_size)
from vrs_symbolic.symbolic.controller import module_step_function
from vrs_symbolic.symbolic.frames import module_reference_function
from vrs_symbolic.symbolic.module import module_ode_function, zoh_integrator_function

V_HOLD = 1e-3  # below this reference speed th_r is held (atan2(0, 0) undefined), m/s
MODULE_LOOPS = ("map", "python")
LOG_FIELDS = {"q_r": 3, "V_r": 2, "e": 3, "V_c": 2, "s": 2, "tau": 2, "tau_cmd": 2}


@lru_cache(maxsize=None)
def module_functions(omega_r: str, resolution: str, mapping: str, substeps: int, sign_width: float | None = None,
                     controller: str = "vrs_asmc", bearing_blend_m: float = BEARING_BLEND_M):
    """The three per-module Functions (reference, controller, plant over one period).

    ``controller="individual_pid"``: the controller is ``baseline_module_step`` (one more input,
    ``pid[3]``, after ``dt``; ``bearing_blend_m`` is its d_0); otherwise ``module_step``.
    """
    ref = module_reference_function(omega_r)
    if check_controller(controller) == "individual_pid":
        ctrl = baseline_module_step_function(resolution, mapping, sign_width, bearing_blend_m)
    else:
        ctrl = module_step_function(resolution, mapping, sign_width)
    plant = zoh_integrator_function(module_ode_function(), substeps, "plant_step")
    return ref, ctrl, plant


@lru_cache(maxsize=None)
def formation_step_function(n_modules: int, omega_r: str = "vrs", resolution: str = "exact", mapping: str = "model",
                            substeps: int = 100, sign_width: float | None = None, *, controller: str = "vrs_asmc",
                            bearing_blend_m: float = BEARING_BLEND_M) -> ca.Function:
    """``formation_step``: one control period of N modules, all state explicit.

    Inputs: ``X[5xN]`` plant states (x, y, th, v, omega), ``C[7xN]`` controller states,
    ``R[2xN]`` reference states (held th_r, admittance v_a), ``q_F[3]``, ``V_F[2]``,
    ``force[2xN]`` (F_ext, phi), ``noise[2xN]`` (added to the measured v, omega),
    ``slots[2xN]``, ``gains[8]``, ``model[13]`` (nominal, for the controller),
    ``plant[13xN]`` (plant parameters of each module; a single column is broadcast),
    ``admittance[2]``, ``dt``.
    Outputs: ``X_next``, ``C_next``, ``R_next`` and the log of this period
    ``q_r[3xN]``, ``V_r[2xN]``, ``e[3xN]``, ``V_c[2xN]``, ``s[2xN]``, ``tau[2xN]``, ``tau_cmd[2xN]``.

    ``controller="individual_pid"`` (the ref. [4] baseline): ``C`` is ``12xN`` and a last input
    ``pid[3]`` (BaselinePidGains) follows ``dt``; everything else is the same.
    """
    N = int(n_modules)
    baseline = check_controller(controller) == "individual_pid"
    ref, ctrl, plant = (module_functions(omega_r, resolution, mapping, substeps, sign_width, controller, bearing_blend_m)
                        if baseline else module_functions(omega_r, resolution, mapping, substeps, sign_width))
    refN, ctrlN, plantN = ref.map(N), ctrl.map(N), plant.map(N)
    X, C, R = ca.MX.sym("X", 5, N), ca.MX.sym("C", ctrl_state_size(controller), N), ca.MX.sym("R", 2, N)
    q_F, V_F = ca.MX.sym("q_F", 3), ca.MX.sym("V_F", 2)
    force, noise, slots = ca.MX.sym("force", 2, N), ca.MX.sym("noise", 2, N), ca.MX.sym("slots", 2, N)
    gains, model = ca.MX.sym("gains", ModuleGains.size()), ca.MX.sym("model", ModelParams.size())
    plant_p, adm, dt = ca.MX.sym("plant", ModelParams.size(), N), ca.MX.sym("admittance", AdmittanceParams.size()), ca.MX.sym("dt")
    q_r, V_r, R_next = refN(q_F, V_F, slots, force, R, adm, dt, V_HOLD)
    V_meas = X[3:5, :] + noise
    extra_in, extra_names = [], []
    if baseline:
        pid = ca.MX.sym("pid", BaselinePidGains.size())
        extra_in, extra_names = [pid], ["pid"]
    tau, C_next, V_c, e, s, tau_cmd = ctrlN(X[0:3, :], V_meas, q_r, V_r, C, gains, model, dt, *extra_in)
    X_next = plantN(X, tau, plant_p, dt)
    return ca.Function(
        f"formation_step_pid_n{N}" if baseline else f"formation_step_n{N}",
        [X, C, R, q_F, V_F, force, noise, slots, gains, model, plant_p, adm, dt, *extra_in],
        [X_next, C_next, R_next, q_r, V_r, e, V_c, s, tau, tau_cmd],
        ["X", "C", "R", "q_F", "V_F", "force", "noise", "slots", "gains", "model", "plant", "admittance", "dt",
         *extra_names],
        ["X_next", "C_next", "R_next", *LOG_FIELDS],
    )


def plant_parameters(plant: ModelParams, resistance_scale, K: int, N: int) -> np.ndarray:
    """(K, N, 13) plant parameter vectors: ``plant`` with each module's resistance (force and
    moment) multiplied by ``resistance_scale[k, i]`` over control period k."""
    scale = np.asarray(resistance_scale, float)
    if scale.shape != (K, N) or not np.all(np.isfinite(scale)) or np.any(scale < 0):
        raise ValueError(f"resistance_scale: expected finite values >= 0 of shape ({K}, {N}), got shape {scale.shape}")
    out = np.tile(plant.to_vector(), (K, N, 1))
    rows = [ModelParams.layout().index(n) for n in ("mu_roll", "mu_turn", "c_v", "c_w")]
    out[:, :, rows] *= scale[:, :, None]
    return out


@dataclass
class ModuleTrajectory:
    """Module log at the control instants: arrays shaped (K, N, dim)."""

    X: np.ndarray  # (K, N, 5) plant state at t_k
    logs: dict[str, np.ndarray]  # name -> (K, N, dim), the commands and references of step k
    diverged: bool
    k_end: int  # number of control steps simulated
    C: np.ndarray | None = None  # (K, N, n_ctrl) controller state at t_k, before step k (smc.py's layout)

    @property
    def position_error(self) -> np.ndarray:
        """(K, N) |p_i - p_i^d| at t_k, m."""
        return np.hypot(*(self.X[:, :, :2] - self.logs["q_r"][:, :, :2]).transpose(2, 0, 1))

    @property
    def speed_error(self) -> np.ndarray:
        """(K, N) v_i - v_r,i at t_k, m/s."""
        return self.X[:, :, 3] - self.logs["V_r"][:, :, 0]


def simulate_modules(vrs_pose, vrs_velocity, slots, X0, *, gains: ModuleGains, model: ModelParams, plant: ModelParams,
                     admittance: AdmittanceParams, dt: float, substeps: int, omega_r: str = "vrs",
                     resolution: str = "exact", mapping: str = "model", noise=None, force=None,
                     th_r0=None, divergence_bound_m: float = 50.0, module_loop: str = "map", backend: str = "compiled",
                     module_step=None, resistance_scale=None, controller: str = "vrs_asmc",
                     pid_gains: BaselinePidGains | None = None,
                     bearing_blend_m: float = BEARING_BLEND_M) -> ModuleTrajectory:
    """Simulate N modules tracking the VRS motion given at the control instants.

    Parameters
    ----------
    vrs_pose : (K, 3) VRS pose q_F at t_k
    vrs_velocity : (K, 2) VRS (v_F, omega_F) commanded over step k
    slots : (2, N) slots (l_i, th_iF)
    X0 : (N, 5) initial module states (x, y, th, v, omega)
    noise : (K, N, 2) or None; added to the measured (v, omega) the controller sees
    force : (K, N, 2) or None; measured coupling force (F_ext, phi) for the admittance eq (9)
    th_r0 : (N,) initial held reference headings (default: the VRS heading)
    module_loop : "map" (one mapped, compiled Function per period) or "python"
    module_step : a callable with the signature of ``module_step`` replacing the casadi
        controller (only with ``module_loop="python"``), e.g. the generated C.
    resistance_scale : (K, N) or None; multiplies each module's plant resistance (force and
        moment) over control period k, e.g. a stick-slip ground (piecewise-constant random).
    controller : one of ``CONTROLLERS``: "vrs_asmc" (the paper's, default) or "individual_pid"
        (the Fig. 11 baseline of ref. [4], reconstructed; ``pid_gains`` default to the paper's
        k_p = 0.56, k_i = 0.098, k_d = 0.005, ``bearing_blend_m`` is its d_0). The trajectory
        and logs have the same layout for both.
    """
    if module_loop not in MODULE_LOOPS:
        raise ValueError(f"module_loop: expected one of {MODULE_LOOPS}, got {module_loop!r}")
    check_controller(controller)
    baseline = controller == "individual_pid"
    if module_step is not None and module_loop != "python":
        raise ValueError("module_step: a replacement controller needs module_loop='python'")
    if module_step is not None and baseline:
        raise ValueError("module_step: a replacement controller has module_step's signature; "
                         "it cannot stand in for controller='individual_pid'")
    if pid_gains is not None and not baseline:
        raise ValueError("pid_gains: only for controller='individual_pid'")
    pid_vec = (pid_gains or BaselinePidGains()).to_vector()
    blend = bearing_blend_m if baseline else BEARING_BLEND_M
    vrs_pose = np.asarray(vrs_pose, float)
    vrs_velocity = np.asarray(vrs_velocity, float)
    slots = np.asarray(slots, float)
    K, N = len(vrs_pose), slots.shape[1]
    X0 = np.asarray(X0, float)
    if X0.shape != (N, 5):
        raise ValueError(f"X0: expected shape ({N}, 5) for {N} modules, got {X0.shape}")
    noise = np.zeros((K, N, 2)) if noise is None else np.asarray(noise, float)
    force = np.zeros((K, N, 2)) if force is None else np.asarray(force, float)
    X = X0.T.copy()  # (5, N)
    C = np.zeros((ctrl_state_size(controller), N))
    R = np.zeros((2, N))
    R[0] = vrs_pose[0, 2] if th_r0 is None else np.asarray(th_r0, float)
    X_log = np.full((K, N, 5), np.nan)
    C_log = np.full((K, N, C.shape[0]), np.nan)
    logs = {k: np.full((K, N, d), np.nan) for k, d in LOG_FIELDS.items()}
    names = list(LOG_FIELDS)
    diverged = False
    k_end = K
    vecs = dict(gains=gains.to_vector(), model=model.to_vector(), adm=admittance.to_vector())
    plant_cols = np.tile(plant.to_vector()[:, None], (1, N))  # (13, N)
    plant_steps = None if resistance_scale is None else plant_parameters(plant, resistance_scale, K, N)

    def plant_at(k):
        return plant_cols if plant_steps is None else plant_steps[k].T

    if module_loop == "map":
        if baseline:
            step = formation_step_function(N, omega_r, resolution, mapping, substeps, controller=controller,
                                           bearing_blend_m=blend)
        else:
            step = formation_step_function(N, omega_r, resolution, mapping, substeps)
        f = FastFunction(prepare(step, backend))
        for i, v in ((7, slots), (8, vecs["gains"]), (9, vecs["model"]), (10, plant_cols), (11, vecs["adm"]), (12, dt)):
            f.set(i, v)
        if baseline:
            f.set(13, pid_vec)

        def period(k, X, C, R):
            if resistance_scale is not None:
                f.set(10, plant_at(k))
            out = f(X, C, R, vrs_pose[k], vrs_velocity[k], force[k].T, noise[k].T)
            shaped = [o.reshape((-1, N), order="F") for o in out]
            return shaped[0].copy(), shaped[1].copy(), shaped[2].copy(), shaped[3:]
    else:
        fns = (module_functions(omega_r, resolution, mapping, substeps, None, controller, blend) if baseline
               else module_functions(omega_r, resolution, mapping, substeps))
        ref_f, ctrl_f, plant_f = (FastFunction(prepare(fn, backend)) for fn in fns)
        ref_f.set(5, vecs["adm"]); ref_f.set(6, dt); ref_f.set(7, V_HOLD)
        plant_f.set(3, dt)
        if module_step is None:
            ctrl_f.set(5, vecs["gains"]); ctrl_f.set(6, vecs["model"]); ctrl_f.set(7, dt)
            if baseline:
                ctrl_f.set(8, pid_vec)

        def period(k, X, C, R):
            Xn, Cn, Rn = np.empty_like(X), np.empty_like(C), np.empty_like(R)
            log = [np.empty((d, N)) for d in LOG_FIELDS.values()]
            plant_k = plant_at(k)
            for i in range(N):
                q_r, V_r, r_next = (o.copy() for o in ref_f(vrs_pose[k], vrs_velocity[k], slots[:, i], force[k, i], R[:, i]))
                V_meas = X[3:5, i] + noise[k, i]
                if module_step is None:
                    tau, c_next, V_c, e, s, tau_cmd = (o.copy() for o in ctrl_f(X[0:3, i], V_meas, q_r, V_r, C[:, i]))
                else:
                    tau, c_next, V_c, e, s, tau_cmd = (np.asarray(o, float).ravel() for o in module_step(
                        X[0:3, i], V_meas, q_r, V_r, C[:, i], vecs["gains"], vecs["model"], dt))
                Xn[:, i] = plant_f(X[:, i], tau, plant_k[:, i])[0]
                Cn[:, i], Rn[:, i] = c_next, r_next
                for j, val in enumerate((q_r, V_r, e, V_c, s, tau, tau_cmd)):
                    log[j][:, i] = val
            return Xn, Cn, Rn, log

    for k in range(K):
        X_log[k], C_log[k] = X.T, C.T
        X_next, C, R, log = period(k, X, C, R)
        for name, val in zip(names, log):
            logs[name][k] = val.T
        pos_err = np.hypot(X[0] - logs["q_r"][k, :, 0], X[1] - logs["q_r"][k, :, 1])
        if not np.all(np.isfinite(X_next)) or np.max(pos_err) > divergence_bound_m:
            diverged, k_end = True, k + 1
            break
        X = X_next
    X_log, logs = X_log[:k_end], {k: v[:k_end] for k, v in logs.items()}
    return ModuleTrajectory(X_log, logs, diverged, k_end, C_log[:k_end])
