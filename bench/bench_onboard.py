"""The whole controller on the module: host ns per call and the Cortex-M4F footprint.

Usage::

    python bench/bench_onboard.py [--calls N] [--json FILE]

* host: the double and the float bundle built with ``cc -O2``; a C loop times
  ``vrs_onboard_update`` (sensing + reference + admittance + tracking) and ``vrs_path_update``
  (path_search on fig10's figure eight, 1104 of 2000 table points) over N calls each, after a
  warm-up (clock_gettime, monotonic; the figure is the median of 5 rounds, ns per call);
* Cortex-M4F (with arm-none-eabi-gcc and newlib, float bundle, -Os -flto, --gc-sections; also
  linked from make m4's objects without -flto): one linked image holding vrs_onboard_update, vrs_path_update, vrs_pursuit_update and the generated
  vrs_estimator_step and vrs_vrs_step (the whole on-board controller, leader's VRS included,
  :func:`vrs_symbolic.codegen.footprint.onboard_footprint`), its .text / .rodata / .data / .bss from
  the linker, its .text by part (nm), and the worst stack of each entry point from the
  disassembly (``check.image_stack_report``), against the 16 KiB / 2 KiB targets, its largest
  functions (nm), and the same image without vrs_path_update and vrs_estimator_step (what the rest
  costs: the room left for those two). The path table itself (2 x 2000 floats, 16 KB) is
  the application's .rodata and not counted; path_search's work buffer is the caller's
  (``vrs_path_work``), its size is reported.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path as FilePath

import numpy as np

from vrs_symbolic.codegen.bundle import BundleConfig, generate_bundle
from vrs_symbolic.codegen.check import _newlib_libm, _sections
from vrs_symbolic.codegen.footprint import ONBOARD_STACK_TARGET, ONBOARD_TEXT_TARGET, onboard_footprint
from vrs_symbolic.codegen.onboard import PATH_TABLE_POINTS
from vrs_symbolic.params import GainSet
from vrs_symbolic.paths import Path
from vrs_symbolic.paths.table import default_window, path_table

TIMING = r"""
#include <stdio.h>
#include <time.h>
#include "vrs_module.h"
#include "path_data.h"

static vrs_path_work work;

static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec * 1e9 + t.tv_nsec; }

int main(int argc, char **argv)
{
  long calls = argc > 1 ? atol(argv[1]) : 100000, k;
  int round, i;
  vrs_onboard_config c;
  vrs_onboard_input in;
  vrs_onboard_state st;
  vrs_onboard_output out;
  vrs_path_table table;
  vrs_path_config pc;
  vrs_path_input pin;
  vrs_path_state pst;
  vrs_path_output pout;
  volatile double sink = 0;
  for (i = 0; i < VRS_MODULE_GAINS_SIZE; ++i) c.gains[i] = (vrs_real)GAINS[i];
  for (i = 0; i < VRS_MODEL_SIZE; ++i) c.model[i] = (vrs_real)MODEL[i];
  for (i = 0; i < VRS_ADMITTANCE_SIZE; ++i) c.admittance[i] = (vrs_real)ADMITTANCE[i];
  c.slot[0] = 1; c.slot[1] = (vrs_real)1.5707963; c.v_hold = (vrs_real)1e-3; c.dt = (vrs_real)0.1;
  for (i = 0; i < 3; ++i) { in.q[i] = 0; in.q_F[i] = 0; }
  in.q[1] = 1; in.V[0] = (vrs_real)0.5; in.V[1] = 0; in.V_F[0] = 1; in.V_F[1] = 0;
  for (i = 0; i < VRS_ADMITTANCE_MAX_LINKS; ++i) { in.F[i] = (vrs_real)(3 * i); in.phi[i] = (vrs_real)i; }
  table.xy = PATH_XY;
  for (i = 0; i < VRS_PATH_INFO_SIZE; ++i) table.info[i] = (vrs_real)PATH_INFO[i];
  for (i = 0; i < VRS_PATH_WINDOW_SIZE; ++i) pc.window[i] = (vrs_real)WINDOW[i];
  for (i = 0; i < VRS_PURSUIT_SIZE; ++i) pc.pursuit[i] = (vrs_real)PURSUIT[i];
  pin.p[0] = (vrs_real)2.0; pin.p[1] = (vrs_real)5.0; pin.v_F = 1;
  if (vrs_onboard_config_check(&c) != VRS_OK || vrs_path_table_check(&table) != VRS_OK) return 3;
  for (round = 0; round < 6; ++round) {
    double t0, t1, t2;
    vrs_onboard_init(&st, 0);
    t0 = now();
    for (k = 0; k < calls; ++k) {
      in.q_F[0] = (vrs_real)(0.1 * (double)(k % 100));
      if (vrs_onboard_update(&c, &in, &st, &out) != VRS_OK) return 4;
      sink += (double)out.tau[0];
    }
    t1 = now();
    for (k = 0; k < calls; ++k) {
      pst.s_prev = (vrs_real)(0.01 * (double)(k % 1000));
      if (vrs_path_update(&table, &pc, &pin, &pst, &pout, &work) != VRS_OK) return 5;
      sink += (double)pout.target[0];
    }
    t2 = now();
    if (round > 0) printf("%.1f %.1f\n", (t1 - t0) / calls, (t2 - t1) / calls);
  }
  return sink == 12345.678 ? 1 : 0;
}
"""


def _path_data(config: BundleConfig) -> str:
    gs = GainSet()
    path = Path.from_spec({"kind": "figure_eight", "A": 50.0, "a": 0.05, "B": 20.0, "b": 0.1})
    xy, info = path_table(path, PATH_TABLE_POINTS)

    def arr(name, values, kind="double"):
        return f"static const {kind} {name}[{len(values)}] = {{" + ", ".join(repr(float(v)) for v in values) + "};\n"

    return ("#include <stdlib.h>\n" + arr("GAINS", gs.module.to_vector()) + arr("MODEL", gs.model.to_vector())
            + arr("ADMITTANCE", gs.admittance.to_vector()) + arr("PATH_INFO", info) + arr("WINDOW", default_window(path))
            + arr("PURSUIT", gs.pursuit.to_vector()) + arr("PATH_XY", xy, "vrs_real"))


def host_timing(work: FilePath, calls: int) -> dict:
    result = {}
    for precision in ("double", "float"):
        out = work / precision
        bundle = generate_bundle(out, BundleConfig(precision=precision))
        subprocess.run(["make", "-s", "-C", str(out), "lib"], check=True, capture_output=True)
        (out / "path_data.h").write_text(_path_data(bundle.config))
        (out / "timing.c").write_text(TIMING)
        exe = out / "timing"
        subprocess.run(["cc", "-O2", "-I", str(out), str(out / "timing.c"), str(out / "build" / "libvrs_bundle.a"),
                        "-lm", "-o", str(exe)], check=True)
        lines = subprocess.run([str(exe), str(calls)], check=True, capture_output=True, text=True).stdout.split("\n")
        rows = np.array([[float(x) for x in line.split()] for line in lines if line.strip()])
        result[precision] = {"onboard_update_ns": float(np.median(rows[:, 0])), "path_update_ns": float(np.median(rows[:, 1]))}
    return result


def m4_footprint(work: FilePath) -> dict | None:
    cc, objdump = shutil.which("arm-none-eabi-gcc"), shutil.which("arm-none-eabi-objdump")
    size = shutil.which("arm-none-eabi-size")
    if not (cc and objdump and size and _newlib_libm(cc)):
        return None
    out = work / "m4"
    bundle = generate_bundle(out, BundleConfig(precision="float"))
    subprocess.run(["make", "-s", "-C", str(out), "m4"], check=True, capture_output=True)
    build = out / "build-m4"
    fp = onboard_footprint(build)
    rest = onboard_footprint(build, entry_points=("onboard_update", "pursuit_update", "vrs_step"))
    image, stacks = fp["image"], fp["stack_bytes"]
    objects = {o.name: _sections(size, o) for o in sorted(build.glob("*.o"))}
    sz = bundle.function("path_search").function
    import re

    header = (out / "vrs_path_search.h").read_text()
    work_w = int(re.search(r"vrs_path_search_SZ_W (\d+)", header).group(1))
    return {"image": image, "stack_bytes": stacks, "text_by_part": fp["text_by_part"], "path_search_object": objects["vrs_path_search.o"],
            "path_work_bytes": 4 * work_w, "objects": objects, "path_search_inputs": sz.nnz_in(),
            "symbols": fp["symbols"], "without_lto": fp["objects"],
            "without_path_and_estimator": {"image": rest["image"], "text_by_part": rest["text_by_part"],
                                           "without_lto": rest["objects"]["image"]}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--calls", type=int, default=100_000)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_onboard_") as tmp:
        work = FilePath(tmp)
        host = host_timing(work, args.calls)
        m4 = m4_footprint(work)
    for precision, row in host.items():
        print(f"host {precision:<6}: vrs_onboard_update {row['onboard_update_ns']:.0f} ns/call, "
              f"vrs_path_update {row['path_update_ns']:.0f} ns/call")
    if m4 is None:
        print("m4: skipped (arm-none-eabi-gcc with newlib not found)")
    else:
        im, ps = m4["image"], m4["path_search_object"]
        plain, rest = m4["without_lto"], m4["without_path_and_estimator"]
        print(f"m4 float image (onboard + path + pursuit + estimator + vrs_step, libm; -Os -flto): .text {im['text']} B, "
              f".rodata {im['rodata']} B, .data {im['data']} B, .bss {im['bss']} B; path_search.o .text {ps['text']} B "
              f".rodata {ps['rodata']} B; path work buffer {m4['path_work_bytes']} B (caller's)")
        print("m4 image .text by part (B, -flto: inlined code counts where it was inlined): "
              + ", ".join(f"{k} {v}" for k, v in m4["text_by_part"].items()))
        print(f"m4 image from make m4's objects (-Os, no -flto): .text {plain['image']['text']} B; by part (B): "
              + ", ".join(f"{k} {v}" for k, v in plain["text_by_part"].items()))
        print("m4 largest functions (B, no -flto): " + ", ".join(f"{n} {s}" for n, s in plain["symbols"][:16]))
        print(f"m4 image without vrs_path_update and vrs_estimator_step: .text {rest['image']['text']} B with -flto "
              f"({rest['without_lto']['text']} B without); left of the 16 KiB for those two: "
              f"{ONBOARD_TEXT_TARGET - rest['image']['text']} B")
        print("m4 worst stack (B): " + ", ".join(f"{k} {v}" for k, v in m4["stack_bytes"].items()))
        worst = max(m4["stack_bytes"].values())
        print(f"targets: .text {im['text']} B <= {ONBOARD_TEXT_TARGET}: {'met' if im['text'] <= ONBOARD_TEXT_TARGET else 'MISSED'}; "
              f"stack {worst} B <= {ONBOARD_STACK_TARGET}: {'met' if worst <= ONBOARD_STACK_TARGET else 'MISSED'}")
    if args.json:
        FilePath(args.json).write_text(json.dumps({"host": host, "m4": m4}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
