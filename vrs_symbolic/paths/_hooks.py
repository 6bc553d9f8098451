"""Late-bound constructors of :class:`~vrs_symbolic.paths.geometry.Path`.

``Path.from_csv``, ``Path.from_spec`` and ``Path.save_csv`` are conveniences over the CSV reader
(:mod:`.io`) and the spec builders (:mod:`.builders`), which construct Paths and so import
:mod:`.geometry`. They register here when :mod:`vrs_symbolic.paths` is imported (which any
import of :mod:`.geometry` runs first), so that geometry does not import the modules that build
its objects (no import cycle).
"""

from __future__ import annotations

from typing import Callable

_HOOKS: dict[str, Callable] = {}


def register(name: str, fn: Callable) -> None:
    """Register ``fn`` as the hook ``name`` (``"read_csv"``, ``"save_csv"``, ``"build_path"``)."""
    _HOOKS[name] = fn


def hook(name: str) -> Callable:
    """The function registered as ``name`` (RuntimeError when the package's import did not run)."""
    try:
        return _HOOKS[name]
    except KeyError:
        raise RuntimeError(f"vrs_symbolic.paths: hook {name!r} is not registered (import vrs_symbolic.paths "
                           "before using Path's constructors)") from None
