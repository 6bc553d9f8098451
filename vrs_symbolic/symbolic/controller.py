"""The module controller: kinematic law eq (21) cascaded with the ASMC eqs (22)-(27)."""

from __future__ import annotations

import casadi as ca

from vrs_symbolic.param_blocks import ModelParams, ModuleGains, RateAwareGains, RateAwareOptions, RobustGains, RobustOptions
from vrs_symbolic.symbolic._util import sym, unpack
from vrs_symbolic.symbolic.backstepping import kinematic_law, pose_error, rate_aware_kinematic_law
from vrs_symbolic.symbolic.layouts import ASMC_STATE, asmc_state_layout
from vrs_symbolic.symbolic.smc import asmc_step_expressions


def module_step_function(resolution="exact", mapping="model", sign_width=None,
                         rate_aware: RateAwareOptions | None = None,
                         robust: RobustOptions | None = None) -> ca.Function:
    """``module_step``: one control period of one module's controller, all state explicit.

    Inputs: ``q[3]`` measured pose, ``V[2]`` measured (v, omega), ``q_r[3]``, ``V_r[2]``
    (reference from ``module_reference``), ``ctrl_state[7]`` (see :mod:`.smc`),
    ``gains[8]`` (ModuleGains), ``model[13]`` (nominal ModelParams), ``dt`` (control period).
    Outputs: ``tau[2]`` (N m, saturated), ``ctrl_state_next[7]``, ``V_c[2]``, ``e[3]``
    (eq (17) error as printed: e_th = th_r - th, not wrapped; the law uses only its sin and
    cos), ``s[2]`` (eq (22)), ``tau_cmd[2]`` (before saturation).

    ``rate_aware``: the switches of the rate-aware kinematic layer; with any of them on,
    ``gains`` is the ModuleGains vector followed by the RateAwareGains vector
    (``gains[8 + 5]``). None or all off: the paper's law, exactly.

    ``robust``: the switches of the robust torque layer (:mod:`.smc`); with any of them on,
    ``gains`` ends with the RobustGains vector and ``ctrl_state`` has the layout
    ``asmc_state_layout(robust)``. None or all off: the paper's law, the same graph.
    """
    ra_on = rate_aware is not None and rate_aware.kinematic
    rb_on = robust is not None and robust.any
    n_module = ModuleGains.size() + (RateAwareGains.size() if ra_on else 0)
    n_gains = n_module + (RobustGains.size() if rb_on else 0)
    q, V, q_r, V_r = sym("q", 3), sym("V", 2), sym("q_r", 3), sym("V_r", 2)
    cs, gv = sym("ctrl_state", asmc_state_layout(robust if rb_on else None).size), sym("gains", n_gains)
    mv, dt = sym("model", ModelParams.size()), sym("dt")
    gm = gv[: ModuleGains.size()] if (ra_on or rb_on) else gv
    g = unpack(gm, ModuleGains)
    e = pose_error(q, q_r, wrap=False)  # eq (17); sin/cos in eq (21) make a wrap unnecessary
    if ra_on:
        ra = unpack(gv[ModuleGains.size():n_module], RateAwareGains)
        state = ASMC_STATE.unpack(cs[:ASMC_STATE.size])
        V_c = rate_aware_kinematic_law(e, V_r, g.K_x, g.K_y, g.K_th, ra, dt, rate_aware,
                                       omega_prev=state.Vc_prev_omega, started=state.started)
    else:
        V_c = kinematic_law(e, V_r, g.K_x, g.K_y, g.K_th)
    tau, cs_next, s, tau_cmd = asmc_step_expressions(V, V_c, cs, gm, mv, dt, resolution=resolution,
                                                     mapping=mapping, sign_width=sign_width,
                                                     anti_windup=ra_on and rate_aware.anti_windup,
                                                     robust=robust if rb_on else None,
                                                     robust_vec=gv[n_module:] if rb_on else None)
    return ca.Function(
        "module_step",
        [q, V, q_r, V_r, cs, gv, mv, dt],
        [tau, cs_next, V_c, e, s, tau_cmd],
        ["q", "V", "q_r", "V_r", "ctrl_state", "gains", "model", "dt"],
        ["tau", "ctrl_state_next", "V_c", "e", "s", "tau_cmd"],
    )
