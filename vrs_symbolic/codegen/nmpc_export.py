"""C export of the per-module NMPC (issue 27): its step with the SQP solver inside, and its cost on a Cortex-M4F.

:func:`export_nmpc_c` writes casadi's generated C of
:func:`~vrs_symbolic.symbolic.nmpc.nmpc_step_function` (the MX form: intervals and derivatives
as calls) as ``{prefix}nmpc_step.c`` / ``.h``: the controller step signature of the module
controllers, the ``sqpmethod`` + ``qrqp`` solver and the Gauss-Newton Hessian inside, no
allocation (work vectors from ``{prefix}nmpc_step_work``). The ``float`` profile sets
``casadi_real`` to float (the solver's own constants and math stay as casadi writes them).

:func:`m4_footprint` compiles it for the Cortex-M4F (``arm-none-eabi-gcc``, the flags of the
bundle's ``m4`` step) and reads ``.text`` / ``.data`` / ``.bss``. :func:`instruction_count`
runs a closed loop of the C (the step fed its own predicted state) as a static 32-bit ARM
(Thumb-2, single-precision VFP) binary under ``qemu-arm`` and counts the guest instructions
executed per control period from qemu's translation-block log: an estimate of M4F cycles at
the CPI the caller assumes (an instruction count on ARMv7-A, not a cycle-accurate M4 model).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from vrs_symbolic.params import ModelParams, NmpcGains, NmpcOptions, ParamError, atomic_write_text
from vrs_symbolic.symbolic.nmpc import nmpc_state_layout, nmpc_step_function

__all__ = ["export_nmpc_c", "m4_footprint", "host_closed_loop", "instruction_count", "NMPC_C_NAME", "M4_FLAGS"]

#: The exported Function's C name (without the prefix).
NMPC_C_NAME = "nmpc_step"
M4_FLAGS = "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os"
_ARMHF_FLAGS = "-O2 -static -mthumb -march=armv7-a -mfpu=vfpv4-d16 -mfloat-abi=hard"


def _named_step(options: NmpcOptions, prefix: str) -> ca.Function:
    f = nmpc_step_function(options, ca.MX)
    ins = f.mx_in()
    return ca.Function(f"{prefix}{NMPC_C_NAME}", ins, f.call(ins), f.name_in(), f.name_out())


def export_nmpc_c(options: NmpcOptions, out_dir, *, prefix: str = "vrs_", precision: str = "double") -> list[Path]:
    """Write the NMPC step's C into ``out_dir`` (created); returns the ``.c`` and ``.h`` paths."""
    if not isinstance(options, NmpcOptions):
        raise ParamError(f"options: expected an NmpcOptions, got {options!r}")
    if precision not in ("double", "float"):
        raise ParamError(f"precision: expected 'double' or 'float', got {precision!r}")
    if not isinstance(prefix, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", prefix):
        raise ParamError(f"prefix: expected a C identifier prefix, got {prefix!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = f"{prefix}{NMPC_C_NAME}"
    with tempfile.TemporaryDirectory(prefix="vrs_nmpc_") as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": precision})
        gen.add(_named_step(options, prefix))
        gen.generate(tmp + os.sep)
        paths = []
        for suffix in (".c", ".h"):
            target = out / f"{name}{suffix}"
            atomic_write_text(target, (Path(tmp) / f"{name}{suffix}").read_text())
            paths.append(target)
    return paths


def _sections(size_tool: str, obj: Path) -> dict[str, int]:
    lines = subprocess.run([size_tool, str(obj)], capture_output=True, text=True, check=True).stdout.splitlines()
    text, data, bss = (int(v) for v in lines[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


def m4_footprint(c_file) -> dict[str, int] | None:
    """``.text`` / ``.data`` / ``.bss`` bytes of ``c_file`` compiled for the Cortex-M4F, or None without the toolchain."""
    cc, size = shutil.which("arm-none-eabi-gcc"), shutil.which("arm-none-eabi-size")
    if cc is None or size is None:
        return None
    with tempfile.TemporaryDirectory(prefix="vrs_nmpc_m4_") as tmp:
        obj = Path(tmp) / "nmpc.o"
        proc = subprocess.run([cc, *M4_FLAGS.split(), "-ffunction-sections", "-fdata-sections", "-c", str(c_file),
                               "-o", str(obj)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"m4_footprint: arm-none-eabi-gcc failed: {proc.stderr.strip()[:2000]}")
        return _sections(size, obj)


def _c_values(name: str, values, precision: str) -> str:
    suffix = "f" if precision == "float" else ""
    return f"static const casadi_real {name}[] = {{{', '.join(repr(float(v)) + suffix for v in np.ravel(values))}}};"


_HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "{name}.h"
{values}
int main(int argc, char **argv) {{
  int periods = argc > 1 ? atoi(argv[1]) : 1, k, i;
  casadi_int n_arg, n_res, n_iw, n_w;
  casadi_real q[3], V[2], q_r[3], V_r[2], cs[{nc}], cs_next[{nc}], dt = {dt}, tau[2], Vc[2], e[3], s[2], tc[2];
  {name}_work(&n_arg, &n_res, &n_iw, &n_w);
  casadi_int *iw = malloc(sizeof(casadi_int) * (n_iw + 1));
  casadi_real *w = malloc(sizeof(casadi_real) * (n_w + 1));
  const casadi_real **arg = malloc(sizeof(casadi_real *) * (n_arg + 8));  /* the work sizes: scratch beyond the ports */
  casadi_real **res = malloc(sizeof(casadi_real *) * (n_res + 6));
  memset(cs, 0, sizeof cs);
  for (i = 0; i < 3; i++) q[i] = x0[i];
  for (i = 0; i < 2; i++) {{ V[i] = x0[3 + i]; V_r[i] = v_ref[i]; }}
  for (k = 0; k < periods; k++) {{
    q_r[0] = k * dt * v_ref[0]; q_r[1] = 0; q_r[2] = 0;
    arg[0] = q; arg[1] = V; arg[2] = q_r; arg[3] = V_r; arg[4] = cs; arg[5] = gains; arg[6] = model; arg[7] = &dt;
    res[0] = tau; res[1] = cs_next; res[2] = Vc; res[3] = e; res[4] = s; res[5] = tc;
    if ({name}(arg, res, iw, w, 0)) return 2;
    memcpy(cs, cs_next, sizeof cs);
    for (i = 0; i < 3; i++) q[i] = cs[{x1} + i];  /* the plant: the model's own prediction X_1 */
    for (i = 0; i < 2; i++) V[i] = cs[{x1} + 3 + i];
  }}
  printf("%.6f %.6f %.6f %.6f\n", (double)tau[0], (double)tau[1], (double)q[0], (double)q[1]);
  return 0;
}}
"""


def _count_log(log: Path) -> int:
    """Guest instructions executed, from qemu's ``in_asm,exec,nochain`` log: each executed block's length."""
    sizes: dict[int, int] = {}
    total, current, count = 0, None, 0
    trace = re.compile(r"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/")
    insn = re.compile(r"^0x([0-9a-f]+):\s")
    with open(log, errors="replace") as fh:
        for line in fh:
            if line.startswith("Trace"):
                if current is not None:
                    sizes[current], current = count, None
                m = trace.match(line)
                if m:
                    total += sizes.get(int(m.group(1), 16), 0)
            elif line.startswith("IN:"):
                if current is not None:
                    sizes[current] = count
                current, count = None, 0
            else:
                m = insn.match(line)
                if m:
                    if current is None and count == 0:
                        current = int(m.group(1), 16)
                    count += 1
    return total


def _write_harness(options, work: Path, precision: str, x0, v_ref, dt, gains, model) -> list[Path]:
    name = f"vrs_{NMPC_C_NAME}"
    layout = nmpc_state_layout(options)
    c_file, _ = export_nmpc_c(options, work, precision=precision)
    values = "\n".join(_c_values(n, v, precision) for n, v in (("x0", x0), ("v_ref", v_ref), ("gains", gains.to_vector()),
                                                               ("model", model.to_vector())))
    (work / "main.c").write_text(_HARNESS.format(name=name, values=values, nc=layout.size, x1=layout.index("X1_x"),
                                                  dt=repr(float(dt)) + ("f" if precision == "float" else "")))
    return [work / "main.c", c_file]


def host_closed_loop(options: NmpcOptions, periods: int, *, precision: str = "double", x0=(0.0, 0.3, 0.2, 0.9, 0.0),
                     v_ref=(1.0, 0.0), dt: float = 0.1, gains: NmpcGains | None = None,
                     model: ModelParams | None = None) -> np.ndarray | None:
    """The harness of :func:`instruction_count` built with the host C compiler and run for ``periods``:
    ``(tau_l, tau_r, x, y)`` after the last period (None without a compiler)."""
    from vrs_symbolic.sim.compiled import c_compiler

    cc = c_compiler()
    if cc is None:
        return None
    with tempfile.TemporaryDirectory(prefix="vrs_nmpc_host_") as tmp:
        work = Path(tmp)
        sources = _write_harness(options, work, precision, x0, v_ref, dt, gains or NmpcGains(), model or ModelParams())
        proc = subprocess.run([cc, "-O1", *map(str, sources), "-I", str(work), "-o", str(work / "h"), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"host_closed_loop: {cc} failed: {proc.stderr.strip()[:2000]}")
        run = subprocess.run([str(work / "h"), str(int(periods))], capture_output=True, text=True, check=True)
        return np.array([float(v) for v in run.stdout.split()])


def instruction_count(options: NmpcOptions, *, periods: int = 3, precision: str = "float",
                      x0=(0.0, 0.3, 0.2, 0.9, 0.0), v_ref=(1.0, 0.0), dt: float = 0.1,
                      gains: NmpcGains | None = None, model: ModelParams | None = None) -> dict | None:
    """Guest instructions per control period of the exported C in a closed loop under qemu-arm.

    Returns ``{"first": n_1, "per_period": (n_P - n_1) / (P - 1), "periods": P, "output": ...}``
    (the first, cold-started period apart from the warm-started mean; ``output``: the harness's
    last torques and position), or None without ``arm-linux-gnueabihf-gcc`` and ``qemu-arm``.

    The default ``precision`` is float, the M4F's (its FPU is single precision): the float C
    follows the double one to about 1e-5 N m over the first periods (host check,
    ``tests/test_nmpc.py``).
    """
    cc, qemu = shutil.which("arm-linux-gnueabihf-gcc"), shutil.which("qemu-arm")
    if cc is None or qemu is None:
        return None
    if isinstance(periods, bool) or not isinstance(periods, int) or periods < 2:
        raise ParamError(f"periods: expected a whole number >= 2, got {periods!r}")
    gains, model = gains or NmpcGains(), model or ModelParams()
    with tempfile.TemporaryDirectory(prefix="vrs_nmpc_qemu_") as tmp:
        work = Path(tmp)
        sources = _write_harness(options, work, precision, x0, v_ref, dt, gains, model)
        exe = work / "harness"
        proc = subprocess.run([cc, *_ARMHF_FLAGS.split(), *map(str, sources), "-I", str(work), "-o", str(exe), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"instruction_count: {cc} failed: {proc.stderr.strip()[:2000]}")
        counts = {}
        for n in (1, periods):
            log = work / f"qemu_{n}.log"
            run = subprocess.run([qemu, "-d", "in_asm,exec,nochain", "-D", str(log), str(exe), str(n)],
                                 capture_output=True, text=True, timeout=3600)
            if run.returncode != 0:
                raise RuntimeError(f"instruction_count: the harness failed under qemu-arm (exit {run.returncode})")
            counts[n] = _count_log(log)
            log.unlink()
        return {"first": counts[1], "per_period": (counts[periods] - counts[1]) / (periods - 1), "periods": periods,
                "output": run.stdout.strip()}
