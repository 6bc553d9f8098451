"""One step of the C export's check (``vrs_symbolic.codegen.check.run_check``): its own module
so that the steps in other files (``codegen.sanitize``) build one without importing the check."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["CheckStep"]


@dataclass
class CheckStep:
    name: str
    status: str  # "ok", "FAIL" or "skipped"
    summary: str
    details: dict = field(default_factory=dict)

    def line(self) -> str:
        return f"[{self.status:>7}] {self.name}: {self.summary}"
