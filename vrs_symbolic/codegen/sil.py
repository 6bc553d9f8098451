"""Software in the loop: the generated C module controller stepping the simulated plant.

:func:`c_module_step` builds the bundle of a run's law options once (cached next to the
compiled Functions, keyed by the bundle's graph digest and precision) as the host shared
library and returns its ``module_step`` with the signature of the CasADi Function:

* ``"double"``: ``casadi.external`` on the shared library (a casadi Function the loop calls
  like its own controller);
* ``"float"``: the ``casadi_real = float`` build through ctypes (:class:`~.native.NativeBundle`),
  which the simulator wraps as a Callback.

Every module gets its own controller state: the state is an input and an output of
``module_step`` (the loop carries it per module), the C keeps none.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from pathlib import Path

import casadi as ca

from vrs_symbolic.codegen.bundle import PRECISIONS, BundleConfig, render_bundle, write_bundle
from vrs_symbolic.codegen.functions import ExportOptions
from vrs_symbolic.codegen.native import NativeBundle, build_shared_library
from vrs_symbolic.symbolic.controllers import LawOptions

__all__ = ["CONTROLLERS", "c_module_step", "controller_label", "export_options_of"]

#: ``vrs simulate --controller``: the CasADi Functions, or the generated C.
CONTROLLERS = ("casadi", "c")


def controller_label(controller: str, precision: str | None) -> str:
    """``metrics.json``'s ``config.controller``: ``"casadi"``, ``"c-double"`` or ``"c-float"``."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {CONTROLLERS}, got {controller!r}")
    if controller == "casadi":
        if precision is not None:
            raise ValueError(f"precision: applies to --controller c only, got {precision!r} with 'casadi'")
        return "casadi"
    precision = precision or "double"
    if precision not in PRECISIONS:
        raise ValueError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
    return f"c-{precision}"


def export_options_of(options: LawOptions) -> ExportOptions:
    if not isinstance(options, LawOptions):
        raise TypeError(f"options: expected a LawOptions, got {type(options).__name__}")
    fields = {f.name: getattr(options, f.name) for f in dataclasses.fields(LawOptions)}
    try:
        return ExportOptions(**fields)
    except ValueError as exc:
        raise ValueError(f"--controller c: the run's law cannot be exported ({exc})") from None


def c_module_step(options: LawOptions, precision: str = "double", cache: str | os.PathLike | None = None):
    """The generated C ``module_step`` for ``options`` (built once, then loaded from ``cache``).

    Parameters
    ----------
    options : LawOptions
        The run's law options (the paper's controller with the exact sgn and a shippable mapping).
    precision : {"double", "float"}
        The bundle's ``casadi_real``.
    cache : path-like, optional
        Folder of the built bundles (default: the compile cache, ``$VRS_CACHE_DIR``).

    Returns
    -------
    casadi.Function or callable
        ``module_step(q, V, q_r, V_r, ctrl_state, gains, model, dt)`` of the C.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
    bundle = render_bundle(BundleConfig(precision=precision, options=export_options_of(options)))
    if cache is None:
        from vrs_symbolic.sim.compiled import cache_dir

        cache = cache_dir()
    folder = Path(cache) / f"c_bundle_{precision}_{bundle.provenance['bundle_graph_sha256'][:16]}"
    library = next(iter(sorted((folder / "build-pic").glob("lib*bundle.so"))), None) if folder.is_dir() else None
    if library is None:
        # build in a private folder, then one rename: a concurrent build or a crash never leaves half a bundle
        Path(cache).mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=cache))
        try:
            write_bundle(bundle, staging / "src")
            build_shared_library(staging / "src", staging / "bundle")  # the sources and build-pic/
            try:
                os.rename(staging / "bundle", folder)
            except OSError:  # another process won: use its build
                pass
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        library = next(iter(sorted((folder / "build-pic").glob("lib*bundle.so"))))
    name = f"{bundle.config.prefix}module_step"
    if precision == "double":
        return ca.external(name, str(library))
    return NativeBundle(library, bundle.config.prefix, precision, bundle.functions).function("module_step")
