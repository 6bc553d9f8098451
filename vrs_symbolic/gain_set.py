"""The gain set: every table of a gain file as frozen blocks (no file or TOML I/O: :mod:`vrs_symbolic.params`)."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping

from vrs_symbolic.errors import ParamError
from vrs_symbolic.param_blocks import (AdmittanceParams, ModelParams, ModuleGains, NmpcGains, NmpcOptions, ParamBlock,
                                       PlantParams, PursuitGains, RateAwareGains, RateAwareOptions, RobustGains,
                                       RobustOptions)

__all__ = ["GainSet"]


@dataclass(frozen=True)
class GainSet:
    """Everything a gain file holds: gains, nominal model, plant mismatch, provenance.

    Load one with :func:`~vrs_symbolic.params.load_gains`, change values with :meth:`with_overrides` or
    :meth:`with_module_gains`, write it with :func:`save_gains`.

    Parameters
    ----------
    pursuit : PursuitGains
        The VRS path follower (``[pursuit]``).
    module : ModuleGains
        The module controller (``[module]``).
    admittance : AdmittanceParams
        The admittance correction of eq (9) (``[admittance]``).
    model : ModelParams
        The nominal module model the controller uses (``[model]``).
    plant : PlantParams
        The mismatch of the simulated plant from the model (``[plant]``).
    provenance : mapping
        How the set was made (command, objective, seeds, versions), for tuned sets.
    source : str
        The file it was loaded from.
    """

    pursuit: PursuitGains = field(default_factory=PursuitGains)
    module: ModuleGains = field(default_factory=ModuleGains)
    admittance: AdmittanceParams = field(default_factory=AdmittanceParams)
    model: ModelParams = field(default_factory=ModelParams)
    plant: PlantParams = field(default_factory=PlantParams)
    rate_aware: RateAwareGains = field(default_factory=RateAwareGains)
    rate_aware_options: RateAwareOptions = field(default_factory=RateAwareOptions)
    robust: RobustGains = field(default_factory=RobustGains)
    robust_options: RobustOptions = field(default_factory=RobustOptions)
    #: the NMPC controller's weights and OCP structure (``[nmpc]``; used only by ``controller = "nmpc"``)
    nmpc: NmpcGains = field(default_factory=NmpcGains)
    nmpc_options: NmpcOptions = field(default_factory=NmpcOptions)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    source: str = "defaults"
    #: the on/off switch of the admittance eqs (9)-(10) (``[admittance] enabled``, default on);
    #: it acts only where modules are linked
    admittance_on: bool = True

    _blocks: ClassVar[dict[str, type[ParamBlock]]] = {
        "pursuit": PursuitGains,
        "module": ModuleGains,
        "admittance": AdmittanceParams,
        "model": ModelParams,
        "plant": PlantParams,
    }

    @property
    def plant_model(self) -> ModelParams:
        """The model the simulator integrates (nominal with the plant mismatch applied)."""
        return self.plant.apply(self.model)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<dict>") -> "GainSet":
        if not isinstance(data, Mapping):
            raise ParamError(f"{source}: expected a table of gain tables, got {type(data).__name__}")
        if not isinstance(data.get("provenance", {}), Mapping):
            raise ParamError(f"{source} [provenance]: expected a table, got {data['provenance']!r:.60}")
        unknown = sorted(set(data) - set(cls._blocks) - {"provenance", "rate_aware", "robust", "nmpc"})
        if unknown:
            raise ParamError(
                f"{source}: unknown table(s) {unknown}; known tables: "
                f"{sorted(cls._blocks) + ['nmpc', 'provenance', 'rate_aware', 'robust']}"
            )
        for name in (*cls._blocks, "rate_aware", "robust", "nmpc"):
            if not isinstance(data.get(name, {}), Mapping):
                raise ParamError(f"{source} [{name}]: expected a table, got {data[name]!r:.60}")
        tables = {name: dict(data.get(name) or {}) for name in cls._blocks}
        enabled = tables["admittance"].pop("enabled", True)
        if not isinstance(enabled, bool):
            raise ParamError(f"{source} [admittance] enabled: expected true or false, got {enabled!r}")
        kwargs: dict[str, Any] = {
            name: block.from_dict(tables[name], where=f"{source} [{name}]")
            for name, block in cls._blocks.items()
        }
        table = dict(data.get("rate_aware", {}))
        switches = {k: table.pop(k) for k in RateAwareOptions.names() if k in table}
        try:
            options = RateAwareOptions(**switches)
        except ParamError as exc:
            raise ParamError(f"{source} [rate_aware]: {exc}") from None
        kwargs["rate_aware"] = RateAwareGains.from_dict(table, where=f"{source} [rate_aware]")
        table = dict(data.get("robust", {}))
        switches = {k: table.pop(k) for k in RobustOptions.names() if k in table}
        try:
            kwargs["robust_options"] = RobustOptions(**switches)
        except ParamError as exc:
            raise ParamError(f"{source} [robust]: {exc}") from None
        kwargs["robust"] = RobustGains.from_dict(table, where=f"{source} [robust]")
        table = dict(data.get("nmpc", {}))
        structure = {k: table.pop(k) for k in NmpcOptions.names() if k in table}
        try:
            kwargs["nmpc_options"] = NmpcOptions(**structure)
        except ParamError as exc:
            raise ParamError(f"{source} [nmpc]: {exc}") from None
        kwargs["nmpc"] = NmpcGains.from_dict(table, where=f"{source} [nmpc]")
        return cls(**kwargs, rate_aware_options=options, provenance=dict(data.get("provenance", {})), source=source,
                   admittance_on=enabled)

    @property
    def has_rate_aware(self) -> bool:
        """Whether the ``[rate_aware]`` table differs from the defaults (then it is written and hashed)."""
        return self.rate_aware_options.any or self.rate_aware != RateAwareGains()

    @property
    def has_robust(self) -> bool:
        """Whether the ``[robust]`` table differs from the defaults (then it is written and hashed)."""
        return self.robust_options.any or self.robust != RobustGains()

    @property
    def has_nmpc(self) -> bool:
        """Whether the ``[nmpc]`` table differs from the defaults (then it is written and hashed)."""
        return self.nmpc_options != NmpcOptions() or self.nmpc != NmpcGains()

    def to_dict(self) -> dict[str, Any]:
        """The gain file's tables (``[admittance] enabled`` only when off, so files and digests
        written before the switch existed read the same)."""
        out: dict[str, Any] = {}
        if self.provenance:
            out["provenance"] = dict(self.provenance)
        for name in self._blocks:
            out[name] = getattr(self, name).to_dict()
        if not self.admittance_on:
            out["admittance"]["enabled"] = False
        # written only when set, so that the paper's gain sets keep their dict and digest
        if self.has_rate_aware:
            out["rate_aware"] = {**self.rate_aware_options.to_dict(), **self.rate_aware.to_dict()}
        if self.has_robust:
            out["robust"] = {**self.robust_options.to_dict(), **self.robust.to_dict()}
        if self.has_nmpc:
            out["nmpc"] = {**self.nmpc_options.to_dict(), **self.nmpc.to_dict()}
        return out

    def with_overrides(self, overrides: Mapping[str, Mapping[str, float]] | None) -> "GainSet":
        """Copy with some values changed, e.g. ``{"pursuit": {"v_max": 1.0}}`` (checked)."""
        if not overrides:
            return self
        changes: dict[str, Any] = {}
        for table, values in overrides.items():
            if table not in self._blocks:
                raise ParamError(f"override: unknown table {table!r}; known: {sorted(self._blocks)}")
            values = dict(values)
            if table == "admittance" and "enabled" in values:
                enabled = values.pop("enabled")
                if not isinstance(enabled, bool):
                    raise ParamError(f"override: admittance.enabled: expected true or false, got {enabled!r}")
                changes["admittance_on"] = enabled
            changes[table] = getattr(self, table).replace(**values)
        return dataclasses.replace(self, **changes)

    def with_rate_aware(self, options: RateAwareOptions | None = None, **values: float) -> "GainSet":
        """Copy with the rate-aware switches and/or numbers changed (checked)."""
        opts = self.rate_aware_options if options is None else options
        if not isinstance(opts, RateAwareOptions):
            raise ParamError(f"options: expected a RateAwareOptions, got {type(opts).__name__}")
        return dataclasses.replace(self, rate_aware_options=opts, rate_aware=self.rate_aware.replace(**values))

    def with_robust(self, options: RobustOptions | None = None, **values: float) -> "GainSet":
        """Copy with the robust switches and/or numbers changed (checked)."""
        opts = self.robust_options if options is None else options
        if not isinstance(opts, RobustOptions):
            raise ParamError(f"options: expected a RobustOptions, got {type(opts).__name__}")
        return dataclasses.replace(self, robust_options=opts, robust=self.robust.replace(**values))

    def with_module_gains(self, **values: float) -> "GainSet":
        """Copy with some module gains changed, e.g. ``with_module_gains(K_y=2.0)`` (checked)."""
        return dataclasses.replace(self, module=self.module.replace(**values))

    def digest(self) -> str:
        """Short hash of all numeric values (for provenance)."""
        blob = repr(sorted((k, sorted(v.items())) for k, v in self.to_dict().items() if k != "provenance"))
        return hashlib.sha256(blob.encode()).hexdigest()[:12]
