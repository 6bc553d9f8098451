"""A scenario's claims (``[[claim]]`` tables): what a metric of the run should satisfy, checked by the report."""

from __future__ import annotations

import math
from dataclasses import dataclass

from vrs_symbolic.errors import ParamError

__all__ = ["CLAIM_OPS", "Claim"]

#: Comparison operators of a claim. ``"same_sign"``: a signed figure (e.g. a mean velocity error)
#: holds when it has the reference's sign and a magnitude within ``factor`` (> 1) of its own, both
#: ways: |ref| / factor <= |measured| <= factor |ref|. ``"between"``: the measured figure lies in
#: ``band`` = [low, high]; against another scenario (``compare_to``) the band bounds the ratio
#: measured / (factor x reference), e.g. [1/3, 3] for "no significant variation".
CLAIM_OPS = ("<=", "<", ">=", ">", "same_sign", "between")


@dataclass(frozen=True)
class Claim:
    """A statement of the paper (or a target) about a metric, checked in the report.

    ``source`` starting with ``"paper"`` marks a claim of the paper; anything else (e.g.
    ``"target (issue 3)"``) is a target of the toolkit, reported in a table of its own.
    """

    text: str
    source: str = "paper"
    metric: str | None = None
    op: str | None = None
    value: float | None = None
    compare_to: str | None = None  # another scenario whose same metric is the reference
    factor: float = 1.0  # the reference (value or compare_to's metric) is multiplied by this
    band: tuple[float, float] | None = None  # op "between": [low, high] of the figure (or of the ratio)

    def __post_init__(self) -> None:
        if isinstance(self.factor, bool) or not isinstance(self.factor, (int, float)) or not math.isfinite(self.factor):
            raise ParamError(f"claim {self.text!r}: factor must be a finite number, got {self.factor!r}")
        object.__setattr__(self, "factor", float(self.factor))
        if self.op is not None and self.op not in CLAIM_OPS:
            raise ParamError(f"claim {self.text!r}: op must be one of {CLAIM_OPS}, got {self.op!r}")
        if self.op == "same_sign" and not self.factor > 1:
            raise ParamError(f"claim {self.text!r}: op 'same_sign' needs factor > 1 (the magnitude within that "
                             f"factor of the reference, both ways), got {self.factor!r}")
        if self.band is not None:
            band = self.band
            ok = (isinstance(band, (list, tuple)) and len(band) == 2
                  and all(isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b) for b in band)
                  and band[0] < band[1])
            if not ok:
                raise ParamError(f"claim {self.text!r}: band must be [low, high] with finite low < high, got {band!r}")
            object.__setattr__(self, "band", (float(band[0]), float(band[1])))
        if (self.op == "between") != (self.band is not None):
            raise ParamError(f"claim {self.text!r}: op 'between' and band go together, got op {self.op!r} and "
                             f"band {self.band!r}")

    @property
    def from_paper(self) -> bool:
        """A claim of the paper (else a target of the toolkit)."""
        return self.source.lower().startswith("paper")

    def holds(self, measured: float | None, reference: float | None = None) -> bool | None:
        if self.metric is None or self.op is None or measured is None:
            return None
        if self.op == "between" and not self.compare_to:
            return bool(self.band[0] <= measured <= self.band[1])
        ref = reference if self.compare_to else self.value
        if ref is None:
            return None
        if self.op == "between":  # the ratio to the other scenario's figure
            if ref * self.factor == 0:
                return None
            return bool(self.band[0] <= measured / (ref * self.factor) <= self.band[1])
        if self.op == "same_sign":
            size = abs(ref)
            return bool(math.copysign(1.0, measured) == math.copysign(1.0, ref)
                        and size / self.factor <= abs(measured) <= self.factor * size)
        ref = ref * self.factor
        return {"<=": measured <= ref, "<": measured < ref, ">=": measured >= ref, ">": measured > ref}[self.op]
