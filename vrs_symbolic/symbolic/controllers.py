"""Module controllers as strategy objects with one interface, and the law options.

A module controller turns the measured module state and its reference into track torques
over one control period. Every controller has the same Function signature, so the closed loop
(:mod:`vrs_symbolic.symbolic.loop`), the simulator, the tuner and the C export wire it once::

    step(q[3], V[2], q_r[3], V_r[2], ctrl_state[n_c], gains[n_p], model[13], dt)
        -> (tau[2], ctrl_state_next[n_c], V_c[2], e[3], s[2], tau_cmd[2])

Its controller state layout (``state``) and its parameter-vector layout (``parameters``) are
properties of the strategy. Two strategies ship:

* :class:`PaperController` -- eq (21) + the adaptive integral sliding mode eqs (22)-(27);
* :class:`IndividualPidController` -- the Fig. 11 baseline of ref. [4], reconstructed
  (:mod:`vrs_symbolic.symbolic.baseline`), with the same ASMC below its kinematic layer;
* :class:`NmpcController` -- a per-module tracking NMPC over the same eq (15)-(16) model
  (:mod:`vrs_symbolic.symbolic.nmpc`; issue 27's modern baseline, not in the paper).

:class:`LawOptions` is the one frozen, validated options object of the law variants
(the readings of docs/readings.rst and the controller); it is hashable and is the compile-cache key of
the closed loop and the export options of the C bundle.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import ClassVar

import casadi as ca
import numpy as np

from vrs_symbolic.param_blocks import (ModelParams, ModuleGains, NmpcGains, NmpcOptions, ParamError, RateAwareGains,
                                       RateAwareOptions, RobustGains, RobustOptions)
from vrs_symbolic.symbolic._util import sym
from vrs_symbolic.symbolic.baseline import BaselinePidGains, baseline_module_step_function
from vrs_symbolic.symbolic.controller import module_step_function
from vrs_symbolic.symbolic.frames import ADMITTANCE_READINGS, OMEGA_R_MODES
from vrs_symbolic.symbolic.layouts import ASMC_STATE, BASELINE_STATE, Layout, asmc_state_layout
from vrs_symbolic.symbolic.nmpc import nmpc_state_layout, nmpc_step_function
from vrs_symbolic.symbolic.pursuit import LOOKAHEAD_MODES, LOOKAHEAD_READINGS
from vrs_symbolic.symbolic.smc import MAPPINGS, RESOLUTIONS

__all__ = ["ModuleController", "PaperController", "IndividualPidController", "NmpcController", "CONTROLLERS",
           "controller_named", "LawOptions"]

STEP_INPUTS = ("q", "V", "q_r", "V_r", "ctrl_state", "gains", "model", "dt")
STEP_OUTPUTS = ("tau", "ctrl_state_next", "V_c", "e", "s", "tau_cmd")


class ModuleController:
    """Interface of a module controller strategy (see the module doc).

    Subclasses are frozen dataclasses (hashable: they take part in compile-cache keys) and
    define ``name``, ``state`` and ``parameters`` and :meth:`step_function`.
    """

    name: ClassVar[str]
    state: ClassVar[Layout]
    parameters: ClassVar[Layout]
    #: Whether the parameter vector carries the ref. [4] PID gains (``baseline_pid``).
    takes_pid_gains: ClassVar[bool] = False
    #: the step is compiled by itself and the simulated loop runs around it on the VM (True where the step's
    #: own work dominates a period: a loop compiled around it would build the step again per formation size)
    compiled_alone: ClassVar[bool] = False
    #: Whether the parameter vector is the NMPC's weights (``nmpc``, :class:`NmpcGains`).
    takes_nmpc_gains: ClassVar[bool] = False

    def step_function(self, resolution: str = "exact", mapping: str = "model",
                      sign_width: float | None = None) -> ca.Function:
        """The controller over one period, with the signature of the module doc."""
        raise NotImplementedError

    def parameter_vector(self, module_gains: ModuleGains, baseline_pid: BaselinePidGains | None = None,
                         rate_aware: RateAwareGains | None = None, robust: RobustGains | None = None) -> np.ndarray:
        """The ``gains`` input of :meth:`step_function` from the gain dataclasses."""
        raise NotImplementedError

    def describe(self) -> str:
        return self.name


@dataclass(frozen=True)
class PaperController(ModuleController):
    """The paper's module controller: kinematic law eq (21) cascaded with the ASMC eqs (22)-(27).

    ``rate_aware`` switches on the rate-aware kinematic layer (speed-scheduled K_y, K_th,
    omega_c limits, anti-windup of eq (22); :class:`vrs_symbolic.params.RateAwareOptions`);
    all off (the default) is the paper's law, the same graph as before. With any switch on,
    the parameter vector is ModuleGains followed by RateAwareGains.

    ``robust`` switches on the robust torque layer (:class:`vrs_symbolic.params.RobustOptions`,
    :mod:`vrs_symbolic.symbolic.smc`); with any switch on the parameter vector ends with
    RobustGains and the controller state with the layer's entries
    (:func:`vrs_symbolic.symbolic.layouts.asmc_state_layout`). All off: the paper's law.
    """

    rate_aware: RateAwareOptions = field(default_factory=RateAwareOptions)
    robust: RobustOptions = field(default_factory=RobustOptions)

    name: ClassVar[str] = "vrs_asmc"

    def __post_init__(self) -> None:
        if not isinstance(self.rate_aware, RateAwareOptions):
            raise ParamError(f"rate_aware: expected a RateAwareOptions, got {self.rate_aware!r}")
        if not isinstance(self.robust, RobustOptions):
            raise ParamError(f"robust: expected a RobustOptions, got {self.robust!r}")

    @property
    def state(self) -> Layout:  # type: ignore[override]
        return asmc_state_layout(self.robust) if self.robust.any else ASMC_STATE

    @property
    def parameters(self) -> Layout:  # type: ignore[override]
        entries, groups = ModuleGains.layout(), {}
        if self.rate_aware.kinematic:
            entries += RateAwareGains.layout()
            groups["rate_aware"] = ("rho_max", "v_module_max")
        if self.robust.any:  # prefixed: eps_v, eps_w are also ModuleGains entries
            robust = tuple(f"robust_{n}" for n in RobustGains.layout())
            entries += robust
            groups["robust"] = (robust[0], robust[-1])
        if not groups:
            return Layout.of_block(ModuleGains)
        return Layout("gains", entries, {"module": ("K_x", "eps_w"), **groups})

    def step_function(self, resolution="exact", mapping="model", sign_width=None) -> ca.Function:
        return module_step_function(resolution, mapping, sign_width,
                                    self.rate_aware if self.rate_aware.kinematic else None,
                                    self.robust if self.robust.any else None)

    def parameter_vector(self, module_gains, baseline_pid=None, rate_aware=None, robust=None) -> np.ndarray:
        if baseline_pid is not None:
            raise ParamError("baseline_pid: only the individual_pid controller takes PID gains")
        parts = [module_gains.to_vector()]
        if self.rate_aware.kinematic:
            ra = RateAwareGains() if rate_aware is None else rate_aware
            if not isinstance(ra, RateAwareGains):
                raise ParamError(f"rate_aware: expected a RateAwareGains, got {type(ra).__name__}")
            parts.append(ra.to_vector())
        if self.robust.any:
            rb = RobustGains() if robust is None else robust
            if not isinstance(rb, RobustGains):
                raise ParamError(f"robust: expected a RobustGains, got {type(rb).__name__}")
            parts.append(rb.to_vector())
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def describe(self) -> str:
        text = self.name
        if self.rate_aware.tag():
            text += " (rate-aware: " + ", ".join(
                n for n in self.rate_aware.names() if getattr(self.rate_aware, n) and n != "speed_cap") + ")"
        if self.robust.any:
            text += " (robust: " + ", ".join(n for n in self.robust.names() if getattr(self.robust, n)) + ")"
        return text


@dataclass(frozen=True)
class IndividualPidController(ModuleController):
    """The ref. [4] baseline (reconstructed): PID steering to the desired point, the ASMC below.

    No number is baked into its graph: the parameter vector is the ModuleGains (only the ASMC
    entries act) followed by :class:`~vrs_symbolic.symbolic.baseline.BaselinePidGains`, the
    paper's PID gains (k_p, k_i, k_d) and the constants the reconstruction chose (d_0 of the
    bearing / heading blend, the blend exponent, the derivative filter, the heading-channel
    scale), so that one compiled Function serves every value of them (a d_0 sweep, the tuner).
    """

    name: ClassVar[str] = "individual_pid"
    state: ClassVar[Layout] = BASELINE_STATE
    takes_pid_gains: ClassVar[bool] = True
    parameters: ClassVar[Layout] = Layout("gains", ModuleGains.layout() + BaselinePidGains.layout(),
                                          {"module": ("K_x", "eps_w"),
                                           "pid": (BaselinePidGains.layout()[0], BaselinePidGains.layout()[-1])})

    def step_function(self, resolution="exact", mapping="model", sign_width=None) -> ca.Function:
        inner = baseline_module_step_function(resolution, mapping, sign_width)
        q, V, q_r, V_r = sym("q", 3), sym("V", 2), sym("q_r", 3), sym("V_r", 2)
        cs, params = sym("ctrl_state", self.state.size), sym("gains", self.parameters.size)
        mv, dt = sym("model", ModelParams.size()), sym("dt")
        p = self.parameters.unpack(params)
        outs = inner(q, V, q_r, V_r, cs, p.module, mv, dt, p.pid)
        return ca.Function("individual_pid_step", [q, V, q_r, V_r, cs, params, mv, dt], outs,
                           list(STEP_INPUTS), list(STEP_OUTPUTS))

    def parameter_vector(self, module_gains, baseline_pid=None, rate_aware=None, robust=None) -> np.ndarray:
        pid = BaselinePidGains() if baseline_pid is None else baseline_pid
        if not isinstance(pid, BaselinePidGains):
            raise ParamError(f"baseline_pid: expected a BaselinePidGains, got {type(pid).__name__}")
        return np.concatenate([module_gains.to_vector(), pid.to_vector()])


@dataclass(frozen=True)
class NmpcController(ModuleController):
    """A per-module tracking NMPC (:mod:`vrs_symbolic.symbolic.nmpc`) over the controller's model.

    ``options`` (horizon, RK4 substeps, iteration cap, solver) is structure, baked into the
    graph; the parameter vector is the :class:`~vrs_symbolic.param_blocks.NmpcGains` weights
    (the gain file's ``[nmpc]`` table). The law variants ``resolution``, ``mapping`` and
    ``sign_width`` of the ASMC do not apply to it.
    """

    options: NmpcOptions = field(default_factory=NmpcOptions)

    name: ClassVar[str] = "nmpc"
    takes_nmpc_gains: ClassVar[bool] = True
    # an SQP solve per period: the loop around it costs little on the VM, and the step's C (14 s of gcc)
    # is then built once, not once per module count (fig10 on the VM around it: bit-identical, as fast)
    compiled_alone: ClassVar[bool] = True
    parameters: ClassVar[Layout] = Layout.of_block(NmpcGains)

    def __post_init__(self) -> None:
        if not isinstance(self.options, NmpcOptions):
            raise ParamError(f"options: expected an NmpcOptions, got {self.options!r}")

    @property
    def state(self) -> Layout:  # type: ignore[override]
        return nmpc_state_layout(self.options)

    def step_function(self, resolution="exact", mapping="model", sign_width=None) -> ca.Function:
        return nmpc_step_function(self.options)

    def parameter_vector(self, module_gains, baseline_pid=None, rate_aware=None, robust=None, nmpc=None) -> np.ndarray:
        if baseline_pid is not None:
            raise ParamError("baseline_pid: only the individual_pid controller takes PID gains")
        weights = NmpcGains() if nmpc is None else nmpc
        if not isinstance(weights, NmpcGains):
            raise ParamError(f"nmpc: expected an NmpcGains, got {type(weights).__name__}")
        return weights.to_vector()

    def describe(self) -> str:
        o = self.options
        return f"{self.name} (N = {o.horizon}, {o.substeps} RK4 steps per interval, {o.solver}, at most {o.max_iter} iterations)"


#: The controllers by name (the ``controller`` key of a scenario).
CONTROLLERS: dict[str, type[ModuleController]] = {c.name: c for c in (PaperController, IndividualPidController,
                                                                      NmpcController)}


def controller_named(name: str, **options) -> ModuleController:
    """The strategy called ``name`` ("vrs_asmc" or "individual_pid") with its options."""
    try:
        cls = CONTROLLERS[name]
    except (KeyError, TypeError):
        raise ParamError(f"controller: expected one of {tuple(CONTROLLERS)}, got {name!r}") from None
    return cls(**options)


def _choice(name: str, value, allowed) -> None:
    if value not in allowed:
        raise ParamError(f"{name}: expected one of {tuple(allowed)}, got {value!r}")


@dataclass(frozen=True)
class LawOptions:
    """The variants of the control law, validated once (hashable: a compile-cache key).

    Parameters
    ----------
    resolution : {"exact", "previous"}
        How eq (25)'s edot_c is resolved (:mod:`vrs_symbolic.symbolic.smc`).
    mapping : {"model", "direct", "swapped_tracks"}
        Mapping of the switching term eq (26) (``swapped_tracks`` only demonstrates a wrong one).
    omega_r : {"vrs", "heading_rate"}
        Reference yaw rate: eq (12) (omega_r = omega_F) or the rate of th_r.
    lookahead : {"dynamic", "static"}
        Look-ahead distance of the VRS follower: eq (5) or ref. [19]'s constant.
    reading : {"product", "reduction"}
        Reading of eq (5) (docs/readings.rst).
    controller : ModuleController
        The module controller strategy (:class:`PaperController` by default).
    sign_width : float or None
        None for the exact sgn of eqs (23)-(25); a width for the smooth surrogate tanh(x/w)
        (the tuner's gradients only).
    admittance : {"vector", "compensation", "module_velocity"}
        Reading of eq (9) (``frames.ADMITTANCE_READINGS``) of the linked loop
        (``loop.controller_period_function``, ``admitted_reference``). Default ``"vector"``:
        eq (9) on the force vector, which is the printed scalar form ``"compensation"`` while
        phi is constant; the scalar v_a >= 0 carried along a turning phi destabilises the
        cross9 centre module, whose net force passes through zero (REPORT.md, links). The
        unlinked ``loop.module_period_function`` does not read it: its ``module_reference``
        steps eq (9) in the ``"compensation"`` reading whatever this says (its reference state
        R[2] has no room for the vector reading's world-frame v_a); the simulator feeds it
        no force (F_ext = 0), where every reading gives v_a = 0.
    """

    resolution: str = "exact"
    mapping: str = "model"
    omega_r: str = "vrs"
    lookahead: str = "dynamic"
    reading: str = "product"
    controller: ModuleController = field(default_factory=PaperController)
    sign_width: float | None = None
    admittance: str = "vector"

    def __post_init__(self) -> None:
        _choice("resolution", self.resolution, RESOLUTIONS)
        _choice("mapping", self.mapping, MAPPINGS)
        _choice("omega_r", self.omega_r, OMEGA_R_MODES)
        _choice("lookahead", self.lookahead, LOOKAHEAD_MODES)
        _choice("reading", self.reading, LOOKAHEAD_READINGS)
        _choice("admittance", self.admittance, ADMITTANCE_READINGS)
        if not isinstance(self.controller, ModuleController):
            raise ParamError(f"controller: expected a ModuleController (e.g. PaperController()), got {self.controller!r}")
        w = self.sign_width
        if w is not None:
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not (math.isfinite(w) and w > 0):
                raise ParamError(f"sign_width: expected None or a finite number > 0, got {w!r}")
            object.__setattr__(self, "sign_width", float(w))

    def replace(self, **changes) -> "LawOptions":
        """A copy with some options changed (validated again)."""
        import dataclasses

        return dataclasses.replace(self, **changes)

    def with_rate_aware(self, rate_aware: RateAwareOptions) -> "LawOptions":
        """These options with the gain file's rate-aware switches applied to the paper's controller.

        The baseline controller has no rate-aware layer: switches that change the module
        controller are refused for it (the VRS speed cap applies to every controller).
        """
        if not isinstance(rate_aware, RateAwareOptions):
            raise ParamError(f"rate_aware: expected a RateAwareOptions, got {type(rate_aware).__name__}")
        if isinstance(self.controller, PaperController):
            # the speed cap acts on the VRS, not on the module controller (nor on its cache key)
            return self.replace(controller=PaperController(rate_aware=dataclasses.replace(rate_aware, speed_cap=False),
                                                           robust=self.controller.robust))
        if rate_aware.kinematic:
            raise ParamError(f"rate_aware: the {self.controller.name} controller has no rate-aware layer; "
                             f"got {rate_aware.to_dict()}")
        return self

    def with_gain_switches(self, rate_aware: RateAwareOptions, robust: RobustOptions | None = None,
                           nmpc: NmpcOptions | None = None) -> "LawOptions":
        """These options with a gain set's switches merged: the rate-aware ones that act on the module
        controller (:meth:`with_rate_aware`; none: unchanged, so the paper's law keeps its options and
        compile-cache key; the speed cap is the VRS's), the robust ones (:meth:`with_robust`) and, for
        an NMPC controller, the ``[nmpc]`` structure (:meth:`with_nmpc`). The one merge of the toolkit:
        the run plan (``vrs_symbolic.sim.law_options``), the export options and the codegen check use it.
        """
        if not isinstance(rate_aware, RateAwareOptions):
            raise ParamError(f"rate_aware: expected a RateAwareOptions, got {type(rate_aware).__name__}")
        options = self.with_rate_aware(rate_aware) if rate_aware.kinematic else self
        if robust is not None:
            options = options.with_robust(robust)
        return options if nmpc is None else options.with_nmpc(nmpc)

    def with_robust(self, robust: RobustOptions) -> "LawOptions":
        """These options with the gain file's robust switches applied to the paper's controller.

        Unchanged (the very object) when all are off; refused for the baseline controller.
        """
        if not isinstance(robust, RobustOptions):
            raise ParamError(f"robust: expected a RobustOptions, got {type(robust).__name__}")
        if not robust.any:
            return self
        if isinstance(self.controller, PaperController):
            return self.replace(controller=dataclasses.replace(self.controller, robust=robust))
        raise ParamError(f"robust: the {self.controller.name} controller has no robust layer; got {robust.to_dict()}")

    def with_nmpc(self, options: NmpcOptions) -> "LawOptions":
        """These options with the gain file's NMPC structure (``[nmpc]``) applied to an NMPC controller
        (the very object for any other controller)."""
        if not isinstance(options, NmpcOptions):
            raise ParamError(f"nmpc: expected an NmpcOptions, got {type(options).__name__}")
        if not isinstance(self.controller, NmpcController) or self.controller.options == options:
            return self
        return self.replace(controller=NmpcController(options))

    def controller_function(self) -> ca.Function:
        """The module controller's step Function for these options."""
        return self.controller.step_function(self.resolution, self.mapping, self.sign_width)

    def tag(self) -> str:
        """A short, file-name-safe label of the module-loop options (for Function names)."""
        parts = [self.controller.name, self.omega_r, self.resolution, self.mapping]
        if isinstance(self.controller, PaperController) and self.controller.rate_aware.kinematic:
            parts.append("ra" + self.controller.rate_aware.tag().replace("C", ""))
        if isinstance(self.controller, PaperController) and self.controller.robust.any:
            parts.append("rb" + self.controller.robust.tag())
        if isinstance(self.controller, NmpcController):
            parts.append(self.controller.options.tag())
        if self.sign_width is not None:
            parts.append(f"w{self.sign_width:g}".replace(".", "p").replace("-", "m"))
        return "_".join(parts)

    def describe(self) -> str:
        return (f"controller={self.controller.describe()} resolution={self.resolution} mapping={self.mapping} "
                f"omega_r={self.omega_r} lookahead={self.lookahead} reading={self.reading}"
                + ("" if self.sign_width is None else f" sign_width={self.sign_width:g}")
                + ("" if self.admittance == "vector" else f" admittance={self.admittance}"))
