"""Host time per call of the generated C: the C harness that ``vrs codegen --check`` (its
``host-timing`` step) and ``bench/bench_codegen.py`` build against the bundle's own library.

The harness (:data:`TIMING_C`, C99) reads :data:`N_DISTINCT` input records, then times ``calls``
calls of ``module_step`` (the generated function) and of ``module_update`` (the same through the
wrapper: validation, copies) cycling over them, ``repeats`` times each, and prints the median and
the fastest run in ns per call (``clock_gettime``, ``CLOCK_MONOTONIC``). The records are the
inputs module_step sees in a closed loop (:func:`closed_loop_inputs`: one module on a circle at
10 Hz, a smooth stream like the vehicle's). On a shared host these are figures of that machine
at that load, not of the microcontroller: the M4F footprint and stack are the check's ``m4`` step.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from vrs_symbolic.codegen import parity as par

__all__ = ["N_DISTINCT", "TIMING_C", "closed_loop_inputs", "timing_source", "time_module_update",
           "measurements_markdown"]

#: Input records the harness cycles over (a power of two: the index is ``i & (N - 1)``).
N_DISTINCT = 1024

TIMING_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "vrs_module.h"

#define NG %(NG)d  /* entries of the gains vector (8, or more with the rate-aware and robust layers) */
#define NC %(NC)d  /* entries of the controller state (7, or more with the robust layer) */
#define NM 13  /* entries of the model vector */
#define OFF_G (10 + NC)  /* where the gains start in a record */
#define OFF_M (OFF_G + NG)  /* where the model starts */
#define N_IN (OFF_M + NM + 1)  /* q3 V2 q_r3 V_r2 ctrl NC gains NG model13 dt1 */

static double now_ns(void)
{
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
  static casadi_real rec[%(N)d][N_IN];
  static vrs_module_config cfg[%(N)d];
  static vrs_module_input inp[%(N)d];
  static vrs_module_state st[%(N)d];
  double buf[N_IN], times[101], t0;
  long calls = atol(argv[2]), i;
  int repeats = atoi(argv[3]), r, k, j, bad = 0;
  const casadi_real *arg[vrs_module_step_SZ_ARG];
  casadi_real *res[vrs_module_step_SZ_RES];
  casadi_real tau[2], cs[NC], vc[2], e[3], s[2], tc[2];
  vrs_module_output out;
  vrs_module_state scratch;
  volatile double sink = 0;
  FILE *f = fopen(argv[1], "rb");
  (void)argc;
  if (f == 0 || repeats > 101) return 2;
  for (k = 0; k < %(N)d; ++k) {
    if (fread(buf, sizeof(double), N_IN, f) != N_IN) return 2;
    for (j = 0; j < N_IN; ++j) rec[k][j] = (casadi_real)buf[j];
    for (j = 0; j < 3; ++j) { inp[k].q[j] = rec[k][j]; inp[k].q_r[j] = rec[k][5 + j]; }
    for (j = 0; j < 2; ++j) { inp[k].V[j] = rec[k][3 + j]; inp[k].V_r[j] = rec[k][8 + j]; }
    for (j = 0; j < NC; ++j) st[k].ctrl[j] = rec[k][10 + j];
    for (j = 0; j < NG; ++j) cfg[k].gains[j] = rec[k][OFF_G + j];
    for (j = 0; j < NM; ++j) cfg[k].model[j] = rec[k][OFF_M + j];
    cfg[k].dt = rec[k][OFF_M + NM];
  }
  fclose(f);
  res[0] = tau; res[1] = cs; res[2] = vc; res[3] = e; res[4] = s; res[5] = tc;
  for (r = 0; r < repeats; ++r) {
    t0 = now_ns();
    for (i = 0; i < calls; ++i) {
      const casadi_real *x = rec[i & (%(N)d - 1)];
      arg[0] = x; arg[1] = x + 3; arg[2] = x + 5; arg[3] = x + 8; arg[4] = x + 10;
      arg[5] = x + OFF_G; arg[6] = x + OFF_M; arg[7] = x + OFF_M + NM;
      vrs_module_step(arg, res, 0, 0, 0);
      sink += (double)tau[0];
    }
    times[r] = (now_ns() - t0) / (double)calls;
  }
  qsort(times, (size_t)repeats, sizeof(double), cmp);
  printf("module_step %%.3f %%.3f\n", times[repeats / 2], times[0]);
  for (r = 0; r < repeats; ++r) {
    t0 = now_ns();
    for (i = 0; i < calls; ++i) {
      long m = i & (%(N)d - 1);
      scratch = st[m];
      bad += vrs_module_update(&cfg[m], &inp[m], &scratch, &out) != VRS_OK;
      sink += (double)out.tau[0];
    }
    times[r] = (now_ns() - t0) / (double)calls;
  }
  qsort(times, (size_t)repeats, sizeof(double), cmp);
  printf("module_update %%.3f %%.3f\n", times[repeats / 2], times[0]);
  printf("rejected %%d 0\n", bad);
  return sink == 12345.678 ? 1 : 0;
}
"""


def closed_loop_inputs(module_step, n: int, gains=None, options=None) -> list[np.ndarray]:
    """The inputs ``module_step`` sees in a closed loop (one module on a circle, 10 Hz), ``n`` periods:
    a smooth stream like the one on the vehicle, where consecutive calls take the same branches."""
    from vrs_symbolic.codegen.closed_loop import circle_closed_loop

    log: list[list[np.ndarray]] = []

    def recording_step(*args):
        log.append([np.asarray(a, float).ravel().copy() for a in args[:7]] + [np.array([args[7]], float)])
        return module_step(*args)

    circle_closed_loop(recording_step, steps=n, gains=gains, options=options)
    return [np.vstack([row[i] for row in log]) for i in range(8)]


def timing_source(prefix: str, n_gains: int, n_ctrl: int) -> str:
    """The harness for a bundle of symbol prefix ``prefix`` (the template names ``vrs_`` / ``VRS_``)."""
    text = TIMING_C % {"N": N_DISTINCT, "NG": n_gains, "NC": n_ctrl}
    if prefix != "vrs_":
        text = text.replace("vrs_", prefix).replace("VRS_", prefix.upper())
    return text


def time_module_update(bundle_dir: Path, library: Path, inputs: list[np.ndarray], *, prefix: str = "vrs_",
                       calls: int = 200_000, repeats: int = 21, cc: str = "cc") -> dict[str, float]:
    """ns per call of ``module_step`` and ``module_update`` (median and fastest of ``repeats`` runs of
    ``calls`` calls), the harness built with ``cc -O2`` against ``library`` (the bundle's static library).

    ``inputs``: module_step's eight inputs, (n, size) each with n >= :data:`N_DISTINCT` (the first
    N_DISTINCT rows are used); a wrapper that rejects one of them is an error (RuntimeError).
    """
    for name, v in (("calls", calls), ("repeats", repeats)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name}: expected a positive integer, got {v!r}")
    if repeats > 101:
        raise ValueError(f"repeats: the harness keeps at most 101 runs, got {repeats!r}")
    if len(inputs) != 8 or any(np.shape(a)[0] < N_DISTINCT for a in inputs):
        raise ValueError(f"inputs: expected module_step's 8 inputs with at least {N_DISTINCT} rows each")
    bundle_dir = Path(bundle_dir)
    source = bundle_dir / "timing_main.c"
    source.write_text(timing_source(prefix, inputs[5].shape[1], inputs[4].shape[1]))
    exe = bundle_dir / "timing_main"
    build = subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", f"-I{bundle_dir}",
                            str(source), str(library), "-lm", "-o", str(exe)], capture_output=True, text=True)
    if build.returncode != 0:
        raise RuntimeError(f"the timing harness did not build: {build.stderr.strip()[-400:]}")
    records = bundle_dir / "timing_inputs.bin"
    records.write_bytes(par.pack_records([np.asarray(a)[:N_DISTINCT] for a in inputs]))
    out = subprocess.run([str(exe), str(records), str(calls), str(repeats)], check=True, capture_output=True,
                         text=True).stdout
    values = {parts[0]: parts[1:] for parts in (line.split() for line in out.strip().splitlines())}
    if int(values["rejected"][0]) != 0:
        raise RuntimeError(f"the wrapper rejected {values['rejected'][0]} timing inputs")
    return {"module_step": float(values["module_step"][0]), "module_step_min": float(values["module_step"][1]),
            "module_update": float(values["module_update"][0]), "module_update_min": float(values["module_update"][1])}


def measurements_markdown(report: dict) -> str:
    """The README's table of what ``vrs codegen --check`` measured on this bundle (its ``check_report.json``
    as a dict): host ns per ``module_update`` and ``module_step``, and the Cortex-M4F image of
    ``module_update`` (.text, .data, .bss, worst stack). A step that did not run says why."""
    steps = {s["name"]: s for s in report["steps"]}
    p, precision = report["prefix"], report["precision"]
    lines = ["## Measured by `vrs codegen --check` on this bundle", "",
             f"Precision profile `{precision}`. Host figures are of the machine the check ran on, at its load; "
             "the Cortex-M4F figures are from `arm-none-eabi-size` and the stack analysis of the linked image.", "",
             "| figure | value |", "|---|---|"]
    timing = steps.get("host-timing")
    if timing and timing["status"] == "ok":
        t = timing["ns"]
        lines += [f"| host `{p}module_update`, ns per call (median; fastest) | {t['module_update']:.0f}; "
                  f"{t['module_update_min']:.0f} |",
                  f"| host `{p}module_step`, ns per call (median; fastest) | {t['module_step']:.0f}; "
                  f"{t['module_step_min']:.0f} |"]
    else:
        lines.append(f"| host time per call | not measured: {timing['summary'] if timing else 'no host-timing step'} |")
    m4 = steps.get("m4")
    if m4 and m4["status"] == "ok":
        image = m4["image"]
        stack = (m4.get("stack_image_module_update") or {}).get("bytes")
        lines += [f"| Cortex-M4F image of `{p}module_update` (-Os, newlib libm, --gc-sections): .text / .data / .bss, B "
                  f"| {image['text']} / {image['data']} / {image['bss']} |",
                  f"| Cortex-M4F worst stack of `{p}module_update` over the image, B | "
                  f"{'-' if stack is None else stack} |"]
    else:
        lines.append(f"| Cortex-M4F footprint | not measured: {m4['summary'] if m4 else 'no m4 step'} |")
    return "\n".join(lines) + "\n"
