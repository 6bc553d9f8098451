"""What ships with the toolkit -- gain sets, scenarios, formations -- and how a name is found.

The shipped files are package data (:mod:`importlib.resources`), so they load the same from a
source checkout, an editable install and a wheel installed anywhere. ``gains/`` stays at the top
of the checkout, as the design card has it, and is mapped into the package as
``vrs_symbolic.gains`` (``package-dir`` in ``setup.py``).

A name resolves to, in order: an existing file given by path; for gain sets, ``gains/NAME.toml``
in the working folder (a user's own gain files next to their scripts); the shipped file.
"""

from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass
from pathlib import Path as FsPath

from vrs_symbolic.errors import ParamError

__all__ = ["KINDS", "shipped_folder", "shipped", "find_toml", "describe_shipped"]


@dataclass(frozen=True)
class _Kind:
    package: str  # the package that holds the shipped files
    what: str  # how errors name one
    user_folder: str | None  # a folder of the working directory searched before the shipped files


KINDS = {
    "gains": _Kind("vrs_symbolic.gains", "gain set", "gains"),
    "scenario": _Kind("vrs_symbolic.scenarios", "scenario", None),
    "formation": _Kind("vrs_symbolic.formations", "formation", None),
}


def _kind(kind: str) -> _Kind:
    try:
        return KINDS[kind]
    except KeyError:
        raise ValueError(f"kind: expected one of {tuple(KINDS)}, got {kind!r}") from None


def shipped_folder(kind: str) -> FsPath:
    """The folder of the shipped files of ``kind`` ("gains", "scenario" or "formation").

    Found from the package's import spec, without importing it (``importlib.resources.files``
    would run ``vrs_symbolic/scenarios/__init__.py`` and with it numpy and casadi: ``vrs list``
    would take 0.4 s instead of 0.1 s).
    """
    spec = importlib.util.find_spec(_kind(kind).package)
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError(f"shipped_folder: the package {_kind(kind).package} is not installed as a folder")
    return FsPath(list(spec.submodule_search_locations)[0])


def shipped(kind: str) -> list[str]:
    """Names of the shipped files of ``kind``, sorted (what ``vrs list KIND`` prints).

    Parameters
    ----------
    kind : {"gains", "scenario", "formation"}
        What to list.

    Returns
    -------
    list of str
        The names, each loadable by name from any folder.
    """
    return sorted(p.stem for p in shipped_folder(kind).glob("*.toml"))


def _folders(kind: str) -> list[FsPath]:
    k = _kind(kind)
    folders = [FsPath.cwd() / k.user_folder] if k.user_folder else []
    return folders + [shipped_folder(kind)]


def find_toml(kind: str, name_or_path: str | os.PathLike) -> FsPath:
    """The TOML file a name or path stands for (module doc); a clear error listing the known names.

    Raises
    ------
    ValueError
        No such file; the message names the argument, the value and the known names.
    """
    k = _kind(kind)
    if isinstance(name_or_path, bool) or not isinstance(name_or_path, (str, os.PathLike)):
        raise TypeError(f"{kind}: expected a name or a path to a .toml file, got {name_or_path!r}")
    candidate = FsPath(name_or_path)
    if candidate.is_file():
        return candidate
    if candidate.exists():
        raise ValueError(f"{kind}: {str(name_or_path)!r} is not a file (a folder?); expected a .toml file or a name")
    stem = candidate.stem if candidate.suffix == ".toml" else str(name_or_path)
    if candidate.suffix != ".toml" or len(candidate.parts) == 1:
        for folder in _folders(kind):
            path = folder / f"{stem}.toml"
            if path.is_file():
                return path
    known = sorted({p.stem for folder in _folders(kind) if folder.is_dir() for p in folder.glob("*.toml")})
    raise ParamError(f"{kind}: unknown {k.what} {str(name_or_path)!r}; known {k.what}s: {known} "
                     "(or a path to a .toml file)")


def describe_shipped() -> str:
    """A listing of everything that ships, one kind per paragraph (``vrs list``)."""
    lines = []
    for kind, k in KINDS.items():
        lines.append(f"{k.what}s ({shipped_folder(kind)}):")
        lines.extend(f"  {name}" for name in shipped(kind))
    return "\n".join(lines)
