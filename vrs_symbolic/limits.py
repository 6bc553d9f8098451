"""Every numeric bound on the sizes the CLI and the Python API accept, in one place.

A size that is too large does not fail: it runs for hours or fills the memory. Each bound
below is checked before any work starts, and the message names the bound (``limit
verify.n_samples = 10000000``) so that the user knows what was refused and where it is set.
``vrs list limits`` prints this table; README cites it.

The values are far above what any shipped scenario, test or report uses (they guard against a
typo such as ``--trials 1e9``, not against real work); raise one here if a real job needs it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from vrs_symbolic.params import ParamError

__all__ = ["Limit", "LIMITS", "limit", "check_count", "check_range", "check_campaign", "check_formation_size",
           "describe_limits"]


@dataclass(frozen=True)
class Limit:
    """One bound: the largest (and smallest) value of an input, and what it applies to."""

    name: str
    maximum: float
    minimum: float
    applies_to: str
    unit: str = ""

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"limit {self.name} = [{self.minimum:g}, {self.maximum:g}]{unit}"


def _table(*rows: Limit) -> dict[str, Limit]:
    return {row.name: row for row in rows}


#: name -> bound
LIMITS: dict[str, Limit] = _table(
    Limit("verify.n_samples", 10**7, 1, "vrs verify --samples; verify(n_samples=)"),
    Limit("verify.n_starts", 10**4, 0, "vrs verify --starts; verify(n_starts=)"),
    Limit("verify.substeps", 1000, 1, "vrs verify --substeps; verify(substeps=): RK4 substeps per control period"),
    Limit("campaign.trials", 10**7, 1, "vrs campaign --trials; CampaignSpec.trials"),
    Limit("workers", 64, 1, "--workers of campaign, landscape and tune (processes or dask workers)"),
    Limit("animate.dpi", 600, 10, "vrs animate --dpi; animate_run(dpi=)", "dots per inch"),
    Limit("animate.frames", 10**4, 1, "vrs animate --frames; animate_run(max_frames=)"),
    Limit("animate.fps", 100, 0.1, "vrs animate --fps; animate_run(fps=)", "frames per second"),
    Limit("landscape.grid_points", 10**5, 1, "vrs landscape --points N: N ** (number of gains) grid points"),
    Limit("landscape.points", 1000, 2, "vrs landscape --points (values per gain)"),
    Limit("tune.popsize", 1000, 2, "vrs tune --popsize (CMA-ES population)"),
    Limit("formation.modules", 16, 1, "modules of a formation (its [[slot]] entries)"),
    Limit("formation.links", 64, 0, "links of a formation (its [[link]] entries)"),
    Limit("codegen.prefix_length", 32, 1, "vrs codegen --prefix (characters)"),
    Limit("dask.connect_timeout_s", 20, 20, "connecting to a dask scheduler and its handshake (then exit 2)", "s"),
)


def limit(name: str) -> Limit:
    """The bound called ``name`` (KeyError for a name not in :data:`LIMITS`)."""
    return LIMITS[name]


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_count(argument: str, value, name: str) -> int:
    """``value`` as an int within the bound ``name``.

    Raises
    ------
    TypeError
        ``value`` is not a number.
    ValueError
        Not a whole number, or outside the bound (the message names ``argument``, the value
        and the bound).
    """
    bound = LIMITS[name]
    if not _is_number(value):
        raise TypeError(f"{argument}: expected an integer, got {type(value).__name__}: {value!r:.60}")
    try:
        whole = math.isfinite(value) and int(value) == value
    except (OverflowError, ValueError):
        whole = False
    if not whole:
        raise ValueError(f"{argument}: expected a whole number, got {value!r:.60}")
    if not bound.minimum <= value <= bound.maximum:
        raise ParamError(f"{argument}: {value!r:.60} is outside {bound.text()} ({bound.applies_to}; "
                         "vrs list limits)")
    return int(value)


def check_range(argument: str, value, name: str) -> float:
    """``value`` as a finite float within the bound ``name`` (TypeError/ValueError as :func:`check_count`)."""
    bound = LIMITS[name]
    if not _is_number(value):
        raise TypeError(f"{argument}: expected a number, got {type(value).__name__}: {value!r:.60}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not (math.isfinite(x) and bound.minimum <= x <= bound.maximum):
        raise ParamError(f"{argument}: {value!r:.60} is outside {bound.text()} ({bound.applies_to}; "
                         "vrs list limits)")
    return x


def check_campaign(*, trials, workers=None, dask=None) -> None:
    """The sizes of a campaign, before its folder is touched."""
    check_count("trials", trials, "campaign.trials")
    if workers is not None:
        check_count("workers", workers, "workers")


def check_formation_size(where: str, n_modules: int, n_links: int) -> None:
    """A formation's modules and links within :data:`LIMITS` (the linked plant grows with both)."""
    check_count(f"{where}: modules", n_modules, "formation.modules")
    check_count(f"{where}: links", n_links, "formation.links")


def describe_limits() -> str:
    """The table of :data:`LIMITS`, one bound a line (``vrs list limits``)."""
    width = max(len(n) for n in LIMITS)
    lines = []
    for row in LIMITS.values():
        unit = f" {row.unit}" if row.unit else ""
        lines.append(f"{row.name:<{width}}  {row.minimum:g} .. {row.maximum:g}{unit}  ({row.applies_to})")
    return "\n".join(lines)
