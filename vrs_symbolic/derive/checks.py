"""The derivation items of ``derivations/``: each derived quantity next to the closed form it should
equal, checked over random samples with a fixed seed (:func:`derivation_items`).

Items 06 (link passivity: the gradient of the linked modules' energy times the linked plant ODE,
no torques, no ground resistance, against the damper power) and 07 (the eq (9) pole: the
derivative of one explicit-Euler step of eq (9) with respect to v_a) exist only here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np

from vrs_symbolic.param_blocks import ModelParams, ModuleGains, RobustGains
from vrs_symbolic.symbolic.backstepping import (
    W1_dot_closed_form,
    error_model_closed_form,
    pose_error,
)
from vrs_symbolic.symbolic.derivations import (
    derived_equivalent_torque,
    derived_l2_dot,
    derived_robust_l_dot,
    derived_sliding_surface_rate,
    derived_w1_dot,
    error_model_function,
    error_model_general_function,
    error_model_in_e_function,
    error_model_parts,
    named_symbols,
    w1_dot_function,
)
from vrs_symbolic.symbolic.frames import admittance_euler_pole, admittance_velocity
from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS, LINKED_PLANT_STATE
from vrs_symbolic.symbolic.links import linked_energy_function, linked_plant_ode_function

__all__ = ["DEFAULT_SAMPLES", "DEFAULT_SEED", "DerivationItem", "derivation_items", "deviation_bound"]

DEFAULT_SEED = 20241212  # fixed seed: the derivation documents are deterministic
DEFAULT_SAMPLES = 20000  # random samples per item for the closed-form deviation


def deviation_bound(value: float) -> str:
    """A decade bound ("<= 1e-13"): the committed files must not change with the last digit
    of a round-off that another libm or CasADi build may produce."""
    if value == 0.0:
        return "0"
    if not np.isfinite(value):
        return str(value)
    return f"<= 1e{int(np.ceil(np.log10(value)))}"


@dataclass
class DerivationItem:
    """One derived quantity, the closed form it is checked against and the sampled deviation."""

    key: str
    title: str
    equations: str
    method: list[str]
    labels: list[str]
    derived: ca.SX
    closed_form: ca.SX
    closed_form_source: str
    max_abs_dev: float
    max_rel_dev: float
    n_samples: int
    sampling: list[str]
    notes: list[str] = field(default_factory=list)
    extra_checks: list[tuple[str, float]] = field(default_factory=list)
    #: largest abs(closed form) over the samples: the scale the deviation is read against (nan if not recorded)
    closed_form_max_abs: float = math.nan
    #: intermediate derived quantities shown before the result: (heading, labels, expression)
    derived_steps: list[tuple[str, list[str], ca.SX]] = field(default_factory=list)

    @property
    def filename(self) -> str:
        return f"{self.key}.md"


def _uniform(rng, low, high, n):
    return rng.uniform(low, high, size=n)


def _evaluate_columns(fun: ca.Function, columns: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Evaluate ``fun`` on columns (each input an (n_i, N) array) with one mapped call."""
    n = columns[0].shape[1]
    mapped = fun.map(n)
    outs = mapped(*[ca.DM(np.asfortranarray(c)) for c in columns])
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    return [np.array(o) for o in outs]


def _deviation(derived_vals: np.ndarray, closed_vals: np.ndarray) -> tuple[float, float]:
    diff = np.abs(derived_vals - closed_vals)
    return float(diff.max()), float((diff / (1.0 + np.abs(closed_vals))).max())


def _sample_gains(rng, n):
    g = ModuleGains()
    cols = {
        "K_x": _uniform(rng, 0.05, 5.0, n), "K_y": _uniform(rng, 0.05, 10.0, n), "K_th": _uniform(rng, 0.05, 5.0, n),
        "k_s0": _uniform(rng, 0.0, 2.0, n), "k_s1": _uniform(rng, 0.0, 0.1, n), "gamma": _uniform(rng, 0.1, 5.0, n),
        "eps_v": _uniform(rng, 0.02, 1.0, n), "eps_w": _uniform(rng, 0.02, 1.0, n),
    }
    return np.vstack([cols[name] for name in g.layout()])


def _sample_model(rng, n):
    nominal = ModelParams().to_vector()[:, None]
    return nominal * rng.uniform(0.5, 1.5, size=(nominal.shape[0], n))


def _item_error_model(rng, n) -> DerivationItem:
    parts = error_model_parts()
    general = error_model_general_function()
    q = np.vstack([_uniform(rng, -20, 20, n), _uniform(rng, -20, 20, n), _uniform(rng, -math.pi, math.pi, n)])
    q_r = np.vstack([_uniform(rng, -20, 20, n), _uniform(rng, -20, 20, n), _uniform(rng, -3 * math.pi, 3 * math.pi, n)])
    V = np.vstack([_uniform(rng, -2, 8, n), _uniform(rng, -3, 3, n)])
    V_r = np.vstack([_uniform(rng, -2, 8, n), _uniform(rng, -3, 3, n)])
    e_s, q_s, qr_s, V_s, Vr_s = (ca.SX.sym("e", 3), ca.SX.sym("q", 3), ca.SX.sym("qr", 3), ca.SX.sym("V", 2),
                                ca.SX.sym("Vr", 2))
    compare = ca.Function("cmp", [q_s, qr_s, V_s, Vr_s], [
        general(q_s, qr_s, V_s, Vr_s),
        error_model_closed_form(pose_error(q_s, qr_s), V_s, Vr_s),  # eq (18) at e = eq (17)
        error_model_function()(pose_error(q_s, qr_s), V_s, Vr_s),
    ])
    derived_vals, closed_vals, reduced_vals = _evaluate_columns(compare, [q, q_r, V, V_r])
    dev_abs, dev_rel = _deviation(derived_vals, closed_vals)
    invariance = ca.Function("inv", [q_s, e_s, V_s, Vr_s], [error_model_in_e_function()(q_s, e_s, V_s, Vr_s)
                                                             - error_model_function()(e_s, V_s, Vr_s)])
    e = np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n), _uniform(rng, -math.pi, math.pi, n)])
    (inv_vals,) = _evaluate_columns(invariance, [q, e, V, V_r])
    red_abs, _ = _deviation(reduced_vals, closed_vals)
    return DerivationItem(
        key="01_error_model",
        title="Error model eq (18), derived from eq (17) and the kinematics eq (15)",
        equations="(15), (17) -> (18)",
        method=[
            "e = T_e(th) (q_r - q) (eq (17), angle wrap omitted: its derivative is 1 almost everywhere).",
            "edot = de/dq qdot + de/dq_r q_rdot with qdot = S(th) V and q_rdot = S(th_r) V_r (eq (15) for the "
            "robot and for the reference), computed by the chain rule with `casadi.jtimes`.",
            "q_r eliminated with q_r = q + T_e(th)^-1 e (`casadi.solve`); the result is independent of the robot "
            "pose q (checked below), so it is shown at q = 0.",
        ],
        labels=["\\dot e_x", "\\dot e_y", "\\dot e_\\theta"],
        derived=parts["e_dot"],
        closed_form=error_model_closed_form(parts["e"], parts["V"], parts["V_r"]),
        closed_form_source="docs/readings.rst eq (18); `backstepping.error_model_closed_form`",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["robot and reference poses x, y in [-20, 20] m, th in [-pi, pi], th_r in [-3 pi, 3 pi]",
                  "v, v_r in [-2, 8] m/s, omega, omega_r in [-3, 3] rad/s",
                  "deviation: chain-rule result at the sampled poses vs eq (18) at e = eq (17) (wrapped)"],
        extra_checks=[("pose independence: max abs(edot(q, e) - edot(0, e)) over random q, e", _deviation(inv_vals, 0 * inv_vals)[0]),
                      ("reduced (q = 0) model vs eq (18), same samples", red_abs)],
    )


def _item_w1_dot(rng, n) -> DerivationItem:
    f = w1_dot_function()
    e_s, Vr_s, k_s = named_symbols("e_x", "e_y", "e_th"), named_symbols("v_r", "omega_r"), named_symbols("K_x", "K_y", "K_th")
    derived = derived_w1_dot(e_s, Vr_s, k_s[0], k_s[1], k_s[2])
    closed = W1_dot_closed_form(e_s, Vr_s, k_s[0], k_s[1], k_s[2])  # eq (20)
    e = np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n), _uniform(rng, -math.pi, math.pi, n)])
    V_r = np.vstack([_uniform(rng, -2, 8, n), _uniform(rng, -3, 3, n)])
    k = np.vstack([_uniform(rng, 0.05, 5, n), _uniform(rng, 0.05, 10, n), _uniform(rng, 0.05, 5, n)])
    d_vals, c_vals = _evaluate_columns(f, [e, V_r, k])
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="02_w1_dot",
        title="W1dot under the kinematic law eq (21), checked against eq (20)",
        equations="(19), (21), derived (18) -> (20)",
        method=[
            "W1 = (e_x^2 + e_y^2)/2 + (1 - cos e_th)/K_y (eq (19)).",
            "W1dot = grad(W1) . edot with edot the *derived* error model (item 01) and V = V_c of eq (21).",
            "CasADi does not apply trigonometric identities, so the derived expression is shown unsimplified; the "
            "sampled deviation shows it equals eq (20).",
        ],
        labels=["\\dot W_1"],
        derived=derived, closed_form=closed,
        closed_form_source="docs/readings.rst eq (20); `backstepping.W1_dot_closed_form`",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["e_x, e_y in [-5, 5] m, e_th in [-pi, pi]", "v_r in [-2, 8] m/s, omega_r in [-3, 3] rad/s",
                  "K_x in [0.05, 5], K_y in [0.05, 10], K_th in [0.05, 5]"],
        notes=["W1dot is only negative *semi*-definite: it vanishes on e_x = 0, e_th = 0 for every e_y "
               "(and for every e_th when v_r = 0). `vrs verify` reports what that does and does not prove."],
    )


def _item_s_dot(rng, n) -> DerivationItem:
    ins, derived, closed = derived_sliding_surface_rate()
    f = ca.Function("sdot", ins, [derived, closed])
    cols = [np.vstack([_uniform(rng, -2, 2, n), _uniform(rng, -2, 2, n)]),
            np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n)]),
            np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n)]),
            _sample_gains(rng, n)]
    d_vals, c_vals = _evaluate_columns(f, cols)
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="03_s_dot",
        title="Sliding-surface rate eq (23), derived from eq (22)",
        equations="(22) -> (23)",
        method=[
            "s = e_c + K_s(t) z with K_s = k_s0 + k_s1 |e_c| and z = integral of e_c (eq (22)).",
            "sdot by the chain rule (`casadi.jtimes`) with d/dt(e_c, z) = (edot_c, e_c); d|x|/dx = sgn(x).",
        ],
        labels=["\\dot s_v", "\\dot s_\\omega"],
        derived=derived, closed_form=closed,
        closed_form_source="docs/readings.rst eq (23); `smc.sliding_surface_rate`",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["e_c in [-2, 2]^2, edot_c in [-5, 5]^2, z in [-5, 5]^2", "module gains around the paper's"],
    )


def _smc_columns(rng, n, mismatch=False):
    V = np.vstack([_uniform(rng, -1, 6, n), _uniform(rng, -2, 2, n)])
    V_c = V - np.vstack([_uniform(rng, -1.5, 1.5, n), _uniform(rng, -1.5, 1.5, n)])
    Vdot_c = np.vstack([_uniform(rng, -3, 3, n), _uniform(rng, -3, 3, n)])
    z = np.vstack([_uniform(rng, -5, 5, n), _uniform(rng, -5, 5, n)])
    cols = [V, V_c, Vdot_c, z, _sample_gains(rng, n), _sample_model(rng, n)]
    if mismatch:
        cols.append(np.vstack([_uniform(rng, -1, 1, n), _uniform(rng, -1, 1, n)]))
    return cols


def _item_tau_eq(rng, n) -> DerivationItem:
    ins, derived, closed, steps = derived_equivalent_torque(return_steps=True)
    f = ca.Function("tau_eq", ins, [derived, closed])
    d_vals, c_vals = _evaluate_columns(f, _smc_columns(rng, n))
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="04_tau_eq",
        title="Equivalent torque eq (25): the torque that makes sdot = 0 on the nominal model",
        equations="(16), (22), (23) -> (25)",
        method=[
            "sdot from item 03 with edot_c = Vdot - Vdot_c and Vdot = Mbar^-1 (Bbar tau - Cbar V - fbar) (eq (16), "
            "nominal model).",
            "sdot is affine in tau: sdot = J tau + c with J = d sdot / d tau (`casadi.jacobian`); tau_eq = -J^-1 c "
            "(`casadi.solve`). This resolves the implicit edot_c of eq (25) exactly (resolution 'exact').",
        ],
        labels=["\\tau_{eq,left}", "\\tau_{eq,right}"],
        derived=derived, closed_form=closed,
        closed_form_source="docs/readings.rst eq (25), resolution 'exact'; `smc.equivalent_torque`",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["V in [-1, 6] m/s x [-2, 2] rad/s, V - V_c in [-1.5, 1.5]^2, Vdot_c in [-3, 3]^2, z in [-5, 5]^2",
                  "module gains around the paper's, model parameters 0.5..1.5 x nominal"],
        notes=["The displayed expressions keep every model parameter symbolic (no numbers baked in)."],
        derived_steps=[
            ("J = d sdot / d tau (row-major: J_vl, J_vr, J_wl, J_wr)", ["J_{v,l}", "J_{v,r}", "J_{\\omega,l}", "J_{\\omega,r}"],
             ca.reshape(steps["J"].T, 4, 1)),
            ("c = sdot at tau = 0", ["c_v", "c_\\omega"], steps["c"]),
        ],
    )


def _item_l2_dot(rng, n) -> DerivationItem:
    ins, derived, closed, _ = derived_l2_dot("model")
    f = ca.Function("l2_dot", ins, [derived, closed])
    d_vals, c_vals = _evaluate_columns(f, _smc_columns(rng, n))
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="05_l2_dot",
        title="L2dot on the nominal model under tau = tau_eq + tau_sw (eqs (25)-(27), (30))",
        equations="(16), (22)-(27), (30)",
        method=[
            "L2 = s^T s / 2 (eq (30)); L2dot = grad(L2) . sdot with sdot from item 03.",
            "edot_c = Vdot - Vdot_c with Vdot from the nominal dynamics eq (16) driven by the controller's torque "
            "tau = tau_eq + tau_sw (eq (27)), tau_eq eq (25) ('exact'), tau_sw = -gamma Bbar^-1 Mbar sat(s, eps) "
            "(eq (26), mapping 'model').",
            "Closed form checked against: L2dot = -gamma sum_i D_i s_i sat(s_i, eps_i), D = 1 + k_s1 sgn(e_c) z "
            "(`smc.surface_rate_factor`): negative outside the boundary layer whenever D > 0 (|z| < 1/k_s1).",
        ],
        labels=["\\dot L_2"],
        derived=derived, closed_form=closed,
        closed_form_source="smc.py module documentation (sign convention of eq (26)); docs/readings.rst eq (26)",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["as item 04, plus gamma in [0.1, 5], eps in [0.02, 1]"],
        notes=["Torque saturation is not part of this identity (it holds while |tau| <= tau_max)."],
    )


def _robust_columns(rng, n):
    """Samples of ``derived_robust_l_dot``'s inputs: the SMC samples, robust gains, theta_hat and theta."""
    cols = _smc_columns(rng, n)
    names = RobustGains.layout()
    low = dict(gamma_v=0.1, gamma_w=0.1, eps_v=0.02, eps_w=0.02, rate_roll=0.01, rate_turn=0.01, resistance_min=0.5,
               resistance_max=2.0, observer_bandwidth_hz=0.1)
    high = dict(gamma_v=6.0, gamma_w=6.0, eps_v=1.0, eps_w=1.0, rate_roll=200.0, rate_turn=5.0, resistance_min=0.5,
                resistance_max=2.0, observer_bandwidth_hz=5.0)
    cols.append(np.vstack([_uniform(rng, low[k], high[k], n) for k in names]))
    cols += [np.vstack([_uniform(rng, 0.5, 2.0, n), _uniform(rng, 0.5, 2.0, n)]) for _ in range(2)]
    return cols


def _item_robust_l_dot(rng, n) -> DerivationItem:
    ins, derived, closed = derived_robust_l_dot()
    f = ca.Function("robust_l_dot", ins, [derived, closed])
    d_vals, c_vals = _evaluate_columns(f, _robust_columns(rng, n))
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="08_robust_l_dot",
        title="Ldot of the resistance adaptation ([robust] estimate_resistance, not in the paper)",
        equations="(16), (22)-(27), (30) + the adaptation law",
        method=[
            "Plant: eq (16) with the resistance theta * fbar(V) (theta the true factors per channel); controller: "
            "tau = tau_eq (eq (25), 'exact') + Bbar^-1 (theta_hat - 1) fbar(V) + tau_sw = -Bbar^-1 Mbar diag(gamma) "
            "sat(s, eps) (eq (26) per channel).",
            "theta_hat_dot = -Gamma D s Mbar^-1 fbar(V) (`smc.resistance_adaptation_rate`; the controller steps it "
            "once per period and projects it onto [resistance_min, resistance_max], which can only lower Ldot).",
            "L = s^T s / 2 + theta~^T Gamma^-1 theta~ / 2, theta~ = theta_hat - theta; Ldot = grad_s L . sdot + "
            "grad_theta_hat L . theta_hat_dot with sdot from item 03 (`casadi.gradient`).",
            "Closed form checked against: Ldot = -sum_i gamma_i D_i s_i sat(s_i, eps_i): <= 0 while D > 0, < 0 "
            "outside the boundary layer; the theta~ terms cancel.",
        ],
        labels=["\\dot L"],
        derived=derived, closed_form=closed,
        closed_form_source="`smc.robust_lyapunov_rate`; smc.py module documentation",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["as item 04, plus gamma_i in [0.1, 6], eps_i in [0.02, 1], Gamma_roll in [0.01, 200], "
                  "Gamma_turn in [0.01, 5]", "theta_hat, theta in [0.5, 2]^2"],
        notes=["Mass and inertia mismatch are not part of this identity: they are left to gamma (issue 20).",
               "Torque saturation is not part of this identity (it holds while |tau| <= tau_max)."],
    )


def _item_robust_reference_l_dot(rng, n) -> DerivationItem:
    ins, derived, closed = derived_robust_l_dot(reference=True)
    f = ca.Function("robust_reference_l_dot", ins, [derived, closed])
    d_vals, c_vals = _evaluate_columns(f, _robust_columns(rng, n))
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="09_robust_reference_l_dot",
        title="Ldot of the resistance adaptation at the command ([robust] reference_regressor, not in the paper)",
        equations="(16), (22)-(27), (30) + the adaptation law",
        method=[
            "Plant: eq (16) with the resistance theta * fbar(V); controller: tau = tau_eq (eq (25), 'exact', with "
            "theta_hat fbar(V_c) in place of fbar(V)) + tau_sw (eq (26) per channel): the resistance at the "
            "velocity command V_c (desired compensation, Sadegh and Horowitz 1990).",
            "theta_hat_dot = -Gamma D s Mbar^-1 fbar(V_c) (`smc.resistance_adaptation_rate` at V_c).",
            "L = s^T s / 2 + theta~^T Gamma^-1 theta~ / 2; Ldot = grad_s L . sdot + grad_theta_hat L . "
            "theta_hat_dot (`casadi.gradient`).",
            "Closed form checked against: Ldot = -sum_i D_i s_i (gamma_i sat(s_i, eps_i) + theta_i (Y_i(V) - "
            "Y_i(V_c))), Y = Mbar^-1 fbar: the theta~ terms cancel; the friction term is <= 0 wherever "
            "s_i (v_i - v_c,i) >= 0 (Y_i non-decreasing), so Ldot < 0 outside the boundary layer while the "
            "integral part K_s z of s stays inside it (`vrs verify` samples that).",
        ],
        labels=["\\dot L"],
        derived=derived, closed_form=closed,
        closed_form_source="`smc.reference_lyapunov_rate`; smc.py module documentation",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["as item 08"],
        notes=["Mass and inertia mismatch are not part of this identity: they are left to gamma (issue 20).",
               "Torque saturation is not part of this identity (it holds while |tau| <= tau_max)."],
    )


def _link_energy_states(rng, n) -> np.ndarray:
    """(12, n) states of two linked modules, each module drawn independently (a shared draw would only move the
    link rigidly, and the damper power the check compares against would vanish)."""
    return np.vstack([np.vstack([_uniform(rng, -3, 3, n), _uniform(rng, -3, 3, n), _uniform(rng, -math.pi, math.pi, n),
                                 _uniform(rng, -2, 2, n), _uniform(rng, -2, 2, n), _uniform(rng, -0.5, 0.5, n)])
                      for _ in "ab"])


def _item_link_energy(rng, n) -> DerivationItem:
    pairs = ((0, 1),)
    x = named_symbols(*[f"{e}_{m}" for m in "ab" for e in LINKED_PLANT_STATE.entries])
    mp = named_symbols("m", "I", "r", "b")
    link = named_symbols(*LINK_PARAMETERS.entries[:-1])  # no force limit: a clipped force is not a spring
    plant = ModelParams()
    column = []
    for name in ModelParams.layout():  # mass, inertia, geometry symbolic; no ground resistance
        column.append(mp[("m", "I", "r", "b").index(name)] if name in ("m", "I", "r", "b")
                      else 0 if name in ("mu_roll", "mu_turn", "c_v", "c_w") else getattr(plant, name))
    p = ca.vertcat(*column, *column, link, ca.inf)
    E, power = linked_energy_function(2, pairs)(x, p)
    xdot = linked_plant_ode_function(2, pairs)(x, ca.DM.zeros(4), p)
    derived = ca.jtimes(E, x, xdot)
    closed = -power
    f = ca.Function("link_energy", [x, mp, link], [derived, closed])
    X = _link_energy_states(rng, n)
    M = np.vstack([_uniform(rng, 10, 60, n), _uniform(rng, 0.5, 5, n), _uniform(rng, 0.05, 0.2, n), _uniform(rng, 0.1, 0.4, n)])
    Lp = np.vstack([_uniform(rng, -0.5, 0.5, n), _uniform(rng, -0.5, 0.5, n), _uniform(rng, -0.5, 0.5, n),
                    _uniform(rng, -0.5, 0.5, n), np.zeros(n), _uniform(rng, 1e2, 1e5, n),
                    _uniform(rng, 0, 2e3, n), _uniform(rng, 0, 100, n)])
    # rest lengths within 5 % of the sampled separation: the spring then stretches by at most 5 %, and the spring
    # power (here up to ~8e4 W) stays of the size of the damper power (up to ~3e4 W, the modules move
    # independently), so the check reads at rounding level relative to the damper power
    P = []
    for off, (rx, ry) in ((0, (Lp[0], Lp[1])), (6, (Lp[2], Lp[3]))):
        c, s_ = np.cos(X[off + 2]), np.sin(X[off + 2])
        P.append(np.vstack([X[off] + c * rx - s_ * ry, X[off + 1] + s_ * rx + c * ry]))
    Lp[4] = np.linalg.norm(P[1] - P[0], axis=0) * _uniform(rng, 0.95, 1.05, n)
    d_vals, c_vals = _evaluate_columns(f, [X, M, Lp])
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    damper_power_max = float(np.max(np.abs(c_vals)))
    return DerivationItem(
        key="06_link_energy",
        title="Passivity of a link: dE/dt of two linked modules without torques and ground resistance",
        equations="(15)-(16) with the links' wrench and lateral slip (symbolic/links.py)",
        method=[
            "E = sum (m (v^2 + v_lat^2) + I omega^2)/2 + (k (|d| - L0)^2 + k_rot wrap(th_b - th_a)^2)/2 "
            "(`links.linked_energy_function`).",
            "dE/dt = grad(E) . xdot (`casadi.jtimes`) along the linked plant ODE (`links.linked_plant_ode_function`) "
            "with zero torques and zero ground resistance (mu_roll = mu_turn = c_v = c_w = 0).",
        ],
        labels=["\\dot E"],
        derived=derived, closed_form=closed,
        closed_form_source="-c (d|d|/dt)^2, the damper's power (`links.linked_energy_function`, output damper_power)",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["positions in [-3, 3] m, headings in [-pi, pi], v, omega in [-2, 2], v_lat in [-0.5, 0.5]",
                  "m in [10, 60] kg, I in [0.5, 5] kg m^2; attachment points in [-0.5, 0.5] m, L0 within 5 % of the "
                  "sampled separation, k in [1e2, 1e5] N/m, c in [0, 2e3] N s/m, k_rot in [0, 100] N m/rad"],
        notes=["dE/dt = -c (d|d|/dt)^2 <= 0: the links are passive; the rotating-frame terms of the lateral slip "
               "and the lateral reaction do no work.",
               f"The two modules are drawn independently, so the link stretches and the damper works: the largest "
               f"sampled damper power is {deviation_bound(damper_power_max)} W, the scale of the deviations above."],
        closed_form_max_abs=damper_power_max,
    )


def _item_admittance_pole(rng, n) -> DerivationItem:
    syms = named_symbols("v_a", "F_ext", "M_a", "B_a", "dt")
    v, F, M, B, dt = ca.vertsplit(syms)
    derived = ca.jacobian(admittance_velocity(v, F, M, B, dt), v)
    closed = admittance_euler_pole(M, B, dt)
    f = ca.Function("pole", [syms], [derived, closed])
    cols = np.vstack([_uniform(rng, -2, 2, n), _uniform(rng, 0, 500, n), _uniform(rng, 1, 1000, n),
                      _uniform(rng, 0, 2000, n), _uniform(rng, 0.001, 0.2, n)])
    d_vals, c_vals = _evaluate_columns(f, [cols])
    dev_abs, dev_rel = _deviation(d_vals, c_vals)
    return DerivationItem(
        key="07_admittance_pole",
        title="Discrete pole of eq (9) stepped once per control period",
        equations="(9)",
        method=["v_a+ = v_a + dt/M_a (F_ext - B_a v_a) (`frames.admittance_velocity`, explicit Euler; the vector "
                "reading steps each component the same way).",
                "pole = d v_a+ / d v_a (`casadi.jacobian`)."],
        labels=["\\lambda"],
        derived=derived, closed_form=closed,
        closed_form_source="1 - dt B_a / M_a: stable iff 0 < dt B_a / M_a < 2 (`verify.links.admittance_discrete_stability`)",
        max_abs_dev=dev_abs, max_rel_dev=dev_rel, n_samples=n,
        sampling=["F_ext in [0, 500] N, M_a in [1, 1000] kg, B_a in [0, 2000] N s/m, dt in [0.001, 0.2] s"],
        notes=["The exact discretisation has the pole exp(-dt B_a / M_a); with the shipped M_a = 200 kg, "
               "B_a = 150 N s/m at 10 Hz the two are 0.925 and 0.928."],
    )


def derivation_items(seed: int = DEFAULT_SEED, n_samples: int = DEFAULT_SAMPLES) -> list[DerivationItem]:
    """All derivation items with their sampled deviations (deterministic for a given seed)."""
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError(f"n_samples: expected a positive integer, got {n_samples!r}")
    builders = [_item_error_model, _item_w1_dot, _item_s_dot, _item_tau_eq, _item_l2_dot, _item_link_energy,
                _item_admittance_pole, _item_robust_l_dot, _item_robust_reference_l_dot]
    return [build(np.random.default_rng(seed + i), int(n_samples)) for i, build in enumerate(builders)]
