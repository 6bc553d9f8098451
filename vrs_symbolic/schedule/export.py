"""C export of a slot schedule (issue 21): the module computes its moving slot on board.

:func:`export_schedule_c` writes, into a folder, the generated C of
:func:`~vrs_symbolic.symbolic.deformation.scheduled_slot_function` (one per window length K:
``scheduled_slot_k{K}(s, s_dot, s_ddot, breaks, coeffs_x, coeffs_y, theta_nominal) -> slot[6]``,
casadi's calling convention, allocation free) and ``schedule_data.c``/``.h`` holding each window's
breaks and every module's cubic coefficients (column-major, as the Function takes them), and
checks parity: the C, compiled as a shared library (``cc``), against the CasADi Function on
stations, midpoints and points outside the window.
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

__all__ = ["export_schedule_c", "schedule_parity"]


def _c_array(name: str, values) -> str:
    flat = np.asarray(values, float).ravel(order="F")
    body = ", ".join(repr(float(v)) for v in flat)
    return f"const casadi_real {name}[{len(flat)}] = {{{body}}};"


def export_schedule_c(schedule, out_dir, *, prefix: str = "vrs_") -> list[Path]:
    """Write the C of ``schedule``'s slot interpolation into ``out_dir``; returns the files.

    Raises
    ------
    ParamError
        ``prefix`` that is not a C identifier prefix; a schedule without windows.
    """
    if not isinstance(prefix, str) or not (prefix == "" or prefix.replace("_", "a").isalnum()) or prefix[:1].isdigit():
        raise ParamError(f"prefix: expected a C identifier prefix (letters, digits, '_'), got {prefix!r}")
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
            cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "prefix": prefix})
            cg.add(f)
            cg.generate(tmp + os.sep)
            for suffix in (".c", ".h"):
                target = out / f"{name}{suffix}"
                atomic_write_text(target, (Path(tmp) / f"{name}{suffix}").read_text())
                files.append(target)
    nominal_theta = np.arctan2(schedule.nominal[:, 1], schedule.nominal[:, 0])
    lines = [f'#include "{prefix}schedule_data.h"', ""]
    header = ["/* slot schedule data written by vrs_symbolic.schedule.export: per window its breaks (m) and, per module,",
              "   the cubic coefficients of x and y (4 x (K-1), column-major), the inputs of scheduled_slot_k<K> */",
              "#ifndef casadi_real", "#define casadi_real double", "#endif",
              f"#define {prefix.upper()}SCHEDULE_WINDOWS {len(schedule.windows)}",
              f"#define {prefix.upper()}SCHEDULE_MODULES {len(schedule.names)}"]
    for i, n in enumerate(schedule.names):
        lines.append(f"/* module {i}: {n} */")
    lines.append(_c_array(f"{prefix}theta_nominal", nominal_theta))
    header.append(f"extern const casadi_real {prefix}theta_nominal[{len(schedule.names)}];")
    for j, w in enumerate(schedule.windows):
        K = len(w.stations)
        lines.append(_c_array(f"{prefix}window{j}_breaks", w.stations))
        header.append(f"#define {prefix.upper()}WINDOW{j}_STATIONS {K}")
        header.append(f"extern const casadi_real {prefix}window{j}_breaks[{K}];")
        for i in range(len(schedule.names)):
            cx, cy = w.coefficients(i)
            for axis, c in (("x", cx), ("y", cy)):
                lines.append(_c_array(f"{prefix}window{j}_m{i}_coeffs_{axis}", c))
                header.append(f"extern const casadi_real {prefix}window{j}_m{i}_coeffs_{axis}[{c.size}];")
    atomic_write_text(out / f"{prefix}schedule_data.c", "\n".join(lines) + "\n")
    atomic_write_text(out / f"{prefix}schedule_data.h", "\n".join(header) + "\n")
    files += [out / f"{prefix}schedule_data.c", out / f"{prefix}schedule_data.h"]
    return files


def schedule_parity(schedule, c_dir, *, prefix: str = "vrs_", cc: str | None = None) -> float:
    """Largest |C - CasADi| of the exported slot interpolation over the schedule's windows and modules.

    Compiles each ``scheduled_slot_k{K}.c`` of ``c_dir`` into a shared library and loads it with
    ``casadi.external``. Raises OSError without a C compiler.
    """
    from vrs_symbolic.schedule.schedule import _scheduled_slot

    compiler = cc or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise OSError("no C compiler (cc, gcc) on PATH: cannot check the parity of the generated C")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for w in schedule.windows:
            K = len(w.stations)
            f = _scheduled_slot(K)
            name = f"{prefix}{f.name()}"
            lib = Path(tmp) / f"{name}.so"
            if not lib.exists():
                subprocess.run([compiler, "-O2", "-shared", "-fPIC", "-o", str(lib), str(Path(c_dir) / f"{name}.c")],
                               check=True, capture_output=True)
            ext = ca.external(f.name(), str(lib))  # the C function keeps the Function's name
            s_all = np.concatenate([w.stations, 0.5 * (w.stations[1:] + w.stations[:-1]),
                                    [w.s_start - 1.0, w.s_end + 1.0]])
            for i in range(len(schedule.names)):
                cx, cy = w.coefficients(i)
                th0 = float(np.arctan2(schedule.nominal[i, 1], schedule.nominal[i, 0]))
                for s in s_all:
                    args = (float(s), 0.9, 0.05, w.stations, cx, cy, th0)
                    worst = max(worst, float(np.max(np.abs(np.array(ext(*args)) - np.array(f(*args))))))
    return worst
