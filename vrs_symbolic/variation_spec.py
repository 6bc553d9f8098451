"""The ``--vary`` syntax: what a campaign varies, and by how much (a :class:`VariationSpec`).

Read by the campaign (:mod:`vrs_symbolic.campaign.variations` draws the trials from a spec) and
by the verifier (``vrs verify --uncertainty`` and the mismatch bounds take the same spec, with the
campaign's meaning of each spread), so it sits below both. No file I/O: the spec comes as text,
a mapping (a TOML table) or itself. :mod:`vrs_symbolic.campaign.variations` re-exports every name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from vrs_symbolic.errors import ParamError

__all__ = ["STRETCHED_STARTS", "RELATIVE", "ABSOLUTE", "VARIATIONS", "Variation", "VariationSpec", "parse_variations"]

#: The flag of a spec that keeps a linked trial's perturbed start poses as drawn (links stretched).
STRETCHED_STARTS = "stretched_starts"


RELATIVE, ABSOLUTE = "relative", "absolute"


@dataclass(frozen=True)
class _Kind:
    kinds: tuple[str, ...]  # the spreads it accepts, the first is the default
    unit: str  # of an absolute spread
    per_module: bool  # one draw per module (else one per trial)


#: name -> what it accepts
VARIATIONS: dict[str, _Kind] = {
    "mass": _Kind((RELATIVE, ABSOLUTE), "kg", False),
    "inertia": _Kind((RELATIVE, ABSOLUTE), "kg m^2", False),
    "resistance": _Kind((RELATIVE,), "", False),
    "offset_m": _Kind((ABSOLUTE,), "m", True),
    "offset_rad": _Kind((ABSOLUTE,), "rad", True),
    "link_stiffness": _Kind((RELATIVE,), "", False),
}


@dataclass(frozen=True)
class Variation:
    """One varied quantity: draws uniform on [-spread, +spread] (relative: a fraction of the value)."""

    name: str
    spread: float
    kind: str = ""

    def __post_init__(self) -> None:
        if self.name not in VARIATIONS:
            raise ParamError(f"vary: unknown variation {self.name!r}; known: {sorted(VARIATIONS)} "
                             f"(and the flag {STRETCHED_STARTS!r}, without a value)")
        allowed = VARIATIONS[self.name].kinds
        kind = self.kind or allowed[0]
        if kind not in allowed:
            raise ParamError(f"vary: {self.name} takes a spread of kind {' or '.join(allowed)}, got {kind!r}")
        spread = self.spread
        if isinstance(spread, bool) or not isinstance(spread, (int, float)) or not math.isfinite(spread) or spread < 0:
            raise ParamError(f"vary: {self.name} expected a finite spread >= 0, got {spread!r}")
        if kind == RELATIVE and spread >= 1:
            raise ParamError(f"vary: {self.name} expected a relative spread < 1 (the value must stay > 0), got {spread!r}")
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "spread", float(spread))

    def to_text(self) -> str:
        return f"{self.name}={self.spread!r}" + ("" if self.kind == VARIATIONS[self.name].kinds[0] else f":{self.kind}")


@dataclass(frozen=True)
class VariationSpec:
    """The variations of a campaign, in :data:`~vrs_symbolic.variation_spec.VARIATIONS` order (the order does not change draws)."""

    variations: tuple[Variation, ...] = ()
    stretched_starts: bool = False  # linked trials start as drawn, their connectors stretched (else at rest length)

    def __post_init__(self) -> None:
        if not isinstance(self.stretched_starts, (bool, np.bool_)):
            raise ParamError(f"vary: {STRETCHED_STARTS} expected true or false, got {self.stretched_starts!r}")
        object.__setattr__(self, "stretched_starts", bool(self.stretched_starts))
        names = [v.name for v in self.variations]
        if len(set(names)) != len(names):
            raise ParamError(f"vary: a variation is given twice in {names}")
        order = list(VARIATIONS)
        object.__setattr__(self, "variations", tuple(sorted(self.variations, key=lambda v: order.index(v.name))))

    def get(self, name: str) -> Variation | None:
        return next((v for v in self.variations if v.name == name), None)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variations)

    def to_text(self) -> str:
        """The ``--vary`` text that parses back to this spec."""
        return ",".join([v.to_text() for v in self.variations] + ([STRETCHED_STARTS] if self.stretched_starts else []))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {v.name: {"spread": v.spread, "kind": v.kind} for v in self.variations}
        if self.stretched_starts:  # only when set: the specs of campaigns without it are unchanged
            out[STRETCHED_STARTS] = True
        return out


def parse_variations(spec) -> VariationSpec:
    """A :class:`~vrs_symbolic.variation_spec.VariationSpec` from text, a mapping (a TOML table) or itself.

    Text: ``"mass=0.3,inertia=0.3,resistance=0.4,offset_m=0.3,offset_rad=0.2"``; a spread may
    name its kind, ``mass=3:absolute`` (kg), ``mass=30%`` (relative); the word
    ``stretched_starts`` (no value) keeps linked start poses as drawn. A mapping: ``{"mass": 0.3,
    "offset_m": {"spread": 0.3}, "inertia": {"spread": 0.5, "kind": "absolute"},
    "stretched_starts": true}``.
    """
    if isinstance(spec, VariationSpec):
        return spec
    if spec is None:
        return VariationSpec()
    out = []
    stretched = False
    if isinstance(spec, str):
        for item in (p.strip() for p in spec.split(",")):
            if not item:
                continue
            if item == STRETCHED_STARTS:
                stretched = True
                continue
            name, eq, value = item.partition("=")
            if not eq:
                raise ParamError(f"vary: expected NAME=SPREAD[:relative|:absolute], got {item!r}")
            value, _, kind = value.partition(":")
            value = value.strip()
            if value.endswith("%"):
                if kind and kind != RELATIVE:
                    raise ParamError(f"vary: {item!r} is a percentage, so relative; got kind {kind!r}")
                value, kind = value[:-1], RELATIVE
                scale = 0.01
            else:
                scale = 1.0
            try:
                number = float(value) * scale
            except ValueError:
                raise ParamError(f"vary: {name.strip()} expected a number as spread, got {value!r}") from None
            out.append(Variation(name.strip(), number, kind.strip()))
    elif isinstance(spec, Mapping):
        for name, value in spec.items():
            if name == STRETCHED_STARTS:
                if not isinstance(value, bool):
                    raise ParamError(f"vary: {STRETCHED_STARTS} expected true or false, got {value!r}")
                stretched = value
            elif isinstance(value, Mapping):
                unknown = sorted(set(value) - {"spread", "kind"})
                if unknown or "spread" not in value:
                    raise ParamError(f"vary: {name} expected a table with 'spread' (and 'kind'), got {dict(value)!r}")
                out.append(Variation(str(name), value["spread"], str(value.get("kind", ""))))
            else:
                out.append(Variation(str(name), value))
    else:
        raise TypeError(f"vary: expected text, a mapping or a VariationSpec, got {type(spec).__name__}")
    return VariationSpec(tuple(out), stretched_starts=stretched)
