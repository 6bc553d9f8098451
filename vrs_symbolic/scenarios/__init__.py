"""Scenarios as data: the paper's cases (and variants) as TOML files in this folder.

A scenario names a path, the VRS start, the gain set (plus overrides), and for coordinated
motion a formation, module start poses, noise and the readings of the paper it uses. See
``fig9.toml`` for a commented example. Every field is checked when loaded; unknown keys are
errors that list the known ones.

Where the formation has links (``[[link]]`` tables, :mod:`vrs_symbolic.formation`), an optional
``[links]`` table says how they run::

    [links]
    enabled = true            # simulate the links (default); false: independent modules
    admittance = true         # eqs (9)-(10) on/off (default: the gain set's [admittance] enabled)
    eq9_reading = "vector"    # or "compensation", "module_velocity" (frames.ADMITTANCE_READINGS)
    force_noise_n = 0.0       # sensed link force noise, uniform +- this per world component, N

An optional ``[ground]`` table declares the ground the modules run on: each module's resistance
(force and moment) multiplied by a random factor held ``stick_slip_hold_s``
(:func:`vrs_symbolic.sim.stick_slip_resistance`)::

    [ground]
    model = "zero_mean"         # factor uniform in [mean - a, mean + a] (a < mean); "biased": [mean, mean + a]
    mean = 1.0                  # the factor the variation is declared about
    stick_slip_amplitude = 0.0  # a (0: no variation)
    stick_slip_hold_s = 0.5     # each draw held this long, s
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any, Mapping

from vrs_symbolic._expr import integer, number, shown, vector
from vrs_symbolic.catalog import find_toml, shipped, shipped_folder
from vrs_symbolic.params import ParamError, read_toml
from vrs_symbolic.paths._checks import MAX_COORDINATE_M
from vrs_symbolic.paths.corridor import PASSAGE_KEYS
from vrs_symbolic.scenarios.claims import CLAIM_OPS as CLAIM_OPS  # re-exported
from vrs_symbolic.scenarios.claims import Claim
from vrs_symbolic.scenarios.sensors import _SENSOR_KEYS, SensorModel
from vrs_symbolic.symbolic.baseline import BaselinePidGains
from vrs_symbolic.symbolic.controllers import CONTROLLERS, IndividualPidController, LawOptions, controller_named

SCENARIOS_DIR = shipped_folder("scenario")

_TOP_KEYS = {"name", "title", "paper", "description", "duration_s", "control_rate_hz", "plant_rate_hz", "plant_tolerance_m",
             "vrs_substeps", "gains", "formation", "omega_r", "resolution", "mapping", "divergence_bound_m",
             "path", "vrs", "modules", "noise", "ground", "overrides", "claims", "controller", "baseline", "links",
             "sensors", "base", "passage", "formation_schedule", "provenance"}
#: Keys of a scenario's ``[links]`` table (the physical links of its formation, eqs (9)-(10)).
_LINKS_KEYS = {"enabled", "admittance", "eq9_reading", "force_noise_n", "stiffness_scale"}
#: Keys of ``[baseline]``: the paper's PID gains of ref. [4] and the constants of its reconstruction
_BASELINE_KEYS = set(BaselinePidGains.layout())
#: bounds checked before anything is allocated: control steps of a run (duration_s *
#: control_rate_hz; 200000 is 5.6 h at 10 Hz), plant steps per control period, VRS substeps
MAX_CONTROL_STEPS = 200_000
MAX_PLANT_SUBSTEPS = 10_000
MAX_VRS_SUBSTEPS = 1_000
_VRS_KEYS = {"initial_pose", "initial_speed", "lookahead", "reading"}
_MODULES_KEYS = {"initial_poses"}
_NOISE_KEYS = {"speed_uniform_mps", "seed"}
_GROUND_KEYS = {"model", "mean", "stick_slip_amplitude", "stick_slip_hold_s"}
#: The ground models of ``[ground] model`` (:func:`vrs_symbolic.sim.stick_slip_resistance`): the
#: resistance factor drawn about the declared mean (the default), or the older draw that is never
#: below it (always at least as heavy as the model).
GROUND_MODELS = ("zero_mean", "biased")


def _table(data: Mapping[str, Any], key: str, known: set[str], where: str) -> dict:
    """The sub-table ``data[key]`` (empty when absent); not a table or unknown keys: a ParamError."""
    table = data.get(key, {})
    if not isinstance(table, Mapping):
        raise ParamError(f"{where}: [{key}] must be a table, got {shown(table)}")
    unknown = sorted(set(table) - known)
    if unknown:
        raise ParamError(f"{where}: unknown [{key}] key(s) {unknown}; known: {sorted(known)}")
    return dict(table)


@dataclass(frozen=True)
class Scenario:
    """One simulation case, loaded from TOML (:func:`~vrs_symbolic.scenarios.load_scenario`; ``fig9.toml`` is commented).

    The fields are the TOML keys (some under tables: ``[vrs] initial_pose``, ``[noise]
    speed_uniform_mps``, ``[modules] initial_poses`` ...); :meth:`replace` returns a checked copy.

    Attributes
    ----------
    name : str
        Scenario name.
    path : mapping
        The ``[path]`` table: ``kind`` and its arguments (:data:`vrs_symbolic.paths.builders.PATH_KINDS`).
    duration_s : float
        Bound on the simulated time, s.
    control_rate_hz, plant_rate_hz : float
        Control rate and plant integration rate, Hz (a whole multiple of it).
    plant_tolerance_m : float
        The position tolerance, m, within which a run at ``plant_rate_hz`` stays of the reference
        mode (RK4 at 1000 Hz, ``vrs_symbolic.campaign.plant_rate.REFERENCE_PLANT_RATE_HZ``): every
        module position at every control instant and every metric in metres. A shipped scenario
        below 1000 Hz declares the lowest rate that ``vrs_symbolic.campaign.plant_rate.choose_plant_rate``
        measured within it, and a test checks that it holds (default 1e-6 m).
    gains : str
        Gain set name; ``overrides`` changes some of its values.
    formation : str or None
        Formation name; ``None`` for a VRS-only scenario.
    law : LawOptions
        The law's readings and module controller (``omega_r``, ``resolution``, ``mapping``,
        ``controller``, ``[vrs] lookahead`` and ``reading``, ``[links] eq9_reading``: ``LAW_KEYS``),
        validated once; the gain set's switches are merged by the run plan (``vrs_symbolic.sim.law_options``).
    speed_noise_mps : float
        Half-width of the uniform noise on the measured module speed, m/s.
    seed : int
        Seed of the random draws.
    claims : tuple of Claim
        What the report checks.
    """

    name: str
    path: Mapping[str, Any]
    title: str = ""
    paper: str = ""
    description: str = ""
    duration_s: float = 100.0
    control_rate_hz: float = 10.0
    plant_rate_hz: float = 1000.0
    plant_tolerance_m: float = 1e-6  # how close a run at plant_rate_hz stays to the 1 kHz reference mode, m
    vrs_substeps: int = 10
    gains: str = "paper"
    formation: str | None = None
    # the law's readings and module controller, one validated object: the TOML keys omega_r, resolution,
    # mapping, controller, [vrs] lookahead, reading and [links] eq9_reading (LawOptions.admittance)
    law: LawOptions = field(default_factory=LawOptions)
    # [baseline]: k_p, k_i, k_d and the reconstruction's constants (bearing_blend_m = d_0, ...; symbolic/baseline.py)
    baseline_pid: BaselinePidGains = field(default_factory=BaselinePidGains)
    divergence_bound_m: float = 50.0
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_speed: float = 0.0
    module_initial_poses: tuple[tuple[float, float, float], ...] | None = None
    speed_noise_mps: float = 0.0
    seed: int = 0
    stick_slip_amplitude: float = 0.0  # resistance multiplier drawn uniform about ground_mean (GROUND_MODELS) ...
    stick_slip_hold_s: float = 0.5  # ... per module, held this long (uneven ground, Sec. 4.3)
    ground_model: str = "zero_mean"  # [ground] model: "zero_mean" in [mean - a, mean + a], "biased" in [mean, mean + a]
    ground_mean: float = 1.0  # [ground] mean: the factor the ground's draw is declared about
    overrides: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    links_enabled: bool = True  # [links] enabled: simulate the formation's links (where it has some)
    admittance: bool | None = None  # [links] admittance: eqs (9)-(10) on/off; None: the gain set's switch
    link_force_noise_n: float = 0.0  # [links] force_noise_n: sensed force noise, uniform +-this per component, N
    link_stiffness_scale: float = 1.0  # [links] stiffness_scale: multiplies every link's stiffness (campaigns vary it)
    sensors: SensorModel = SensorModel()  # [sensors]: what the controllers read of the state (Sec. 4.3)
    claims: tuple[Claim, ...] = ()
    passages: tuple[Mapping[str, Any], ...] = ()  # [[passage]] tables: s_start_m, s_end_m, width_m, offset_m
    # [formation_schedule]: file = "slots.toml" (relative to the scenario; written by vrs plan) or plan = true
    formation_schedule: Mapping[str, Any] = field(default_factory=dict)
    # [provenance]: how a generated scenario's numbers were made (``vrs tune`` of the baseline's constants)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<dict>"

    def __post_init__(self) -> None:
        def need(cond, msg):
            if not cond:
                raise ParamError(f"scenario {self.name!r}: {msg}")

        for attr in ("duration_s", "control_rate_hz", "plant_rate_hz", "plant_tolerance_m", "divergence_bound_m"):
            v = getattr(self, attr)
            need(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, f"{attr} must be a positive number, got {v!r}")
        need(isinstance(self.vrs_substeps, int) and not isinstance(self.vrs_substeps, bool) and self.vrs_substeps >= 1,
             f"vrs_substeps must be a positive integer, got {self.vrs_substeps!r}")
        need(isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0,
             f"noise.seed must be an integer >= 0, got {self.seed!r}")
        need(self.vrs_substeps <= MAX_VRS_SUBSTEPS,
             f"vrs_substeps must be at most {MAX_VRS_SUBSTEPS}, got {self.vrs_substeps!r}")
        steps = self.duration_s * self.control_rate_hz
        need(steps <= MAX_CONTROL_STEPS,
             f"duration_s * control_rate_hz must be at most {MAX_CONTROL_STEPS} control steps, got "
             f"{self.duration_s:g} s * {self.control_rate_hz:g} Hz = {steps:.3g}")
        ratio = self.plant_rate_hz / self.control_rate_hz
        need(ratio <= MAX_PLANT_SUBSTEPS,
             f"plant_rate_hz / control_rate_hz must be at most {MAX_PLANT_SUBSTEPS} plant steps per control period, "
             f"got {self.plant_rate_hz:g} Hz / {self.control_rate_hz:g} Hz = {ratio:.3g}")
        need(abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1,
             f"plant_rate_hz ({self.plant_rate_hz}) must be a whole multiple of control_rate_hz ({self.control_rate_hz})")
        need(isinstance(self.law, LawOptions), f"law must be a LawOptions, got {type(self.law).__name__}")
        need(self.speed_noise_mps >= 0 and math.isfinite(self.speed_noise_mps),
             f"noise.speed_uniform_mps must be >= 0, got {self.speed_noise_mps!r}")
        need(math.isfinite(self.stick_slip_amplitude) and self.stick_slip_amplitude >= 0,
             f"ground.stick_slip_amplitude must be >= 0, got {self.stick_slip_amplitude!r}")
        need(math.isfinite(self.stick_slip_hold_s) and self.stick_slip_hold_s > 0,
             f"ground.stick_slip_hold_s must be > 0, got {self.stick_slip_hold_s!r}")
        need(self.ground_model in GROUND_MODELS, f"ground.model must be one of {GROUND_MODELS}, got {self.ground_model!r}")
        need(isinstance(self.ground_mean, (int, float)) and not isinstance(self.ground_mean, bool)
             and math.isfinite(self.ground_mean) and self.ground_mean > 0,
             f"ground.mean must be a finite number > 0, got {self.ground_mean!r}")
        # a resistance factor <= 0 would push the module forward: the zero-mean draw must stay above 0
        need(self.ground_model != "zero_mean" or self.stick_slip_amplitude < self.ground_mean,
             f"ground.stick_slip_amplitude must be below ground.mean ({self.ground_mean!r}) with model = "
             f"\"zero_mean\" (the factors mean - amplitude .. mean + amplitude stay > 0), got {self.stick_slip_amplitude!r}")
        need(isinstance(self.baseline_pid, BaselinePidGains),
             f"baseline_pid must be a BaselinePidGains, got {type(self.baseline_pid).__name__}")
        for label, pose in [("vrs.initial_pose", self.initial_pose)] + [
                (f"modules.initial_poses[{i}]", p) for i, p in enumerate(self.module_initial_poses or ())]:
            need(len(pose) == 3 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in pose)
                 and max(abs(pose[0]), abs(pose[1])) <= MAX_COORDINATE_M,
                 f"{label} must be (x, y, th) with finite numbers and |x|, |y| <= {MAX_COORDINATE_M:g} m, "
                 f"got {shown(tuple(pose))}")
        need(isinstance(self.initial_speed, (int, float)) and math.isfinite(self.initial_speed)
             and 0 <= self.initial_speed <= 1e3, f"vrs.initial_speed must be in [0, 1000] m/s, got {self.initial_speed!r}")
        need(self.initial_speed >= 0, f"vrs.initial_speed must be >= 0, got {self.initial_speed!r}")
        need(isinstance(self.links_enabled, bool), f"links.enabled must be true or false, got {self.links_enabled!r}")
        need(self.admittance is None or isinstance(self.admittance, bool),
             f"links.admittance must be true or false, got {self.admittance!r}")
        need(math.isfinite(self.link_force_noise_n) and self.link_force_noise_n >= 0,
             f"links.force_noise_n must be >= 0, got {self.link_force_noise_n!r}")
        need(not isinstance(self.link_stiffness_scale, bool) and isinstance(self.link_stiffness_scale, (int, float))
             and math.isfinite(self.link_stiffness_scale) and self.link_stiffness_scale > 0,
             f"links.stiffness_scale must be a finite number > 0, got {self.link_stiffness_scale!r}")

    @property
    def controller(self) -> str:
        """The module controller's name (``controller`` of the TOML; ``law.controller.name``)."""
        return self.law.controller.name

    def with_law(self, **changes) -> "Scenario":
        """A copy with some law options changed (``controller`` by name: a key of ``CONTROLLERS``)."""
        if "controller" in changes and isinstance(changes["controller"], str):
            changes["controller"] = controller_named(changes["controller"])
        return self.replace(law=self.law.replace(**changes))

    @property
    def bearing_blend_m(self) -> float:
        """d_0 of the baseline's bearing / heading blend, m (``[baseline] bearing_blend_m``)."""
        return self.baseline_pid.bearing_blend_m

    @property
    def controller_pid(self) -> BaselinePidGains | None:
        """The PID gains of the baseline controller (None for the paper's controller)."""
        return self.baseline_pid if isinstance(self.law.controller, IndividualPidController) else None

    @property
    def is_formation(self) -> bool:
        return self.formation is not None

    @property
    def plant_substeps(self) -> int:
        return int(round(self.plant_rate_hz / self.control_rate_hz))

    @property
    def dt(self) -> float:
        return 1.0 / self.control_rate_hz

    def corridor(self, path):
        """The corridor of ``path`` (a :class:`~vrs_symbolic.paths.geometry.Path`): the ``[[passage]]`` tables,
        else the width columns of a ``csv`` path's file; None when the scenario names neither."""
        from vrs_symbolic.paths.corridor import Corridor

        if self.passages:
            return Corridor.from_passages(self.passages, path.length, path.closed, where=f"scenario {self.name!r} passage")
        if self.path.get("kind") == "csv" and "file" in self.path:
            from vrs_symbolic.paths.io import read_corridor

            fpath = FsPath(str(self.path["file"]))
            if not fpath.is_absolute():
                fpath = FsPath(str(self.path.get("_base_dir", "."))) / fpath
            return read_corridor(fpath, scale=float(self.path.get("scale", 1.0)), closed=bool(self.path.get("closed", False)))
        return None

    def replace(self, **changes) -> "Scenario":
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<dict>") -> "Scenario":
        if not isinstance(data, Mapping):
            raise ParamError(f"scenario ({source}): expected a TOML table, got {type(data).__name__}")
        unknown = sorted(set(data) - _TOP_KEYS)
        name = data.get("name", FsPath(source).stem)
        if not isinstance(name, str):
            raise ParamError(f"scenario ({source}) name: expected a string, got {shown(name)}")
        if unknown:
            raise ParamError(f"scenario {name!r} ({source}): unknown key(s) {unknown}; known: {sorted(_TOP_KEYS)}")
        if "path" not in data:
            raise ParamError(f"scenario {name!r} ({source}): missing [path] table")
        where = f"scenario {name!r} ({source})"
        vrs = _table(data, "vrs", _VRS_KEYS, where)
        modules = _table(data, "modules", _MODULES_KEYS, where)
        poses = None
        if "initial_poses" in modules:
            if not isinstance(modules["initial_poses"], list):
                raise ParamError(f"{where} modules.initial_poses: expected a list of [x, y, th], got "
                                 f"{shown(modules['initial_poses'])}")
            poses = tuple(tuple(vector(p, 3, where=f"{where} modules.initial_poses[{i}]"))
                          for i, p in enumerate(modules["initial_poses"]))
        noise = _table(data, "noise", _NOISE_KEYS, where)
        sensor_table = _table(data, "sensors", _SENSOR_KEYS, where)
        sensors = SensorModel(**{k: (integer(v, where=f"{where} sensors.{k}", minimum=0) if k == "latency_periods"
                                     else v if k in ("estimator", "estimator_lead")
                                     else number(v, where=f"{where} sensors.{k}")) for k, v in sensor_table.items()})
        ground = _table(data, "ground", _GROUND_KEYS, where)
        links = dict(data.get("links", {}))
        unknown_links = sorted(set(links) - _LINKS_KEYS)
        if unknown_links:
            raise ParamError(f"scenario {name!r}: unknown [links] key(s) {unknown_links}; known: {sorted(_LINKS_KEYS)}")
        links_kwargs: dict[str, Any] = {}
        for key, attr in (("enabled", "links_enabled"), ("admittance", "admittance")):
            if key in links:
                links_kwargs[attr] = links[key]
        if "force_noise_n" in links:
            links_kwargs["link_force_noise_n"] = number(links["force_noise_n"], where=f"scenario {name!r} links.force_noise_n")
        if "stiffness_scale" in links:
            links_kwargs["link_stiffness_scale"] = number(links["stiffness_scale"],
                                                          where=f"scenario {name!r} links.stiffness_scale")
        claims = []
        if not isinstance(data.get("claims", []), list):
            raise ParamError(f"{where}: claims must be an array of tables [[claims]], got {shown(data['claims'])}")
        for i, c in enumerate(data.get("claims", [])):
            if not isinstance(c, Mapping):
                raise ParamError(f"{where}: claims[{i}] must be a table, got {shown(c)}")
            unknown_claim = sorted(set(c) - {f.name for f in dataclasses.fields(Claim)})
            if unknown_claim:
                raise ParamError(f"scenario {name!r}: unknown key(s) {unknown_claim} in claims[{i}]; "
                                 f"known: {sorted(f.name for f in dataclasses.fields(Claim))}")
            if not isinstance(c.get("text"), str):
                raise ParamError(f"{where}: claims[{i}].text: expected a string (the claim), got {shown(c.get('text'))}")
            claims.append(Claim(**c))
        claims = tuple(claims)
        baseline = _table(data, "baseline", _BASELINE_KEYS, where)
        if baseline:
            controller = CONTROLLERS.get(data.get("controller", "vrs_asmc"))
            if controller is None or not controller.takes_pid_gains:
                raise ParamError(f"scenario {name!r}: a [baseline] table needs a controller that takes PID gains "
                                 f"({[n for n, c in CONTROLLERS.items() if c.takes_pid_gains]})")
            values = {k: number(v, where=f"scenario {name!r} baseline.{k}") for k, v in baseline.items()}
            kwargs_baseline = {"baseline_pid": BaselinePidGains.from_dict(values, where=f"scenario {name!r} [baseline]")}
        else:
            kwargs_baseline = {}
        kwargs: dict[str, Any] = {k: data[k] for k in ("title", "paper", "description", "gains", "formation") if k in data}
        kwargs.update(kwargs_baseline)
        for k in ("duration_s", "control_rate_hz", "plant_rate_hz", "plant_tolerance_m", "divergence_bound_m"):
            if k in data:
                kwargs[k] = number(data[k], where=f"{where} {k}")
        if "vrs_substeps" in data:
            kwargs["vrs_substeps"] = integer(data["vrs_substeps"], where=f"{where} vrs_substeps", minimum=1)
        for k in ("title", "paper", "description", "gains", "formation"):
            if k in kwargs and not isinstance(kwargs[k], str):
                raise ParamError(f"{where} {k}: expected a string, got {shown(kwargs[k])}")
        kwargs["law"] = _law(data, vrs, links, name, where)
        if not isinstance(data["path"], Mapping):
            raise ParamError(f"{where}: [path] must be a table, got {shown(data['path'])}")
        overrides = data.get("overrides", {})
        if not isinstance(overrides, Mapping) or not all(isinstance(v, Mapping) for v in overrides.values()):
            raise ParamError(f"{where}: [overrides] must hold tables such as [overrides.pursuit], got {shown(overrides)}")
        path_spec = dict(data["path"])
        path_spec.setdefault("_base_dir", str(FsPath(source).parent))
        passages = data.get("passage", [])
        if not isinstance(passages, list) or not all(isinstance(p, Mapping) for p in passages):
            raise ParamError(f"{where}: passage must be an array of tables [[passage]], got {shown(passages)}")
        for i, table in enumerate(passages, start=1):
            unknown_passage = sorted(set(table) - set(PASSAGE_KEYS))
            if unknown_passage:
                raise ParamError(f"{where} passage {i}: unknown key(s) {unknown_passage}; known: {list(PASSAGE_KEYS)}")
            for key in ("s_start_m", "s_end_m", "width_m"):
                if key not in table:
                    raise ParamError(f"{where} passage {i}: missing key {key!r}")
        passages = tuple({k: number(v, where=f"{where} passage {i}.{k}") for k, v in table.items()}
                         for i, table in enumerate(passages, start=1))
        schedule = _table(data, "formation_schedule", {"file", "plan", "margin_m", "transition_m", "station_ds_m"}, where)
        if "file" in schedule and "plan" in schedule:
            raise ParamError(f"{where} formation_schedule: expected one of 'file' and 'plan', got both")
        if "plan" in schedule and not isinstance(schedule["plan"], bool):
            raise ParamError(f"{where} formation_schedule.plan: expected true or false, got {shown(schedule['plan'])}")
        if "file" in schedule:
            if not isinstance(schedule["file"], str) or not schedule["file"].strip():
                raise ParamError(f"{where} formation_schedule.file: expected a file name, got {shown(schedule['file'])}")
            fpath = FsPath(schedule["file"])
            schedule = {**schedule, "file": str(fpath if fpath.is_absolute() else FsPath(source).parent / fpath)}
        for key in ("margin_m", "transition_m", "station_ds_m"):  # the planner's settings (PlannerSettings)
            if key in schedule:
                if "plan" not in schedule:
                    raise ParamError(f"{where} formation_schedule.{key}: a planner setting, expected with plan = true")
                schedule[key] = number(schedule[key], where=f"{where} formation_schedule.{key}")
        provenance = data.get("provenance", {})
        if not isinstance(provenance, Mapping):
            raise ParamError(f"{where}: [provenance] must be a table, got {shown(provenance)}")
        return cls(
            name=name, path=path_spec, provenance=dict(provenance),
            initial_pose=tuple(vector(vrs.get("initial_pose", [0, 0, 0]), 3, where=f"{where} vrs.initial_pose")),
            initial_speed=number(vrs.get("initial_speed", 0.0), where=f"{where} vrs.initial_speed"),
            module_initial_poses=poses,
            speed_noise_mps=number(noise.get("speed_uniform_mps", 0.0), where=f"{where} noise.speed_uniform_mps"),
            seed=integer(noise.get("seed", 0), where=f"{where} noise.seed", minimum=0),
            stick_slip_amplitude=number(ground.get("stick_slip_amplitude", 0.0), where=f"{where} ground.stick_slip_amplitude"),
            stick_slip_hold_s=number(ground.get("stick_slip_hold_s", 0.5), where=f"{where} ground.stick_slip_hold_s"),
            ground_model=_ground_model(ground.get("model", "zero_mean"), where),
            ground_mean=number(ground.get("mean", 1.0), where=f"{where} ground.mean"),
            overrides={k: dict(v) for k, v in overrides.items()},
            claims=claims, source=source, sensors=sensors, passages=passages, formation_schedule=dict(schedule),
            **links_kwargs, **kwargs,
        )


#: Where each :class:`LawOptions` field is read in a scenario's TOML: (table or None for the top level, key).
LAW_KEYS = {"omega_r": (None, "omega_r"), "resolution": (None, "resolution"), "mapping": (None, "mapping"),
            "controller": (None, "controller"), "lookahead": ("vrs", "lookahead"), "reading": ("vrs", "reading"),
            "admittance": ("links", "eq9_reading")}


def _law(data: Mapping[str, Any], vrs: Mapping, links: Mapping, name: str, where: str) -> LawOptions:
    """The scenario's law options from its TOML keys (:data:`LAW_KEYS`; absent: the defaults), validated once."""
    tables = {None: data, "vrs": vrs, "links": links}
    values = {}
    for attr, (table, key) in LAW_KEYS.items():
        if key in tables[table]:
            value = tables[table][key]
            if not isinstance(value, str):
                raise ParamError(f"{where} {key if table is None else f'{table}.{key}'}: expected a string, got {shown(value)}")
            values[attr] = value
    try:
        if "controller" in values:
            values["controller"] = controller_named(values["controller"])
        return LawOptions(**values)
    except ParamError as exc:
        raise ParamError(f"scenario {name!r}: {exc}") from None


def _ground_model(value, where: str) -> str:
    """``[ground] model`` checked: one of :data:`GROUND_MODELS` (else a ParamError naming it)."""
    if value not in GROUND_MODELS:
        raise ParamError(f"{where} ground.model: expected one of {GROUND_MODELS}, got {shown(value)}")
    return value


def known_scenarios() -> list[str]:
    return shipped("scenario")


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """Load a scenario by name (``fig6``, ``fig9`` ...) or from a TOML path.

    Parameters
    ----------
    name_or_path : str or path-like
        A shipped scenario name (``vrs list scenario``) or a scenario TOML file.

    Returns
    -------
    Scenario
        Every field checked; unknown keys are errors that list the known ones.
    """
    path = find_toml("scenario", name_or_path)
    return Scenario.from_dict(_with_base(read_toml(path, "scenario"), path, ()), source=str(path))


def _with_base(data: Mapping[str, Any], path: FsPath, seen: tuple) -> dict:
    """``data`` on top of the scenario it names as ``base`` (another scenario name or file): its
    keys replace the base's, and its tables update the base's key by key."""
    data = dict(data)
    if "base" not in data:
        return data
    base_name = data.pop("base")
    if not isinstance(base_name, str):
        raise ParamError(f"scenario ({path}) base: expected a scenario name, got {shown(base_name)}")
    base_path = find_toml("scenario", base_name)
    if base_path in seen or base_path == path:
        raise ParamError(f"scenario ({path}) base: {base_name!r} names itself through {[str(p) for p in seen]}")
    merged = _with_base(read_toml(base_path, "scenario"), base_path, (*seen, path))
    merged.pop("name", None)  # a derived scenario is named after its own file unless it says
    if isinstance(merged.get("path"), Mapping) and "path" not in data:
        # the base's path files (csv) are found next to the base, wherever the derived file is
        merged["path"] = {"_base_dir": str(FsPath(base_path).parent), **merged["path"]}
    for key, value in data.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged
