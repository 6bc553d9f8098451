"""What a module needs on board besides its tracking law: its own reference, and the path search.

The exports of this module are appended to :func:`~vrs_symbolic.codegen.functions.exported_functions`:

* ``module_reference`` -- eqs (1)-(2), (7)-(14) with the admittance eqs (9)-(10) in the
  ``"compensation"`` reading: the unlinked module period's reference
  (:func:`~vrs_symbolic.symbolic.frames.module_reference_function`);
* ``admitted_reference`` -- the same with eq (9)'s ``"vector"`` reading on a measured force:
  the linked loop's reference
  (:func:`~vrs_symbolic.symbolic.frames.admitted_reference_function`);
* ``path_search`` -- projection with monotone progress, curvature ahead and look-ahead point
  on a waypoint table (:func:`~vrs_symbolic.symbolic.pathsearch.path_search_function`).

The Functions are the symbolic layer's (the simulator's); only the port documentation lives here.
"""

from __future__ import annotations

from vrs_symbolic.params import AdmittanceParams
from vrs_symbolic.symbolic.frames import admitted_reference_function, module_reference_function
from vrs_symbolic.symbolic.layouts import ADMITTED_REFERENCE_STATE, REFERENCE_STATE
from vrs_symbolic.symbolic.pathsearch import PATH_INFO, PATH_PROJECTION, PATH_STATUS, PATH_WINDOW, path_search_function
from vrs_symbolic.codegen.ports import _DT, _PID_STATE, _POSE_R, _PURSUIT, _SPEED_CAP, ExportedFunction, Port, _el, _param_elements

__all__ = ["onboard_exports", "onboard_layouts", "PATH_TABLE_POINTS", "PATH_WINDOW_SEGMENTS"]

#: Points of the exported path table (``path_xy`` holds 2 x this many reals; a path uses up to this many).
PATH_TABLE_POINTS = 2000
#: Segments each search of the exported ``path_search`` may span: the projection window
#: (window_back + window_ahead) / ds + 2 and the look-ahead horizon (3 L_d + 2 ds) / ds + 2 must
#: fit (at ds = 0.25 m: Path.project's default window of 2 + 10 m and L_d up to 5 m); status says when not.
PATH_WINDOW_SEGMENTS = 64


def onboard_layouts() -> dict[str, tuple[str, ...]]:
    """The state and vector layouts of the on-board reference and path search, by C macro stem (``{P}layout.h``)."""
    return {"REFERENCE_STATE": REFERENCE_STATE.entries, "ADMITTED_REFERENCE_STATE": ADMITTED_REFERENCE_STATE.entries,
            "PATH_INFO": PATH_INFO, "PATH_WINDOW": PATH_WINDOW, "PATH_PROJECTION": PATH_PROJECTION,
            "PATH_STATUS": PATH_STATUS}


def onboard_exports(options) -> tuple:
    """The reference exports for ``options`` (an ExportOptions), documented port by port."""

    q_F = Port("q_F", "VRS pose", (_el("x_F", "m", "VRS position x, world frame"),
                                   _el("y_F", "m", "VRS position y, world frame"),
                                   _el("th_F", "rad", "VRS heading")))
    V_F = Port("V_F", "VRS velocity", (_el("v_F", "m/s", "VRS speed"), _el("omega_F", "rad/s", "VRS yaw rate")))
    slot = Port("slot", "this module's slot in the VRS, eq (1)",
                (_el("l", "m", "slot radius l_i"), _el("th_slot", "rad", "slot angle th_iF, VRS frame")))
    V_r = Port("V_r", "reference velocity", (_el("v_r", "m/s", "eq (11) |p_dot_r|"),
                                             _el("omega_r", "rad/s", f"eq (12) ({options.omega_r!r} reading)")))
    adm = Port("admittance", "AdmittanceParams vector (params.py field order)", _param_elements(AdmittanceParams))
    dt = Port("dt", "control period", _DT)
    v_hold = Port("v_hold", "heading hold speed",
                  (_el("v_hold", "m/s", "below this reference speed th_r is held (the simulator uses 1e-3)"),))
    q_r = Port("q_r", "reference pose, eqs (2), (13)", _POSE_R)
    ref_meaning = {"th_r_prev": ("rad", "th_r of the previous call (unwrapped; start: the module's heading)"),
                   "v_a": ("m/s", "eq (9) compensation speed |v_a| (0 at start)"),
                   "v_a_x": ("m/s", "eq (9) world-frame compensation velocity x (0 at start)"),
                   "v_a_y": ("m/s", "eq (9) world-frame compensation velocity y (0 at start)")}

    def state(layout, next_=False):
        elements = tuple(_el(n, *ref_meaning[n]) for n in layout.entries)
        return Port("ref_state_next" if next_ else "ref_state",
                    "reference state for the next call" if next_ else "reference state from the previous call",
                    elements)

    unlinked = ExportedFunction(
        "module_reference",
        module_reference_function(options.omega_r),
        "Desired pose and velocity of slot i from the VRS motion, eqs (1)-(2), (7)-(14), with the admittance "
        "eqs (9)-(10) in the 'compensation' reading (scalar v_a along phi): the unlinked module's reference.",
        (q_F, V_F, slot,
         Port("force", "measured coupling force", (_el("F_ext", "N", "magnitude (0 without links)"),
                                                   _el("phi", "rad", "direction, world frame"))),
         state(REFERENCE_STATE), adm, dt, v_hold),
        (q_r, V_r, state(REFERENCE_STATE, True)),
    )
    linked = ExportedFunction(
        "admitted_reference",
        admitted_reference_function(options.omega_r, options.admittance),
        "Desired pose and velocity of slot i, eqs (1)-(2), (7)-(14), with the admittance eqs (9)-(10) in eq (9)'s "
        f"'{options.admittance}' reading on the measured net force (from admittance_step): the linked module's "
        "reference.",
        (q_F, V_F, slot,
         Port("force", "net measured connector force (admittance_step's force output)",
              (_el("F_ext", "N", "magnitude"), _el("phi", "rad", "direction, world frame"))),
         state(ADMITTED_REFERENCE_STATE),
         Port("V_module", "measured module velocity, world frame (read by the 'module_velocity' reading only)",
              (_el("vx", "m/s", "v cos th"), _el("vy", "m/s", "v sin th"))),
         adm, dt, v_hold),
        (q_r, V_r, state(ADMITTED_REFERENCE_STATE, True)),
        notes=("Call order per period: admittance_step (sensing) -> admitted_reference -> module_step. "
               "ref_state_next[2:4] equals admittance_step's v_a_next for the same v_a: keep one copy (ref_state).",),
    )
    return (unlinked, linked, _path_search_export(options), _vrs_step_export(options))


#: RK4 steps of the VRS ODE per control period in the exported vrs_step (the scenarios' vrs_substeps default).
VRS_STEP_SUBSTEPS = 10


def _vrs_step_export(options):
    from vrs_symbolic.symbolic.loop import vrs_step_function

    x = (_el("x_F", "m", "VRS position x"), _el("y_F", "m", "VRS position y"), _el("th_F", "rad", "VRS heading"),
         _el("v_F", "m/s", "VRS speed"))
    cap = ((Port("speed_cap", "formation-aware cap of eq (6), with the path curvature previewed", _SPEED_CAP),)
           if options.speed_cap else ())
    return ExportedFunction(
        "vrs_step",
        vrs_step_function(VRS_STEP_SUBSTEPS, options.speed_cap),
        "The VRS for one control period on the unit that runs it: ppc_pid_step (eqs (3)-(6), speed PID) towards "
        f"path_search's target, then the VRS motion over the period ({VRS_STEP_SUBSTEPS} RK4 steps, commands held): "
        "the q_F, V_F = (v_F, omega_F) to broadcast.",
        (Port("x", "VRS state", x),
         Port("target", "look-ahead point (path_search's target)", (_el("x_t", "m", "x"), _el("y_t", "m", "y"))),
         Port("s_remaining", "path length left (path_search's)", (_el("s_remaining", "m", "+inf on closed paths"),)),
         Port("pid_state", "speed PID state from the previous call (zeros at start)", _PID_STATE),
         _PURSUIT, Port("dt", "control period", _DT)) + cap,
        (Port("x_next", "VRS state at the end of the period", x),
         Port("pid_state_next", "speed PID state for the next call", _PID_STATE),
         Port("accel", "VRS acceleration command", (_el("accel", "m/s^2", "PID output, clamped to +-a_max"),)),
         Port("delta", "steering angle", (_el("delta", "rad", "eq (4)"),)),
         Port("omega_F", "VRS yaw rate of this period", (_el("omega_F", "rad/s", "v_F tan(delta_F)"),)),
         Port("v_set", "speed set-point", (_el("v_set", "m/s", "eq (6)"),))),
        notes=("Call order on the leader per period: path_search -> vrs_step; broadcast q_F = x[0:3] and "
               "V_F = (x[3], omega_F) of this period (before the step), then keep x_next.",),
    )


def _path_search_export(options):

    n, W = PATH_TABLE_POINTS, PATH_WINDOW_SEGMENTS
    return ExportedFunction(
        "path_search",
        path_search_function(n, W, W, options.lookahead, options.reading),
        "VRS path geometry for one control period on a waypoint table: projection with monotone progress "
        f"(a window of at most {W} segments from s_prev - window_back), Menger curvature ahead, look-ahead distance "
        f"eq (5) (mode '{options.lookahead}', reading '{options.reading}'), look-ahead point (at most {W} segments "
        "ahead) and path length left: the target and s_remaining of ppc_pid_step.",
        (Port("p", "VRS position", (_el("x_F", "m", "VRS position x"), _el("y_F", "m", "VRS position y"))),
         Port("v_F", "VRS speed", (_el("v_F", "m/s", "measured VRS speed"),)),
         Port("s_prev", "previous projection", (_el("s_prev", "m", "projection of the previous call (unwrapped "
                                                               "on a closed path; first call: the start's, 0)"),)),
         Port("path_xy", f"waypoint table of up to {n} points (x0, y0, x1, y1, ...; a real path[{n}][2] in flash)",
              tuple(_el(f"{c}{k}", "m", f"point {k} {c}") for k in range(n) for c in ("x", "y"))),
         Port("path_info", "how the table is sampled", (
             _el("n", "-", f"points used, 2..{n} (3.. if closed)"),
             _el("ds", "m", "arc-length spacing: point k at k ds (an open path's last point at length)"),
             _el("length", "m", "path length (a closed path's includes the closing segment)"),
             _el("closed", "0/1", "1: the last point joins the first"))),
         Port("window", "projection window", (_el("window_back", "m", "how far the projection may move back (2)"),
                                              _el("window_ahead", "m", "how far ahead (max(10, 40 ds))"))),
         _PURSUIT),
        (Port("projection", "projection of p", (
            _el("s_proj", "m", "arc length of the nearest path point in the window (pass as s_prev next call)"),
            _el("distance", "m", "distance to it, >= 0"),
            _el("cross_track", "m", "signed: + left of the path direction"),
            _el("segment", "-", "its segment (0.. ; a closed path's second lap counts on)"))),
         Port("kappa", "curvature ahead", (_el("kappa", "1/m", "Menger curvature of the points at s, s + h, s + 2 h, "
                                                               "h = max(ds, 0.5)"),)),
         Port("L_d", "look-ahead distance", (_el("L_d", "m", "eq (5), clamped to [L_min, L_max]"),)),
         Port("target", "look-ahead point (ppc_pid_step's target)", (_el("x_t", "m", "x"), _el("y_t", "m", "y"))),
         Port("s_target", "its arc length", (_el("s_target", "m", "unwrapped on a closed path"),)),
         Port("s_remaining", "path length left (ppc_pid_step's s_remaining)",
              (_el("s_remaining", "m", "max(length - s_proj, 0); +inf on a closed path"),)),
         Port("status", "whether each search fitted its window", (
             _el("window_ok", "0/1", "1: the projection window fitted"),
             _el("lookahead_ok", "0/1", "1: the look-ahead horizon fitted")))),
        notes=("Call order per period: path_search -> ppc_pid_step (target, s_remaining) -> the VRS moves; "
               "keep projection[0] as the next s_prev.",
               "path_xy and path_info must not be NULL: path_xy is read without the NULL-reads-as-zeros fallback "
               f"(no {2 * n} zeros in flash for it), a NULL path_info reads as zeros (no path)."),
        required_inputs=("path_xy",),
    )
