"""The tuner's arguments as a command line spells them: ``"K_x,K_y,K_th"``, ``"K_th=0.1:3"``, ``"1,2,3"``.

The library takes sequences and mappings as well; these turn the command line's strings (and
those) into the checked tuples and dicts :func:`~vrs_symbolic.tune.tuner.prepare_tuning` uses.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from vrs_symbolic.param_blocks import ModuleGains

__all__ = ["DEFAULT_BOUNDS", "DEFAULT_PARAMS", "parse_bounds", "parse_params", "parse_seeds"]

#: The gains tuned unless told otherwise: the kinematic gains of eq (21).
DEFAULT_PARAMS = "K_x,K_y,K_th"
#: Default search box of each ModuleGains entry (the tuner works on log gains, so > 0).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "K_x": (0.01, 20.0),
    "K_y": (0.01, 50.0),
    "K_th": (0.01, 20.0),
    "k_s0": (1e-4, 10.0),
    "k_s1": (1e-5, 1.0),
    "gamma": (1e-3, 50.0),
    "eps_v": (1e-3, 5.0),
    "eps_w": (1e-3, 5.0),
}


def parse_params(params) -> tuple[str, ...]:
    """Tuned gain names from ``"K_x,K_y,K_th"`` or a sequence; checked against ModuleGains.

    Raises
    ------
    ValueError
        Empty, unknown (the known names are listed) or repeated names.
    """
    if isinstance(params, str):
        names = [p.strip() for p in params.split(",") if p.strip()]
    else:
        names = [str(p).strip() for p in (params or [])]
    known = ModuleGains.layout()
    if not names:
        raise ValueError(f"params: no gain named in {params!r}; choose among the ModuleGains fields {', '.join(known)}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"params: unknown gain name(s) {', '.join(unknown)}; known ModuleGains fields: {', '.join(known)}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"params: repeated gain name(s) {', '.join(dup)}")
    return tuple(names)


def parse_bounds(text, params: Sequence[str]) -> dict[str, tuple[float, float]]:
    """Bounds of the tuned gains: the defaults, updated by ``"K_th=0.1:3,K_y=0.5:10"`` or a dict.

    Raises
    ------
    ValueError
        Malformed entry, a name not being tuned, non-positive or empty interval.
    """
    bounds = {p: DEFAULT_BOUNDS[p] for p in params}
    if text is None or text == "":
        items = {}
    elif isinstance(text, Mapping):
        items = dict(text)
    else:
        items = {}
        for part in str(text).split(","):
            part = part.strip()
            if not part:
                continue
            if "=" not in part or ":" not in part.split("=", 1)[1]:
                raise ValueError(f"bounds: expected NAME=LOW:HIGH entries separated by commas, got {part!r}")
            name, rng = part.split("=", 1)
            lo, hi = rng.split(":", 1)
            try:
                items[name.strip()] = (float(lo), float(hi))
            except ValueError:
                raise ValueError(f"bounds: expected LOW and HIGH to be numbers, got {part!r}") from None
    for name, (lo, hi) in items.items():
        if name not in params:
            raise ValueError(f"bounds: expected only tuned gains (params {','.join(params)}), got {name!r}")
        lo, hi = float(lo), float(hi)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"bounds: {name}: expected 0 < LOW < HIGH (the tuner keeps gains positive), got {lo}:{hi}")
        bounds[name] = (lo, hi)
    return bounds


def parse_seeds(text) -> list[int] | None:
    """``"1,2,3"`` -> [1, 2, 3]; None or "" -> None (each scenario's own seed)."""
    if text is None or text == "":
        return None
    if isinstance(text, (list, tuple)):
        return [int(s) for s in text]
    try:
        return [int(s) for s in str(text).split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"seeds: expected comma-separated integers, got {text!r}") from None
