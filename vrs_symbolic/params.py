"""Gain files: TOML reading and writing of the frozen parameter dataclasses.

The dataclasses are :mod:`vrs_symbolic.param_blocks` and :mod:`vrs_symbolic.gain_set`, the
atomic writes :mod:`vrs_symbolic.files`; both are re-exported here, the public place to
import them from.

A gain file (``gains/NAME.toml``) has the tables ``[pursuit]``, ``[module]``,
``[admittance]``, ``[model]`` (the nominal module model the controller uses) and ``[plant]``
(how the simulated plant differs from it), plus optional ``[provenance]``, ``[rate_aware]``
and ``[robust]`` tables; missing tables or keys take the defaults of the dataclasses.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path as FsPath
from typing import Any, Mapping

import numpy as np

from vrs_symbolic.catalog import find_toml
from vrs_symbolic.errors import ParamError
from vrs_symbolic.files import REPO_ROOT, atomic_output, atomic_write_bytes, atomic_write_text, display_path
from vrs_symbolic.gain_set import GainSet
from vrs_symbolic.param_blocks import (AdmittanceParams, ModelParams, ModuleGains, NmpcGains, NmpcOptions, ParamBlock,
                                       PlantParams, PursuitGains, RateAwareGains, RateAwareOptions, RobustGains,
                                       RobustOptions)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 (tomli is a dependency there)
    import tomli as tomllib

__all__ = [
    "ParamError",
    "ParamBlock",
    "PursuitGains",
    "ModuleGains",
    "AdmittanceParams",
    "ModelParams",
    "PlantParams",
    "RateAwareGains",
    "RateAwareOptions",
    "RobustGains",
    "RobustOptions",
    "NmpcGains",
    "NmpcOptions",
    "GainSet",
    "load_gains",
    "save_gains",
    "read_toml",
    "dumps_toml",
    "resolve_gains_path",
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_output",
    "display_path",
    "REPO_ROOT",
]


def resolve_gains_path(name_or_path: str | os.PathLike) -> FsPath:
    """Find a gain file: an existing path, else ``gains/NAME.toml`` in the cwd, else the shipped one."""
    return find_toml("gains", name_or_path)


def read_toml(path: str | os.PathLike, what: str) -> dict:
    """Parse a TOML file; a syntax error becomes a ParamError naming ``what`` and the file."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{what}: {path} is not valid TOML: {' '.join(str(exc).split())[:200]}") from None
    except UnicodeDecodeError as exc:
        raise ParamError(f"{what}: {path} is not a UTF-8 text file (a TOML file is text; byte {exc.start} "
                         "is not UTF-8)") from None
    except IsADirectoryError:
        raise ParamError(f"{what}: {path} is a folder; expected a TOML file") from None
    except OSError as exc:
        raise ParamError(f"{what}: cannot read {path} ({exc.strerror or exc})") from None


def load_gains(name_or_path: str | os.PathLike = "paper") -> GainSet:
    """Load a :class:`~vrs_symbolic.params.GainSet` from ``gains/NAME.toml`` or a TOML file path.

    Parameters
    ----------
    name_or_path : str or path-like, default "paper"
        A gain set name (``vrs list gains``; a ``gains/NAME.toml`` in the working folder is
        found first) or a TOML file.

    Returns
    -------
    GainSet
        Every table checked; unknown tables or keys are errors.
    """
    path = resolve_gains_path(name_or_path)
    return GainSet.from_dict(read_toml(path, "gains"), source=str(path))


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.floating, np.integer)):
        return repr(float(value)) if isinstance(value, (float, np.floating)) else str(int(value))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ParamError(f"save_gains: cannot write value {value!r} of type {type(value).__name__} to TOML")


def dumps_toml(data: Mapping[str, Mapping[str, Any]]) -> str:
    """Minimal TOML writer for tables of scalars, strings and flat lists (and one nesting level)."""
    lines: list[str] = []
    for table, values in data.items():
        lines.append(f"[{table}]")
        nested = {}
        for key, value in values.items():
            if isinstance(value, Mapping):
                nested[key] = value
                continue
            lines.append(f"{key} = {_toml_value(value)}")
        for key, sub in nested.items():
            lines.append("")
            lines.append(f"[{table}.{key}]")
            for k2, v2 in sub.items():
                lines.append(f"{k2} = {_toml_value(v2)}")
        lines.append("")
    return "\n".join(lines)


def save_gains(gains: GainSet, path: str | os.PathLike) -> None:
    """Write a gain file atomically (round-trips with :func:`~vrs_symbolic.params.load_gains`).

    Parameters
    ----------
    gains : GainSet
        The gain set.
    path : str or path-like
        The TOML file (replaced atomically).
    """
    atomic_write_text(path, dumps_toml(gains.to_dict()))
