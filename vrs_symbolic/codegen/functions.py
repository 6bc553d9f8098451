"""What the C bundle exports: the symbolic Functions, their C names and their documented layouts.

The Functions are built by the symbolic layer (:mod:`vrs_symbolic.symbolic`) exactly as the
simulator builds them; this module only chooses the variants (``resolution``, ``mapping``,
look-ahead ``mode`` / ``reading``), gives each a C name and documents every input and output
element with its unit. Nothing here re-types a control law.

The documentation is checked against the Function itself (port names and sizes) when the
bundle is generated, so a change in the symbolic layer cannot silently leave a stale header.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

import casadi as ca

from vrs_symbolic.codegen.onboard import onboard_exports, onboard_layouts
from vrs_symbolic.codegen.ports import (_DT, _PARAM_DOCS, _PID_STATE, _POSE_R, _PURSUIT, _SPEED_CAP,  # noqa: F401
                                       Element, ExportedFunction, Port, _el, _param_elements)
from vrs_symbolic.params import AdmittanceParams, ModelParams, ModuleGains, PursuitGains, RateAwareGains, RobustGains
from vrs_symbolic.symbolic.backstepping import kinematic_law_function
from vrs_symbolic.symbolic.controllers import LawOptions, PaperController
from vrs_symbolic.symbolic.estimator import (ESTIMATOR_COVARIANCE, ESTIMATOR_GATE, ESTIMATOR_STATE, EstimatorParams,
                                             estimator_step_function)
from vrs_symbolic.symbolic.frames import ADMITTANCE_MAX_LINKS, admittance_step_function
from vrs_symbolic.symbolic.layouts import ADMITTED_REFERENCE_STATE, ASMC_STATE, SPEED_PID_STATE, asmc_state_layout
from vrs_symbolic.symbolic.pursuit import lookahead_function, ppc_pid_step_function
from vrs_symbolic.symbolic.smc import asmc_step_function

__all__ = [
    "Element",
    "Port",
    "ExportedFunction",
    "ExportOptions",
    "CTRL_STATE_LAYOUT",
    "PID_STATE_LAYOUT",
    "SHIPPABLE_MAPPINGS",
    "exported_functions",
    "graph_digest",
    "layout_digest",
    "parameter_layouts",
]

#: Names of ``ctrl_state`` entries, in order (the ASMC state of :mod:`vrs_symbolic.symbolic.layouts`).
CTRL_STATE_LAYOUT = ASMC_STATE.entries
#: Names of the admittance state entries: the world-frame v_a of eq (9)'s "vector" reading.
ADMITTANCE_STATE_LAYOUT = ADMITTED_REFERENCE_STATE.entries[ADMITTED_REFERENCE_STATE.slice("v_a_vector")]
#: Names of ``pid_state`` entries, in order (the speed PID state of :mod:`vrs_symbolic.symbolic.layouts`).
PID_STATE_LAYOUT = SPEED_PID_STATE.entries

#: ASMC switching-term mappings that may be shipped. ``swapped_tracks`` exists only to show that
#: a wrong mapping breaks s^T sdot < 0 and "must never be used to control anything" (smc.py).
SHIPPABLE_MAPPINGS = ("model", "direct")


@dataclass(frozen=True)
class ExportOptions(LawOptions):
    """The law variants to export: the simulator's :class:`LawOptions`, restricted to what ships.

    The C bundle exports the paper's controller (``module_step``) with the exact sgn; the
    mapping must be one of :data:`SHIPPABLE_MAPPINGS`. The controller's rate-aware switches
    (a gain file's ``[rate_aware]``) go into ``module_step`` and ``asmc_step``; ``speed_cap``
    gives ``ppc_pid_step`` the formation-aware cap of eq (6) and its ``speed_cap`` input (the
    wrapper's ``pursuit_input.speed_cap``).
    """

    speed_cap: bool = False

    @classmethod
    def with_switches(cls, rate_aware, robust=None, **options) -> "ExportOptions":
        """Export options with the rate-aware switches ``rate_aware`` (a RateAwareOptions) and the robust
        ones ``robust`` (a RobustOptions or None) merged as the run plan merges them
        (:meth:`LawOptions.with_gain_switches`); ``speed_cap`` on ``ppc_pid_step``."""
        return dataclasses.replace(cls(**options).with_gain_switches(rate_aware, robust), speed_cap=rate_aware.speed_cap)

    @classmethod
    def for_gain_set(cls, gains, **options) -> "ExportOptions":
        """Export options with a gain set's rate-aware and robust switches (all off: the paper's law)."""
        return cls.with_switches(gains.rate_aware_options, gains.robust_options, **options)

    @property
    def rate_aware(self):
        """The rate-aware switches of the exported module controller."""
        return self.controller.rate_aware

    @property
    def robust(self):
        """The robust switches of the exported module controller."""
        return self.controller.robust

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.mapping not in SHIPPABLE_MAPPINGS:
            raise ValueError(f"mapping: expected one of {SHIPPABLE_MAPPINGS}, got {self.mapping!r}")
        if not isinstance(self.controller, PaperController):
            raise ValueError(f"controller: the C bundle exports the paper's controller, got {self.controller.describe()!r}")
        if self.sign_width is not None:
            raise ValueError(f"sign_width: the C bundle uses the exact sgn (None), got {self.sign_width!r}")
        if self.admittance != "vector":
            raise ValueError(f"admittance: the C bundle exports eq (9)'s 'vector' reading, got {self.admittance!r}")

    def describe(self) -> str:
        """The options as the bundle's manifest records them (read back by :mod:`.native`)."""
        text = f"resolution={self.resolution} mapping={self.mapping} lookahead={self.lookahead} reading={self.reading}"
        on = [n for n in self.rate_aware.names() if getattr(self.rate_aware, n)] + (["speed_cap"] if self.speed_cap else [])
        text += "" if self.admittance == "vector" else f" admittance={self.admittance}"
        robust = [n for n in self.robust.names() if getattr(self.robust, n)]
        return text + (f" rate_aware={','.join(on)}" if on else "") + (f" robust={','.join(robust)}" if robust else "")

    @classmethod
    def from_description(cls, text: str) -> "ExportOptions":
        """Inverse of :meth:`describe`."""
        from vrs_symbolic.params import RateAwareOptions, RobustOptions

        items = dict(item.split("=") for item in text.split())
        on = set(items.pop("rate_aware", "").split(",")) - {""}
        robust = set(items.pop("robust", "").split(",")) - {""}
        return cls.with_switches(RateAwareOptions(**{n: True for n in on}), RobustOptions(**{n: True for n in robust}),
                                 **items)


# --- element documentation -----------------------------------------------------------------
# Units and meanings of the parameter-vector entries; the names and their order come from the
# dataclasses of params.py (the single layout definition), only the prose lives here.
def undocumented_parameters() -> list[str]:
    """Parameter fields without a unit in :data:`_PARAM_DOCS` (a test keeps this empty)."""
    missing = []
    for block in (ModuleGains, ModelParams, PursuitGains, AdmittanceParams, RateAwareGains, RobustGains, EstimatorParams):
        docs = _PARAM_DOCS.get(block.__name__, {})
        missing += [f"{block.__name__}.{n}" for n in block.layout() if n not in docs]
    return missing


def parameter_layouts(options: "ExportOptions | None" = None) -> dict[str, tuple[str, ...]]:
    """Every vector layout the generated C relies on, by C macro stem.

    With rate-aware ``options`` the module gains are ModuleGains followed by RateAwareGains;
    with ``speed_cap`` the ``speed_cap`` input of ``ppc_pid_step`` is laid out too.
    """
    module = ModuleGains.layout() if options is None else options.controller.parameters.entries
    speed_cap = {"SPEED_CAP": tuple(e.name for e in _SPEED_CAP)} if options is not None and options.speed_cap else {}
    return {
        "MODULE_GAINS": module,
        "KINEMATIC_GAINS": ModuleGains.layout()[:3],
        "MODEL": ModelParams.layout(),
        "PURSUIT": PursuitGains.layout(),
        **speed_cap,
        "CTRL_STATE": CTRL_STATE_LAYOUT if options is None else options.controller.state.entries,
        "PID_STATE": PID_STATE_LAYOUT,
        "ADMITTANCE": AdmittanceParams.layout(),
        "ADMITTANCE_STATE": ADMITTANCE_STATE_LAYOUT,
        "ESTIMATOR": EstimatorParams.layout(),
        "ESTIMATOR_STATE": ESTIMATOR_STATE.entries,
        "ESTIMATOR_COV": ESTIMATOR_COVARIANCE.entries,
        **onboard_layouts(),
    }


def layout_digest(options: "ExportOptions | None" = None) -> str:
    """sha256 of the parameter and state layouts (names in order) the generated code reads."""
    blob = ";".join(f"{k}:{','.join(v)}" for k, v in sorted(parameter_layouts(options).items()))
    return hashlib.sha256(blob.encode()).hexdigest()


def graph_digest(function: ca.Function) -> str:
    """sha256 of a Function's serialized symbolic graph.

    Compare with ``graph_digest`` of the Function a simulation used to show that the generated
    C came from the very same graph (the header of every generated file prints it).
    """
    return hashlib.sha256(function.serialize().encode()).hexdigest()


_POSE = (_el("x", "m", "position x, world frame"), _el("y", "m", "position y, world frame"),
         _el("th", "rad", "heading, counter-clockwise from world x"))
_VEL = (_el("v", "m/s", "measured forward speed"), _el("omega", "rad/s", "measured yaw rate"))
_VEL_R = (_el("v_r", "m/s", "reference speed, eq (11)"), _el("omega_r", "rad/s", "reference yaw rate, eq (13)"))
_VEL_C = (_el("v_c", "m/s", "commanded speed, eq (21)"), _el("omega_c", "rad/s", "commanded yaw rate, eq (21)"))
_TAU = (_el("tau_left", "N m", "left sprocket torque (positive drives the track forward)"),
        _el("tau_right", "N m", "right sprocket torque"))
_ERR = (_el("e_x", "m", "eq (17) error along the module heading"), _el("e_y", "m", "eq (17) lateral error"),
        _el("e_th", "rad", "eq (17) heading error, wrapped to (-pi, pi]"))
_SURF = (_el("s_v", "m/s", "eq (22) sliding variable, speed"), _el("s_omega", "rad/s", "eq (22) sliding variable, yaw rate"))
_CTRL_STATE = (
    _el("z_v", "m", "integral of e_v = v - v_c (rectangle rule at the control rate)"),
    _el("z_omega", "rad", "integral of e_omega = omega - omega_c"),
    _el("Vc_prev_v", "m/s", "previous v_c (backward difference for dv_c/dt)"),
    _el("Vc_prev_omega", "rad/s", "previous omega_c"),
    _el("ec_prev_v", "m/s", "previous e_v (resolution 'previous')"),
    _el("ec_prev_omega", "rad/s", "previous e_omega"),
    _el("started", "0/1", "0 before the first call (no previous sample), 1 after"),
)
_ROBUST_STATE = {
    "theta_roll": ("-", "[robust] estimate of the rolling resistance factor (used from the second call)"),
    "theta_turn": ("-", "[robust] estimate of the turning resistance factor"),
    "d_v": ("m/s^2", "[robust] observed acceleration mismatch, speed"),
    "d_omega": ("rad/s^2", "[robust] observed acceleration mismatch, yaw rate"),
    "tau_prev_left": ("N m", "[robust] previous applied left torque (observer input)"),
    "tau_prev_right": ("N m", "[robust] previous applied right torque"),
}
_CTRL_STATE_IN = Port("ctrl_state", "ASMC state from the previous call (all zeros before the first call)", _CTRL_STATE)
_CTRL_STATE_OUT = Port("ctrl_state_next", "ASMC state for the next call", _CTRL_STATE)
_MODULE_GAINS = Port("gains", "ModuleGains vector (params.py field order)", _param_elements(ModuleGains))
_MODEL = Port("model", "nominal ModelParams vector the controller inverts (params.py field order)", _param_elements(ModelParams))


def exported_functions(options: ExportOptions | None = None) -> tuple[ExportedFunction, ...]:
    """The exported Functions, built by the symbolic layer with ``options``.

    The tracking laws here, the on-board reference of :mod:`.onboard`.
    """
    options = options or ExportOptions()
    ra = options.rate_aware
    module_gains = _MODULE_GAINS if not ra.kinematic else Port(
        "gains", "ModuleGains then RateAwareGains vector (params.py field order)",
        _param_elements(ModuleGains) + _param_elements(RateAwareGains))
    ra_text = "" if not ra.kinematic else (" Rate-aware layer: " + ", ".join(
        n for n in ra.names() if getattr(ra, n)) + ".")
    rb = options.robust
    module_state_in, module_state_out = _CTRL_STATE_IN, _CTRL_STATE_OUT
    if rb.any:
        module_gains = Port("gains", module_gains.description.replace(" vector", "") + " then RobustGains vector "
                            "(params.py field order, prefixed robust_)",
                            module_gains.elements + tuple(Element(f"robust_{e.name}", e.unit, e.meaning)
                                                          for e in _param_elements(RobustGains)))
        extra = tuple(_el(n, *_ROBUST_STATE[n]) for n in asmc_state_layout(rb).entries[ASMC_STATE.size:])
        module_state_in = Port("ctrl_state", _CTRL_STATE_IN.description, _CTRL_STATE + extra)
        module_state_out = Port("ctrl_state_next", _CTRL_STATE_OUT.description, _CTRL_STATE + extra)
        ra_text += " Robust torque layer: " + ", ".join(n for n in rb.names() if getattr(rb, n)) + "."
    cap_port = ((Port("speed_cap", "formation-aware cap of eq (6), with the path curvature previewed",
                      _SPEED_CAP),) if options.speed_cap else ())
    kin = ExportedFunction(
        "kinematic_law",
        kinematic_law_function(),
        "Kinematic backstepping: error transform eq (17) and kinematic law eq (21).",
        (Port("q", "measured module pose", _POSE), Port("q_r", "reference pose", _POSE_R),
         Port("V_r", "reference velocity", _VEL_R),
         Port("gains", "kinematic gains (the first three ModuleGains entries)", _param_elements(ModuleGains)[:3])),
        (Port("V_c", "commanded velocity", _VEL_C),),
    )
    asmc = ExportedFunction(
        "asmc_step",
        asmc_step_function(options.resolution, options.mapping, anti_windup=ra.anti_windup),
        f"Adaptive integral sliding-mode torque, eqs (22)-(27) (resolution '{options.resolution}', "
        f"mapping '{options.mapping}'), integral state in and out."
        + (" Conditional-integration anti-windup of eq (22)." if ra.anti_windup else "")
        + (" Without the robust torque layer (module_step has it): its ctrl_state is the first "
           f"{ASMC_STATE.size} entries." if rb.any else ""),
        (Port("V", "measured velocity", _VEL), Port("V_c", "commanded velocity (from kinematic_law)", _VEL_C),
         _CTRL_STATE_IN, _MODULE_GAINS, _MODEL, Port("dt", "control period", _DT)),
        (Port("tau", "track torques, saturated to +-tau_max", _TAU), _CTRL_STATE_OUT,
         Port("s", "sliding variable", _SURF), Port("tau_cmd", "track torques before saturation", _TAU)),
    )
    module = ExportedFunction(
        "module_step",
        options.controller.step_function(options.resolution, options.mapping),
        "One control period of one module's controller: kinematic law eq (21) cascaded with the "
        f"ASMC eqs (22)-(27) (resolution '{options.resolution}', mapping '{options.mapping}'); "
        "all state explicit in and out." + ra_text,
        (Port("q", "measured module pose", _POSE), Port("V", "measured velocity", _VEL),
         Port("q_r", "reference pose", _POSE_R), Port("V_r", "reference velocity", _VEL_R),
         module_state_in, module_gains, _MODEL, Port("dt", "control period", _DT)),
        (Port("tau", "track torques, saturated to +-tau_max", _TAU), module_state_out,
         Port("V_c", "commanded velocity", _VEL_C), Port("e", "pose error in the module frame", _ERR),
         Port("s", "sliding variable", _SURF), Port("tau_cmd", "track torques before saturation", _TAU)),
    )
    ppc = ExportedFunction(
        "ppc_pid_step",
        ppc_pid_step_function(options.speed_cap),
        "VRS path follower for one control period: pure pursuit eqs (3)-(4) towards the given "
        "look-ahead point, speed set-point eq (6), speed PID with anti-windup.",
        (Port("q_F", "VRS pose", (_el("x_F", "m", "VRS position x"), _el("y_F", "m", "VRS position y"),
                                   _el("th_F", "rad", "VRS heading"))),
         Port("v_F", "VRS speed", (_el("v_F", "m/s", "measured VRS speed"),)),
         Port("target", "look-ahead point on the path (at distance L_d, see lookahead)",
              (_el("x_t", "m", "look-ahead point x"), _el("y_t", "m", "look-ahead point y"))),
         Port("s_remaining", "path length left", (_el("s_remaining", "m", "path length left; +inf on closed paths"),)),
         Port("pid_state", "speed PID state from the previous call (zeros at start)", _PID_STATE),
         _PURSUIT, Port("dt", "control period", _DT)) + cap_port,
        (Port("accel", "VRS acceleration command", (_el("accel", "m/s^2", "PID output, clamped to +-a_max"),)),
         Port("delta", "steering angle", (_el("delta", "rad", "eq (4) delta_F = atan(kappa_pp)"),)),
         Port("omega_F", "VRS yaw rate", (_el("omega_F", "rad/s", "v_F tan(delta_F)"),)),
         Port("v_set", "speed set-point", (_el("v_set", "m/s", "eq (6), capped to stop at the path end"),)),
         Port("pid_state_next", "speed PID state for the next call", _PID_STATE),
         Port("kappa_pp", "pure-pursuit curvature", (_el("kappa_pp", "1/m", "eq (3) 2 sin(alpha) / chord"),))),
        notes=("The look-ahead point and the path curvature come from the path geometry on the "
               "target (projection, arc length): see lookahead for L_d.",),
    )
    look = ExportedFunction(
        "lookahead",
        lookahead_function(options.lookahead, options.reading),
        f"Look-ahead distance eq (5) (mode '{options.lookahead}', reading '{options.reading}'), "
        "clamped to [L_min, L_max].",
        (Port("v_F", "VRS speed", (_el("v_F", "m/s", "measured VRS speed"),)),
         Port("kappa", "path curvature", (_el("kappa", "1/m", "path curvature ahead (sign ignored)"),)),
         _PURSUIT),
        (Port("L_d", "look-ahead distance", (_el("L_d", "m", "look-ahead distance"),)),),
    )
    _VA = (_el("v_a_x", "m/s", "compensation velocity x, world frame"),
           _el("v_a_y", "m/s", "compensation velocity y, world frame"))
    links = ADMITTANCE_MAX_LINKS
    adm = ExportedFunction(
        "admittance_step",
        admittance_step_function(links),
        "Sensing and admittance for one control period: the net force of up to "
        f"{links} connectors and eq (9) (reading 'vector', one Euler step); add v_a_next to eq (8)'s velocity (eq (10)).",
        (Port("v_a", "compensation velocity from the previous call (zeros at start)", _VA),
         Port("F_link", "measured connector force magnitudes",
              tuple(_el(f"F_{j}", "N", f"force on this module from connector {j} (0 if unused)") for j in range(links))),
         Port("phi_link", "measured connector force directions",
              tuple(_el(f"phi_{j}", "rad", f"direction of F_{j} in the module's body frame") for j in range(links))),
         Port("th", "module heading", (_el("th", "rad", "heading, counter-clockwise from world x"),)),
         Port("admittance", "AdmittanceParams vector (params.py field order)", _param_elements(AdmittanceParams)),
         Port("dt", "control period", _DT)),
        (Port("v_a_next", "compensation velocity for this period and the next call", _VA),
         Port("force", "net measured force", (_el("F_ext", "N", "magnitude of the net connector force"),
                                              _el("phi", "rad", "its direction, world frame")))),
    )
    kf_state = tuple(_el(n, u, m) for n, u, m in (
        ("x", "m", "estimated position x, world frame"), ("y", "m", "estimated position y, world frame"),
        ("vx", "m/s", "estimated velocity x, world frame"), ("vy", "m/s", "estimated velocity y, world frame"),
        ("started", "0/1", "0 before the first call (the first readings start the filter), 1 after")))
    if tuple(e.name for e in kf_state) != ESTIMATOR_STATE.entries:  # pragma: no cover - guards estimator.py
        raise RuntimeError("codegen: the documented kf_state no longer matches ESTIMATOR_STATE")
    kf_cov = tuple(_el(n, "m^2, m^2/s or m^2/s^2", f"covariance entry {n[2:].replace('_', ', ')} (upper triangle)")
                   for n in ESTIMATOR_COVARIANCE.entries)
    est = ExportedFunction(
        "estimator_step",
        estimator_step_function(),
        "Per-module constant-velocity Kalman filter for one control period (not in the paper): predict over dt, "
        "UWB position update behind a chi-square gate, IMU-aided velocity update v (cos th, sin th), Joseph form; "
        "give p_hat to module_step in place of the UWB position.",
        (Port("kf_state", "filter state from the previous call (all zeros before the first call)", kf_state),
         Port("kf_cov", "filter covariance from the previous call (zeros before the first call)", kf_cov),
         Port("p_meas", "UWB position reading", (_el("x_meas", "m", "measured position x"),
                                                 _el("y_meas", "m", "measured position y"))),
         Port("th_meas", "IMU heading", (_el("th_meas", "rad", "measured heading"),)),
         Port("v_meas", "measured speed", (_el("v_meas", "m/s", "measured forward speed"),)),
         Port("estimator", "EstimatorParams vector (symbolic/estimator.py field order)",
              _param_elements(EstimatorParams)),
         Port("dt", "control period", _DT)),
        (Port("kf_state_next", "filter state for the next call", kf_state),
         Port("kf_cov_next", "filter covariance for the next call", kf_cov),
         Port("p_hat", "estimated position for the controller", (_el("x_hat", "m", "estimated position x"),
                                                                 _el("y_hat", "m", "estimated position y"))),
         Port("gate", "what the position update did", (
             _el("accepted", "0/1", "1: the UWB reading passed the gate and was used"),
             _el("d2", "-", "its squared Mahalanobis distance nu^T S^-1 nu")))),
        notes=("Heading, speed and yaw rate go to module_step as measured.",),
    )
    if tuple(e.name for e in est.outputs[3].elements) != ESTIMATOR_GATE.entries:  # pragma: no cover
        raise RuntimeError("codegen: the documented gate no longer matches ESTIMATOR_GATE")
    for port, layout in ((_CTRL_STATE, CTRL_STATE_LAYOUT), (_PID_STATE, PID_STATE_LAYOUT)):
        if tuple(e.name for e in port) != layout:  # pragma: no cover - guards symbolic/layouts.py
            raise RuntimeError(f"codegen: the documented state {[e.name for e in port]} no longer matches {layout}")
    exports = (kin, asmc, module, ppc, look, adm, est) + onboard_exports(options)  # reference, path search
    for exported in exports:
        exported.check_against_function()
    return exports
