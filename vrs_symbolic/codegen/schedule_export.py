"""C export of a slot schedule (issue 21): the module computes its moving slot on board.

:func:`export_schedule_c` writes, into a folder, the generated C of
:func:`~vrs_symbolic.symbolic.deformation.scheduled_slot_function` (one per window length K:
``scheduled_slot_k{K}(s, s_dot, s_ddot, breaks, coeffs_x, coeffs_y, theta_nominal) -> slot[6]``,
casadi's calling convention, allocation free) and ``schedule_data.c``/``.h`` holding each window's
breaks and every module's cubic coefficients (column-major, as the Function takes them), and
checks parity: the C, compiled as a shared library (``cc``), against the CasADi Function on
stations, midpoints and points outside the window.

Two profiles, as ``vrs codegen``'s bundle: ``double`` (the host's) and ``float`` (the MCU's:
``casadi_real`` = float, f-suffixed math and literals, compiled with
``-Werror=double-promotion``). The parity of the float C is measured on inputs rounded to float
before both evaluations (:data:`PARITY_TOLERANCES`: largest |C - CasADi| / max(1, |CasADi|)).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from vrs_symbolic.params import ParamError, atomic_write_text

__all__ = ["export_schedule_c", "schedule_parity", "PRECISIONS", "PARITY_TOLERANCES"]

#: The C profiles: ``casadi_real`` double (host) or float (MCU).
PRECISIONS = ("double", "float")
#: Largest |C - CasADi| / max(1, |CasADi|) of :func:`schedule_parity` a profile passes with (the
#: float profile's inputs rounded to float first: what remains is float arithmetic, a few ulps
#: of the arc length s ~ 100 m times the slot's slope).
PARITY_TOLERANCES = {"double": 1e-12, "float": 1e-5}


def _c_array(name: str, values, precision: str = "double") -> str:
    flat = np.asarray(values, float).ravel(order="F")
    suffix = "F" if precision == "float" else ""
    body = ", ".join(repr(float(v)) + suffix for v in flat)
    return f"const casadi_real {name}[{len(flat)}] = {{{body}}};"


def _check_precision(precision) -> str:
    if precision not in PRECISIONS:
        raise ParamError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
    return precision


def export_schedule_c(schedule, out_dir, *, prefix: str = "vrs_", precision: str = "double") -> list[Path]:
    """Write the C of ``schedule``'s slot interpolation into ``out_dir``; returns the files.

    Parameters
    ----------
    schedule : SlotSchedule
    out_dir : path
        Created if missing.
    prefix : str
        Prefix of every C symbol and file.
    precision : {"double", "float"}
        ``casadi_real`` of the generated code and the data (float: f-suffixed math and literals).

    Raises
    ------
    ParamError
        ``prefix`` that is not a C identifier prefix; an unknown ``precision``; a schedule
        without windows.
    """
    if not isinstance(prefix, str) or not (prefix == "" or prefix.replace("_", "a").isalnum()) or prefix[:1].isdigit():
        raise ParamError(f"prefix: expected a C identifier prefix (letters, digits, '_'), got {prefix!r}")
    _check_precision(precision)
    if not schedule.windows:
        raise ParamError("schedule: no window to export (the fixed formation needs no interpolation)")
    from vrs_symbolic.schedule.schedule import _scheduled_slot

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    for K in sorted({len(w.stations) for w in schedule.windows}):
        f = _scheduled_slot(K)
        name = f"{prefix}{f.name()}"
        with tempfile.TemporaryDirectory() as tmp:
            opts = {"with_header": True, "prefix": prefix, "casadi_int": "int"}
            if precision == "float":
                opts["casadi_real"] = "float"
            cg = ca.CodeGenerator(f"{name}.c", opts)
            cg.add(f)
            cg.generate(tmp + os.sep)
            for suffix in (".c", ".h"):
                target = out / f"{name}{suffix}"
                text = (Path(tmp) / f"{name}{suffix}").read_text()
                if precision == "float" and suffix == ".c":
                    from vrs_symbolic.codegen.postprocess import to_float_profile

                    text = to_float_profile(text)
                atomic_write_text(target, text)
                files.append(target)
    nominal_theta = np.arctan2(schedule.nominal[:, 1], schedule.nominal[:, 0])
    lines = [f'#include "{prefix}schedule_data.h"', ""]
    header = ["/* slot schedule data written by vrs_symbolic.codegen.schedule_export: per window its breaks (m) and, per module,",
              "   the cubic coefficients of x and y (4 x (K-1), column-major), the inputs of scheduled_slot_k<K> */",
              "#ifndef casadi_real", f"#define casadi_real {precision}", "#endif",
              f"#define {prefix.upper()}SCHEDULE_WINDOWS {len(schedule.windows)}",
              f"#define {prefix.upper()}SCHEDULE_MODULES {len(schedule.names)}"]
    for i, n in enumerate(schedule.names):
        lines.append(f"/* module {i}: {n} */")
    lines.append(_c_array(f"{prefix}theta_nominal", nominal_theta, precision))
    header.append(f"extern const casadi_real {prefix}theta_nominal[{len(schedule.names)}];")
    for j, w in enumerate(schedule.windows):
        K = len(w.stations)
        lines.append(_c_array(f"{prefix}window{j}_breaks", w.stations, precision))
        header.append(f"#define {prefix.upper()}WINDOW{j}_STATIONS {K}")
        header.append(f"extern const casadi_real {prefix}window{j}_breaks[{K}];")
        for i in range(len(schedule.names)):
            cx, cy = w.coefficients(i)
            for axis, c in (("x", cx), ("y", cy)):
                lines.append(_c_array(f"{prefix}window{j}_m{i}_coeffs_{axis}", c, precision))
                header.append(f"extern const casadi_real {prefix}window{j}_m{i}_coeffs_{axis}[{c.size}];")
    atomic_write_text(out / f"{prefix}schedule_data.c", "\n".join(lines) + "\n")
    atomic_write_text(out / f"{prefix}schedule_data.h", "\n".join(header) + "\n")
    files += [out / f"{prefix}schedule_data.c", out / f"{prefix}schedule_data.h"]
    return files


def _c_function(lib, name: str, real):
    """The generated function ``name`` of a loaded library, called the CasADi way (ctypes)."""
    import ctypes

    f = getattr(lib, name)
    f.restype = ctypes.c_int
    work = getattr(lib, f"{name}_work")
    work.restype = ctypes.c_int
    sz = [ctypes.c_int(0) for _ in range(4)]
    work(*(ctypes.byref(x) for x in sz))
    n_arg, n_res, n_iw, n_w = (max(int(x.value), 1) for x in sz)

    def call(inputs, n_out: int) -> np.ndarray:
        bufs = [(real * len(v))(*v) for v in inputs]
        arg = (ctypes.POINTER(real) * n_arg)(*[ctypes.cast(b, ctypes.POINTER(real)) for b in bufs])
        out = (real * n_out)()
        res = (ctypes.POINTER(real) * n_res)(ctypes.cast(out, ctypes.POINTER(real)))
        iw, w = (ctypes.c_int * n_iw)(), (real * n_w)()
        if f(arg, res, iw, w, 0) != 0:
            raise RuntimeError(f"{name} returned non-zero")
        return np.array(out[:], float)

    return call


def schedule_parity(schedule, c_dir, *, prefix: str = "vrs_", cc: str | None = None, precision: str = "double") -> float:
    """Largest |C - CasADi| / max(1, |CasADi|) of the exported slot interpolation over the schedule's windows and modules.

    Compiles each ``scheduled_slot_k{K}.c`` of ``c_dir`` (written by :func:`export_schedule_c` at
    ``precision``) into a shared library, calls it through ``ctypes`` and compares with the
    CasADi Function at the stations, midway between them and 1 m outside the window. Float:
    the inputs are rounded to float before both evaluations; compiled with
    ``-Werror=double-promotion`` (no double arithmetic left). Compare with
    :data:`PARITY_TOLERANCES`. Raises OSError without a C compiler.
    """
    import ctypes

    from vrs_symbolic.schedule.schedule import _scheduled_slot

    _check_precision(precision)
    compiler = cc or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise OSError("no C compiler (cc, gcc) on PATH: cannot check the parity of the generated C")
    real = ctypes.c_float if precision == "float" else ctypes.c_double
    rounded = (lambda v: np.asarray(v, np.float32).astype(float)) if precision == "float" else (lambda v: np.asarray(v, float))
    flags = ["-Werror=double-promotion", "-Wdouble-promotion"] if precision == "float" else []
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(c_dir) / f"{prefix}schedule_data.c"
        if data.exists():  # the data compiles at the profile (float: no double literal left)
            done = subprocess.run([compiler, "-c", *flags, "-o", str(Path(tmp) / "data.o"), str(data)],
                                  capture_output=True, text=True)
            if done.returncode != 0:
                raise RuntimeError(f"{data.name} ({precision}) does not compile: {done.stderr.strip()[:400]}")
        for w in schedule.windows:
            K = len(w.stations)
            f = _scheduled_slot(K)
            name = f"{prefix}{f.name()}"
            lib = Path(tmp) / f"{name}.so"
            if not lib.exists():
                done = subprocess.run([compiler, "-O2", "-shared", "-fPIC", *flags, "-o", str(lib),
                                       str(Path(c_dir) / f"{name}.c"), "-lm"], capture_output=True, text=True)
                if done.returncode != 0:
                    raise RuntimeError(f"{name}.c ({precision}) does not compile: {done.stderr.strip()[:400]}")
            call = _c_function(ctypes.CDLL(str(lib)), f.name(), real)
            s_all = np.concatenate([w.stations, 0.5 * (w.stations[1:] + w.stations[:-1]),
                                    [w.s_start - 1.0, w.s_end + 1.0]])
            for i in range(len(schedule.names)):
                cx, cy = w.coefficients(i)
                th0 = float(np.arctan2(schedule.nominal[i, 1], schedule.nominal[i, 0]))
                for s in s_all:
                    args = [rounded(np.ravel(a, order="F")) for a in ([s], [0.9], [0.05], w.stations, cx, cy, [th0])]
                    ref = np.array(f(args[0][0], args[1][0], args[2][0], args[3], args[4].reshape(cx.shape, order="F"),
                                     args[5].reshape(cy.shape, order="F"), args[6][0])).ravel()
                    got = call(args, len(ref))
                    worst = max(worst, float(np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref)))))
    return worst
