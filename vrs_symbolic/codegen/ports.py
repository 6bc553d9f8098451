"""The documented ports of the exported Functions: elements with units, ports, and the records
of :mod:`vrs_symbolic.codegen.functions` and :mod:`vrs_symbolic.codegen.onboard` (both build on it).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from vrs_symbolic.params import PursuitGains
from vrs_symbolic.symbolic.pursuit import N_PREVIEW

__all__ = ["Element", "Port", "ExportedFunction"]


@dataclass(frozen=True)
class Element:
    """One scalar entry of an input or output vector."""

    name: str
    unit: str
    meaning: str


@dataclass(frozen=True)
class Port:
    """One input or output of an exported Function, as the header documents it."""

    name: str
    description: str
    elements: tuple[Element, ...]

    @property
    def size(self) -> int:
        return len(self.elements)


@dataclass(frozen=True)
class ExportedFunction:
    """A symbolic Function with its C name suffix and its documented ports.

    ``key`` is the C name without prefix (``module_step`` -> ``vrs_module_step``).
    """

    key: str
    function: ca.Function
    summary: str
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    notes: tuple[str, ...] = ()
    #: Inputs the generated C reads without CasADi's NULL-reads-as-zeros fallback (the caller must pass
    #: them): a large input then needs no array of zeros of its size in flash.
    required_inputs: tuple[str, ...] = ()

    def c_name(self, prefix: str) -> str:
        return f"{prefix}{self.key}"

    def check_against_function(self) -> None:
        """Raise if the documented ports disagree with the Function's names and sizes."""
        f = self.function
        documented_in = [(p.name, p.size) for p in self.inputs]
        actual_in = [(f.name_in(i), f.numel_in(i)) for i in range(f.n_in())]
        documented_out = [(p.name, p.size) for p in self.outputs]
        actual_out = [(f.name_out(i), f.numel_out(i)) for i in range(f.n_out())]
        if documented_in != actual_in or documented_out != actual_out:
            raise RuntimeError(
                f"codegen: the documented layout of {self.key} no longer matches the symbolic Function "
                f"{f.name()}: documented inputs {documented_in}, actual {actual_in}; documented outputs "
                f"{documented_out}, actual {actual_out}. Update vrs_symbolic/codegen/functions.py."
            )
        for i in range(f.n_in()):
            if not f.sparsity_in(i).is_dense() or f.size2_in(i) != 1:
                raise RuntimeError(f"codegen: input {f.name_in(i)} of {f.name()} is not a dense column vector")
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense() or f.size2_out(i) != 1:
                raise RuntimeError(f"codegen: output {f.name_out(i)} of {f.name()} is not a dense column vector")


_PARAM_DOCS: dict[str, dict[str, tuple[str, str]]] = {
    "ModuleGains": {
        "K_x": ("1/s", "eq (21) longitudinal gain"),
        "K_y": ("1/m^2", "eq (21) lateral gain, > 0"),
        "K_th": ("1/m", "eq (21) heading gain"),
        "k_s0": ("1/s", "eq (22) fixed part of K_s"),
        "k_s1": ("1/m resp. 1/rad", "eq (22) adaptive part of K_s (K_s = k_s0 + k_s1 |e_c|)"),
        "gamma": ("m/s^2 resp. rad/s^2", "eq (26) switching gain"),
        "eps_v": ("m/s", "eq (26) boundary layer on s_v, > 0"),
        "eps_w": ("rad/s", "eq (26) boundary layer on s_omega, > 0"),
    },
    "ModelParams": {
        "m": ("kg", "mass, > 0"),
        "I": ("kg m^2", "yaw inertia, > 0"),
        "r": ("m", "sprocket radius, > 0"),
        "b": ("m", "half track width, > 0"),
        "L_track": ("m", "track contact length, > 0"),
        "mu_roll": ("-", "rolling resistance coefficient"),
        "mu_turn": ("-", "lateral (turning) resistance coefficient"),
        "c_v": ("N s/m", "viscous linear resistance"),
        "c_w": ("N m s/rad", "viscous turning resistance"),
        "v_smooth": ("m/s", "Coulomb smoothing speed, > 0"),
        "w_smooth": ("rad/s", "Coulomb smoothing yaw rate, > 0"),
        "tau_max": ("N m", "torque limit per track, > 0"),
        "g": ("m/s^2", "gravity, > 0"),
    },
    "AdmittanceParams": {
        "M_a": ("kg", "eq (9) virtual mass, > 0"),
        "B_a": ("N s/m", "eq (9) virtual damping, >= 0"),
    },
    "RateAwareGains": {
        "rho_max": ("-", "spectral-radius bound the schedule was derived for (not used by the C)"),
        "schedule_vT": ("m", "largest effective v_r T of the speed schedule of eq (21), > 0"),
        "omega_c_max": ("rad/s", "|omega_c| limit, > 0"),
        "omega_c_rate_max": ("rad/s^2", "|d omega_c/dt| limit, > 0"),
        "v_module_max": ("m/s", "module speed of the VRS speed cap (not used by module_step)"),
    },
    "RobustGains": {
        "gamma_v": ("m/s^2", "[robust] per-channel eq (26) switching gain, speed, > 0"),
        "gamma_w": ("rad/s^2", "[robust] per-channel eq (26) switching gain, yaw rate, > 0"),
        "eps_v": ("m/s", "[robust] per-channel boundary layer on s_v, > 0"),
        "eps_w": ("rad/s", "[robust] per-channel boundary layer on s_omega, > 0"),
        "rate_roll": ("1/(m^2/s^2)", "[robust] adaptation rate of theta_roll, > 0"),
        "rate_turn": ("1/(rad^2/s^2)", "[robust] adaptation rate of theta_turn, > 0"),
        "resistance_min": ("-", "[robust] lower projection bound of theta, in (0, 1]"),
        "resistance_max": ("-", "[robust] upper projection bound of theta, >= 1"),
        "observer_bandwidth_hz": ("Hz", "[robust] disturbance observer bandwidth, > 0"),
    },
    "EstimatorParams": {
        "accel_sigma_mps2": ("m/s^2", "white acceleration of the constant-velocity model, per axis, > 0"),
        "position_sigma_m": ("m", "UWB position error per axis (R_p = sigma^2 I), >= 0"),
        "speed_sigma_mps": ("m/s", "measured speed error, >= 0"),
        "heading_sigma_rad": ("rad", "measured heading error, >= 0"),
        "gate_probability": ("-", "chi-square gate: an inlier reading passes with this probability, in (0, 1]"),
        "initial_position_sigma_m": ("m", "position sigma of the start from the first reading, > 0"),
        "lead_periods": ("-", "p_hat predicted this many control periods ahead (the latency, or 0), >= 0"),
    },
    "PursuitGains": {
        "L0": ("m", "eq (5) base look-ahead distance"),
        "k_v": ("s", "eq (5) look-ahead speed coefficient"),
        "k_kappa": ("-", "eq (5) look-ahead curvature coefficient"),
        "k_delta": ("1/rad", "eq (6) speed reduction with steering"),
        "k_p": ("1/s", "speed PID proportional gain"),
        "k_i": ("1/s^2", "speed PID integral gain"),
        "k_d": ("-", "speed PID derivative gain"),
        "v_max": ("m/s", "eq (6) maximum speed set-point"),
        "v_min": ("m/s", "eq (6) minimum speed set-point"),
        "L_min": ("m", "look-ahead clamp, lower"),
        "L_max": ("m", "look-ahead clamp, upper"),
        "L_static": ("m", "static look-ahead (lookahead mode static)"),
        "a_max": ("m/s^2", "PID output (VRS acceleration) limit, anti-windup"),
        "a_stop": ("m/s^2", "braking deceleration at the end of an open path"),
    },
}


def _param_elements(block) -> tuple[Element, ...]:
    docs = _PARAM_DOCS.get(block.__name__, {})
    return tuple(Element(n, *docs.get(n, ("see params.py", f"{block.__name__}.{n}"))) for n in block.layout())





def _el(name: str, unit: str, meaning: str) -> Element:
    return Element(name, unit, meaning)


_POSE_R = (_el("x_r", "m", "reference position x"), _el("y_r", "m", "reference position y"),
           _el("th_r", "rad", "reference heading"))
_DT = (_el("dt", "s", "control period, > 0"),)
_PID_STATE = (_el("integral", "m", "integral of the speed error (m/s * s)"),
              _el("e_prev", "m/s", "previous speed error v_set - v_F"))

_SPEED_CAP = ((_el("v_module_max", "m/s", "largest module reference speed v_F + l |omega_F|"),
               _el("l_max", "m", "largest slot radius l_i of the formation"))
              + tuple(_el(f"kappa_{j + 1}", "1/m", f"path curvature at preview point {j + 1}") for j in range(N_PREVIEW))
              + tuple(_el(f"d_{j + 1}", "m", f"path distance to preview point {j + 1}") for j in range(N_PREVIEW)))

_PURSUIT = Port("pursuit", "PursuitGains vector (params.py field order)", _param_elements(PursuitGains))
