"""The generated C as Python callables (ctypes), for closed-loop parity with the simulation.

:func:`load_bundle` builds the bundle's shared library (``make shared``, the same strict flags
as every other build) and wraps each exported function in a callable with the signature of the
CasADi Function it was generated from: ``module_step_c(q, V, q_r, V_r, ctrl_state, gains, model,
dt) -> (tau, ctrl_state_next, V_c, e, s, tau_cmd)``, each output a 1-D numpy array. It plugs
into ``vrs_symbolic.sim.simulate(..., module_loop="python", module_step=module_step_c)``.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["NativeBundle", "load_bundle", "build_shared_library"]


def build_shared_library(bundle_dir: str | Path, work_dir: str | Path | None = None, make: str = "make") -> Path:
    """Copy the bundle to ``work_dir`` (a new temp folder by default), ``make shared`` there.

    The bundle folder itself is left untouched (no build products in it).
    """
    bundle_dir = Path(bundle_dir)
    manifest = bundle_dir / "MANIFEST.json"
    if not manifest.exists():
        raise FileNotFoundError(f"{bundle_dir} is not a vrs codegen bundle (no MANIFEST.json)")
    work = Path(work_dir) if work_dir is not None else Path(tempfile.mkdtemp(prefix="vrs_native_"))
    work.mkdir(parents=True, exist_ok=True)
    for item in bundle_dir.iterdir():
        if item.is_file():
            shutil.copy2(item, work / item.name)
    proc = subprocess.run([make, "-C", str(work), "shared"], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"make shared failed in {work}: {proc.stderr.strip()[-2000:]}")
    libs = sorted((work / "build-pic").glob("lib*bundle.so"))
    if not libs:  # pragma: no cover - Makefile out of step
        raise RuntimeError(f"make shared produced no library in {work / 'build-pic'}")
    return libs[0]


class NativeBundle:
    """The exported functions of a built shared library as numpy-in, numpy-out callables."""

    def __init__(self, library: str | Path, prefix: str, precision: str, functions):
        self.library_path = Path(library)
        self.prefix = prefix
        self.precision = precision
        self._lib = ctypes.CDLL(str(self.library_path))
        self._real = ctypes.c_double if precision == "double" else ctypes.c_float
        self._dtype = np.float64 if precision == "double" else np.float32
        self._functions = {f.key: f for f in functions}
        for key in self._functions:
            real_size = getattr(self._lib, f"{prefix}{key}_casadi_real_size")
            int_size = getattr(self._lib, f"{prefix}{key}_casadi_int_size")
            real_size.restype = int_size.restype = ctypes.c_int
            widths = {ctypes.sizeof(t): t for t in (ctypes.c_int, ctypes.c_longlong)}
            if real_size() != ctypes.sizeof(self._real) or int_size() not in widths:
                raise RuntimeError(
                    f"{self.library_path}: {prefix}{key} was built with casadi_real of {real_size()} bytes and "
                    f"casadi_int of {int_size()} bytes; expected {ctypes.sizeof(self._real)} and one of {sorted(widths)}"
                )
            self._int = widths[int_size()]  # long long in `make shared` (CasADi's), int elsewhere

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self._functions)

    def function(self, key: str):
        """Callable ``f(*inputs) -> tuple(outputs)`` of exported function ``key``."""
        exported = self._functions[key]
        f = exported.function
        c_fn = getattr(self._lib, f"{self.prefix}{key}")
        real_p = ctypes.POINTER(self._real)
        c_fn.restype = ctypes.c_int
        c_fn.argtypes = [ctypes.POINTER(real_p), ctypes.POINTER(real_p), ctypes.POINTER(self._int), real_p, ctypes.c_int]
        in_sizes = [f.numel_in(i) for i in range(f.n_in())]
        out_sizes = [f.numel_out(j) for j in range(f.n_out())]
        dtype = self._dtype
        name = f"{self.prefix}{key}"

        # the work the generated code asks for (its own {name}_work): zero for the SX laws, the window rows
        # of the path search
        work_fn = getattr(self._lib, f"{self.prefix}{key}_work")
        work_fn.restype = ctypes.c_int
        sizes = [self._int() for _ in range(4)]
        work_fn(*[ctypes.byref(v) for v in sizes])
        iw = (self._int * max(sizes[2].value, 1))()
        w = (self._real * max(sizes[3].value, 1))()

        def call(*inputs):
            if len(inputs) != len(in_sizes):
                raise TypeError(f"{name}: expected {len(in_sizes)} inputs {[f.name_in(i) for i in range(f.n_in())]}, got {len(inputs)}")
            buffers = []
            for i, (value, size) in enumerate(zip(inputs, in_sizes)):
                array = np.ascontiguousarray(np.asarray(value, dtype=float).ravel(), dtype=dtype)
                if array.size != size:
                    raise ValueError(f"{name}: input {f.name_in(i)} needs {size} values, got {array.size}")
                buffers.append(array)
            outputs = [np.zeros(size, dtype=dtype) for size in out_sizes]
            arg = (real_p * len(buffers))(*[b.ctypes.data_as(real_p) for b in buffers])
            res = (real_p * len(outputs))(*[o.ctypes.data_as(real_p) for o in outputs])
            status = c_fn(arg, res, iw, w, 0)
            if status != 0:
                raise RuntimeError(f"{name} returned {status}")
            return tuple(o.astype(np.float64) for o in outputs)

        call.__name__ = f"{key}_c"
        call.__doc__ = f"The generated C {name} ({self.precision}) with the signature of the CasADi Function {f.name()}."
        return call


def load_bundle(bundle_dir: str | Path, work_dir: str | Path | None = None) -> NativeBundle:
    """Build the bundle in ``bundle_dir`` as a shared library and load it.

    The prefix, precision and law variants are read from the bundle's ``MANIFEST.json`` and the
    exported Functions rebuilt with the same options, so the callables are marshalled exactly as
    the C reads its inputs.
    """
    import json

    from vrs_symbolic.codegen.functions import ExportOptions, exported_functions

    record = json.loads((Path(bundle_dir) / "MANIFEST.json").read_text())["provenance"]
    export_options = ExportOptions.from_description(record["options"])
    library = build_shared_library(bundle_dir, work_dir)
    return NativeBundle(library, record["prefix"], record["precision"], exported_functions(export_options))
