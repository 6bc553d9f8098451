"""The module controller built for 32-bit ARM and stepped under qemu, in the toolkit's closed loop.

Issue 24's "on the target architecture": the bundle's ``module_step`` is cross-compiled with
``arm-linux-gnueabihf-gcc`` (static, ARMv7 hard-float) together with a small stepping program
(:data:`STEP_SERVER_C`) that reads one call's inputs from stdin and writes its outputs to stdout,
and runs under ``qemu-arm`` for the whole run. :func:`qemu_module_step` returns a callable with
the signature of the CasADi Function, so ``run_plan(plan, module_loop="python",
module_step=...)`` steps the plant of the toolkit with the ARM controller, one call per module
per period, each module carrying its own state (an input and an output of ``module_step``).
The wire format is little-endian double both ways; the C converts to its ``casadi_real``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from vrs_symbolic.codegen.bundle import PRECISIONS, BundleConfig, render_bundle, write_bundle
from vrs_symbolic.codegen.tools import toolchains

__all__ = ["STEP_SERVER_C", "arm_toolchain_missing", "QemuModuleStep", "qemu_module_step"]

#: The stepping program: per call, the inputs of module_step (doubles, in order) on stdin, its
#: outputs (doubles, in order) on stdout; exits 0 at the end of stdin, 3 when the function fails.
STEP_SERVER_C = r"""
#include <stdio.h>
#include "%(P)smodule_step.h"

#define N_IN %(N_IN)d
#define N_OUT %(N_OUT)d

int main(void)
{
  static const int in_size[] = {%(IN_SIZES)s};
  static const int out_size[] = {%(OUT_SIZES)s};
  double wire_in[N_IN], wire_out[N_OUT];
  casadi_real in[N_IN], out[N_OUT];
  const casadi_real *arg[%(P)smodule_step_SZ_ARG];
  casadi_real *res[%(P)smodule_step_SZ_RES];
  casadi_int iw[%(P)smodule_step_SZ_IW + 1];
  casadi_real w[%(P)smodule_step_SZ_W + 1];
  int i, k;
  for (;;) {
    if (fread(wire_in, sizeof(double), N_IN, stdin) != N_IN) return 0;
    for (i = 0; i < N_IN; ++i) in[i] = (casadi_real)wire_in[i];
    for (i = 0, k = 0; i < (int)(sizeof(in_size) / sizeof(int)); k += in_size[i++]) arg[i] = in + k;
    for (i = 0, k = 0; i < (int)(sizeof(out_size) / sizeof(int)); k += out_size[i++]) res[i] = out + k;
    if (%(P)smodule_step(arg, res, iw, w, 0) != 0) return 3;
    for (i = 0; i < N_OUT; ++i) wire_out[i] = (double)out[i];
    if (fwrite(wire_out, sizeof(double), N_OUT, stdout) != N_OUT) return 4;
    fflush(stdout);
  }
}
"""


def arm_toolchain_missing() -> str | None:
    """Why the ARM loop cannot run here (the missing tools, with the Debian packages), or None."""
    tools = toolchains()
    missing = [n for n, k in (("arm-linux-gnueabihf-gcc", "armhf_cc"), ("qemu-arm", "qemu"), ("make", "make"))
               if not tools[k]]
    if not missing:
        return None
    return f"{' and '.join(missing)} not found (Debian: gcc-arm-linux-gnueabihf qemu-user make)"


class QemuModuleStep:
    """``module_step(q, V, q_r, V_r, ctrl_state, gains, model, dt)`` of the ARM build, run under qemu.

    One qemu process serves every call (and every module: the state is an argument); call
    :meth:`close` (or use it as a context manager) to end it. A call that the C refuses raises
    RuntimeError naming the exit status.
    """

    def __init__(self, executable: Path, qemu: str, in_sizes, out_sizes, name: str, folder: Path | None = None):
        self.in_sizes, self.out_sizes, self.name = list(in_sizes), list(out_sizes), name
        self._folder = folder  # removed by close(): the executable's own folder
        self._proc = subprocess.Popen([qemu, str(executable)], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self.calls = 0

    def __call__(self, *inputs):
        if len(inputs) != len(self.in_sizes):
            raise TypeError(f"{self.name}: expected {len(self.in_sizes)} inputs, got {len(inputs)}")
        parts = []
        for i, (value, size) in enumerate(zip(inputs, self.in_sizes)):
            array = np.asarray(value, dtype="<f8").ravel()
            if array.size != size:
                raise ValueError(f"{self.name}: input {i} needs {size} values, got {array.size}")
            parts.append(array)
        self._proc.stdin.write(np.concatenate(parts).tobytes())
        self._proc.stdin.flush()
        need = 8 * sum(self.out_sizes)
        data = self._proc.stdout.read(need)
        if len(data) != need:
            code = self._proc.wait(timeout=10)
            raise RuntimeError(f"{self.name} under qemu-arm ended with exit status {code} after {self.calls} calls")
        self.calls += 1
        flat = np.frombuffer(data, dtype="<f8")
        return tuple(np.array(chunk) for chunk in np.split(flat, np.cumsum(self.out_sizes)[:-1]))

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.stdin.close()
            self._proc.wait(timeout=30)
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
            self._folder = None

    def __del__(self):  # a step dropped without close(): end qemu and remove the executable's folder
        try:
            self.close()
        except Exception:  # noqa: BLE001 - nothing to report to at interpreter exit
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def qemu_module_step(options, precision: str = "double", work: str | os.PathLike | None = None) -> QemuModuleStep:
    """Build the bundle of ``options`` for 32-bit ARM and start its module_step under qemu.

    Parameters
    ----------
    options : LawOptions
        The run's law options (``RunPlan.law_options``: the law the CasADi loop runs), exported
        as ``vrs simulate --controller c`` exports them.
    precision : {"double", "float"}
        The bundle's ``casadi_real``.
    work : path-like, optional
        Folder for the sources and the build (default: a temporary folder, removed when the
        build is done; the executable's own folder goes with :meth:`QemuModuleStep.close`).

    Raises
    ------
    RuntimeError
        The cross toolchain or qemu is missing (:func:`arm_toolchain_missing` says which), or the
        build failed (the compiler's last lines).
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
    missing = arm_toolchain_missing()
    if missing:
        raise RuntimeError(missing)
    tools = toolchains()
    from vrs_symbolic.codegen.sil import export_options_of

    bundle = render_bundle(BundleConfig(precision=precision, options=export_options_of(options)))
    f = bundle.function("module_step").function
    in_sizes = [f.numel_in(i) for i in range(f.n_in())]
    out_sizes = [f.numel_out(j) for j in range(f.n_out())]
    p = bundle.config.prefix
    owned = work is None
    root = Path(tempfile.mkdtemp(prefix="vrs_arm_loop_")) if owned else Path(work)
    try:
        src = root / "src"
        write_bundle(bundle, src)
        proc = subprocess.run([tools["make"], "-C", str(src), "armhf-parity"], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"the ARM build failed: {(proc.stderr or proc.stdout).strip()[-400:]}")
        server = src / "step_server.c"
        server.write_text(STEP_SERVER_C % {"P": p, "N_IN": sum(in_sizes), "N_OUT": sum(out_sizes),
                                           "IN_SIZES": ", ".join(map(str, in_sizes)),
                                           "OUT_SIZES": ", ".join(map(str, out_sizes))})
        exe = root / "step_server"
        proc = subprocess.run([tools["armhf_cc"], "-std=c99", "-O2", "-static", f"-I{src}", str(server),
                               str(src / "build-armhf" / f"lib{p}bundle.a"), "-lm", "-o", str(exe)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"the ARM stepping program did not build: {proc.stderr.strip()[-400:]}")
        keep = None
        if owned:  # keep only the executable, in a folder of its own
            keep = Path(tempfile.mkdtemp(prefix="vrs_arm_step_"))
            shutil.copy2(exe, keep / exe.name)
            exe = keep / exe.name
        return QemuModuleStep(exe, tools["qemu"], in_sizes, out_sizes, f"{p}module_step (armhf, {precision})", keep)
    finally:
        if owned:
            shutil.rmtree(root, ignore_errors=True)
