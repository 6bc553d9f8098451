"""Benchmark of the generated C: host time per call, and the Cortex-M4F footprint.

    python bench/bench_codegen.py [--calls N] [--repeats R] [--json FILE] [--gains NAME]

``--gains``: the gain set whose law is exported (its ``[rate_aware]`` switches included).

Host (-O2): a C timing harness (clock_gettime, ``--calls`` calls cycling over 1024 inputs,
median of ``--repeats`` runs) times ``vrs_module_step`` (the generated function) and
``vrs_module_update`` (the same through the wrapper: validation, copies) for both precision
profiles, on two input streams: the inputs module_step sees in a closed loop (one module on a
circle at 10 Hz: smooth, like on the vehicle; the figure the target is judged on) and
independent random inputs (every call takes other branches in sign() and in libm's range
reductions: the pessimistic case). Next to it, per evaluation: the same Function called from
Python through CasADi (one call at a time, numpy or DM arguments) and the batched path
(``Function.map`` over 10^5 inputs in one call), printed as ratios to the C call. Targets: module_step <= 80 ns per call on the host; on the
Cortex-M4F module_step with wrapper <= 8 KiB .text and <= 1 KiB stack (from ``vrs codegen
--check``'s m4 step, float profile).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vrs_symbolic.codegen import BundleConfig, generate_bundle, run_check  # noqa: E402
from vrs_symbolic.codegen import parity as par  # noqa: E402
from vrs_symbolic.codegen.timing import N_DISTINCT, closed_loop_inputs, time_module_update  # noqa: E402

HOST_TARGET_NS = 80.0



def _median_seconds(fn, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return float(np.median(samples))


def _config(precision: str, gains=None) -> BundleConfig:
    from vrs_symbolic.codegen.functions import ExportOptions
    from vrs_symbolic.params import GainSet

    gs = gains or GainSet()
    return BundleConfig(precision=precision, options=ExportOptions.for_gain_set(gs), gains=gs)


def time_c(precision: str, inputs: list[np.ndarray], calls: int, repeats: int, work: Path,
           gains=None) -> dict[str, float]:
    """ns per call of vrs_module_step and vrs_module_update, the bundle's library with the C harness at -O2."""
    bundle_dir = work / f"bundle_{precision}"
    generate_bundle(bundle_dir, _config(precision, gains))
    subprocess.run(["make", "-C", str(bundle_dir), "lib"], check=True, capture_output=True)
    return time_module_update(bundle_dir, bundle_dir / "build" / "libvrs_bundle.a", inputs, calls=calls, repeats=repeats)


def time_casadi(f: ca.Function, inputs: list[np.ndarray], repeats: int) -> dict[str, float]:
    """ns per evaluation: one Python call at a time, and Function.map over 10^5 inputs."""
    single = [[a[i % N_DISTINCT] for a in inputs] for i in range(N_DISTINCT)]
    n_calls = 2000

    def python_calls():
        for i in range(n_calls):
            f(*single[i % N_DISTINCT])

    per_call = _median_seconds(python_calls, repeats) / n_calls
    single_dm = [[ca.DM(x) for x in args] for args in single]

    def python_calls_dm():
        for i in range(n_calls):
            f(*single_dm[i % N_DISTINCT])

    per_call_dm = _median_seconds(python_calls_dm, repeats) / n_calls
    n_map = 10**5
    mapped = f.map(n_map)
    tiled = [ca.DM(np.ascontiguousarray(np.resize(a, (n_map, a.shape[1])).T)) for a in inputs]
    mapped(*tiled)  # warm-up
    per_map_eval = _median_seconds(lambda: mapped(*tiled), max(3, repeats // 3)) / n_map
    return {"python_call": per_call * 1e9, "python_call_dm": per_call_dm * 1e9, "map_1e5": per_map_eval * 1e9}


def m4_figures(gains=None) -> dict:
    """Cortex-M4F footprint of module_step + wrapper (float profile), from the check's m4 step."""
    with tempfile.TemporaryDirectory(prefix="vrs_bench_m4_") as tmp:
        bundle = generate_bundle(Path(tmp) / "c", _config("float", gains))
        report = run_check(bundle, samples=100)
        step = report.step("m4")
        if step.status != "ok":
            return {"status": step.status, "summary": step.summary}
        d = step.details
        return {"status": "ok", "image_text": d["image"]["text"], "image_rodata": d["image"]["rodata"],
                "image_data": d["image"]["data"], "image_bss": d["image"]["bss"], "own_text": d["image_own_text"],
                "stack_own": d["stack_module_update"]["bytes"],
                "stack_image": (d["stack_image_module_update"] or {}).get("bytes"),
                "undefined": sorted({s for o in ("vrs_module_step.o", "vrs_module.o")
                                     for s in d["symbols"]["undefined"][o] if not s.startswith("vrs_")})}


def _time_against(args, work: Path, host: dict) -> dict:
    """module_step of ``--gains`` against ``--against``, both closed-loop streams in double, timed in
    alternating rounds (a shared host's load moves both alike): the median of the per-round ratios."""
    from vrs_symbolic.codegen.functions import exported_functions
    from vrs_symbolic.params import load_gains

    sets = {"own": load_gains(args.gains) if args.gains else None, "against": load_gains(args.against)}
    streams = {}
    for key, gs in sets.items():
        options = _config("double", gs).options
        step = next(e for e in exported_functions(options) if e.key == "module_step").function
        streams[key] = closed_loop_inputs(step, N_DISTINCT, gs, options)
    rounds, ratios, own, other = 3, [], [], []
    for r in range(rounds):
        (work / f"own{r}").mkdir(parents=True, exist_ok=True)
        (work / f"against{r}").mkdir(parents=True, exist_ok=True)
        t_own = time_c("double", streams["own"], args.calls, args.repeats, work / f"own{r}", sets["own"])["module_step"]
        t_other = time_c("double", streams["against"], args.calls, args.repeats, work / f"against{r}",
                         sets["against"])["module_step"]
        own.append(t_own)
        other.append(t_other)
        ratios.append(t_own / t_other)
    return {"rounds": rounds, "ns": float(np.median(own)), "ns_against": float(np.median(other)),
            "ratio": float(np.median(ratios)), "ratios": ratios}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=200_000, help="C calls per timing run")
    parser.add_argument("--repeats", type=int, default=21, help="timing runs (median reported)")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument("--gains", default=None, help="gain set whose law is exported (default: the paper's)")
    parser.add_argument("--against", default=None, metavar="GAINS",
                        help="also time this gain set's module_step in the same run, interleaved, and print the ratio "
                             "(e.g. --gains paper-robust --against paper: the robust layer's cost)")
    args = parser.parse_args(argv)
    from vrs_symbolic.codegen.functions import exported_functions
    from vrs_symbolic.params import load_gains

    gains = load_gains(args.gains) if args.gains else None
    options = _config("double", gains).options
    module_step = next(e for e in exported_functions(options) if e.key == "module_step").function
    rng = np.random.default_rng(7)
    inputs = par.sample_inputs("module_step", module_step, N_DISTINCT, rng, gains)
    figures: dict = {"host": {}}
    import os

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"vrs codegen benchmark: module_step, host cc -O2, median of {args.repeats} runs of {args.calls} calls "
          f"cycling over {N_DISTINCT} inputs (load average {load:.2f}: timings on a shared host vary)")
    stream = closed_loop_inputs(module_step, N_DISTINCT, gains, options)
    with tempfile.TemporaryDirectory(prefix="vrs_bench_") as tmp:
        for precision in ("double", "float"):
            prec_inputs = par.round_to_float(inputs) if precision == "float" else inputs
            figures["host"][precision] = time_c(precision, prec_inputs, args.calls, args.repeats, Path(tmp), gains)
            prec_stream = par.round_to_float(stream) if precision == "float" else stream
            figures["host"][precision + "_closed_loop"] = time_c(precision, prec_stream, args.calls, args.repeats,
                                                                 Path(tmp), gains)
        py = time_casadi(module_step, inputs, max(5, args.repeats // 2))
        if args.against:
            figures["against"] = _time_against(args, Path(tmp), figures["host"])
    figures["host"]["casadi"] = py
    figures["host"]["load_average"] = load
    c_double = figures["host"]["double_closed_loop"]["module_step"]
    print(f"  {'path':<48} {'ns/eval':>10} {'/ C':>8}   (fastest run)   [/ C: ratio to the first row]")
    host = figures["host"]
    loop_d, loop_f = host["double_closed_loop"], host["float_closed_loop"]
    rows = [("C vrs_module_step (double), closed-loop stream", loop_d["module_step"], loop_d["module_step_min"]),
            ("C vrs_module_update (double), closed-loop", loop_d["module_update"], loop_d["module_update_min"]),
            ("C vrs_module_step (float), closed-loop stream", loop_f["module_step"], loop_f["module_step_min"]),
            ("C vrs_module_update (float), closed-loop", loop_f["module_update"], loop_f["module_update_min"]),
            ("C vrs_module_step (double), random inputs", host["double"]["module_step"], host["double"]["module_step_min"]),
            ("C vrs_module_update (double), random inputs", host["double"]["module_update"], host["double"]["module_update_min"]),
            ("C vrs_module_step (float), random inputs", host["float"]["module_step"], host["float"]["module_step_min"]),
            ("C vrs_module_update (float), random inputs", host["float"]["module_update"], host["float"]["module_update_min"]),
            ("CasADi from Python, one call, numpy args", py["python_call"], None),
            ("CasADi from Python, one call, DM args", py["python_call_dm"], None),
            ("CasADi Function.map(10^5), per evaluation", py["map_1e5"], None)]
    for label, ns, fastest in rows:
        extra = f"   ({fastest:.1f})" if fastest is not None else ""
        print(f"  {label:<48} {ns:>10.1f} {ns / c_double:>7.1f}x{extra}")
    verdict = "met" if c_double <= HOST_TARGET_NS else "MISSED"
    worst = figures["host"]["double"]["module_step"]
    print(f"  target module_step <= {HOST_TARGET_NS:.0f} ns per call (double, closed-loop stream): {verdict}; "
          f"random inputs (branch mispredictions in libm and sign()): {worst:.1f} ns")
    if args.against:
        a = figures["against"]
        print(f"  module_step against --against {args.against} (closed-loop streams, double, interleaved "
              f"{a['rounds']} rounds): {a['ns']:.1f} ns vs {a['ns_against']:.1f} ns, median ratio {a['ratio']:.2f}x")
    m4 = m4_figures(gains)
    figures["m4"] = m4
    print("Cortex-M4F (arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os), float profile:")
    if m4["status"] != "ok":
        print(f"  {m4['status']}: {m4['summary']}")
    else:
        print(f"  module_step + wrapper linked with newlib libm: .text {m4['image_text']} B (target <= 8192), "
              f".rodata {m4['image_rodata']} B, .data {m4['image_data']} B, .bss {m4['image_bss']} B; "
              f"our code {m4['own_text']} B")
        print(f"  worst stack: {m4['stack_image']} B incl. libm (target <= 1024); own frames {m4['stack_own']} B")
        print(f"  undefined symbols: {' '.join(m4['undefined'])}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
