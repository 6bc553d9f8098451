"""``vrs codegen --check``: build the bundle, prove parity, inspect the objects, cross-compile.

Steps (each recorded as ok / FAIL / skipped with a reason, see :class:`CheckReport`):

1. ``host-build``: ``make`` of the bundle (strict flags) in a scratch copy; the example runs and
   shows the NaN status code.
2. ``symbols``: no malloc / free / printf ... among the undefined symbols of the library
   objects and no writable data (.data / .bss and d/b/C symbols); float profile: no double
   math function is called.
3. ``parity-host``: each function over ``samples`` random inputs vs the CasADi VM
   (:mod:`vrs_symbolic.codegen.parity`).
4. ``closed-loop``: one module on a circle with the compiled C controller (ctypes) vs the
   CasADi Function, trajectories within 1e-9 (double; float is reported, not held to it).
   ``host-timing``: ns per call of ``module_update`` and ``module_step`` on the host, the C harness of
   :mod:`vrs_symbolic.codegen.timing` against the bundle's library on a closed-loop input stream
   (reported, not held to a figure: a shared host's load moves it).
5. ``m4``: with ``arm-none-eabi-gcc`` and newlib: Cortex-M4F objects (-Os), .text / .rodata /
   .data / .bss, undefined symbols (float: no double math and no soft-double helper), a linked
   image of ``module_update`` (module_step + wrapper + newlib libm, ``--gc-sections``) whose
   .text is held to 8 KiB, and the worst stack: own frames from ``-fstack-usage
   -fcallgraph-info=su``, and over the whole image (libm included) from its disassembly, held
   to 1 KiB (both targets for the float profile; the double profile is reported).
6. ``casadi-external`` (after ``closed-loop``'s ``make shared``): ``casadi.external`` loads
   every function of the host shared library (built with CasADi's ``casadi_int``, ``long
   long``) in a child Python and agrees with the CasADi Function.
7. ``sanitize`` (with ``sanitize=True``): :mod:`vrs_symbolic.codegen.sanitize`.
8. ``parity-qemu``: with ``arm-linux-gnueabihf-gcc`` and ``qemu-arm``: the parity harness built
   static for 32-bit ARM and run under qemu on the same inputs.

The scratch copy lives in a temporary folder: the bundle folder only receives
``check_report.json`` (written by the CLI).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vrs_symbolic.codegen import parity as par
from vrs_symbolic.codegen.bundle import Bundle
from vrs_symbolic.codegen.postprocess import MATH_FUNCTIONS
from vrs_symbolic.codegen.sanitize import DEFAULT_FUZZ_CALLS, sanitizer_step
from vrs_symbolic.codegen.stack import image_stack_report, stack_report
from vrs_symbolic.codegen.steps import CheckStep
from vrs_symbolic.codegen.tools import _run, _sections, _StepFailed, toolchains

__all__ = ["CheckStep", "CheckReport", "run_check", "toolchains", "stack_report", "BANNED_SYMBOL",
           "image_stack_report", "DOUBLE_SYMBOL", "M4_TEXT_TARGET", "M4_STACK_TARGET", "CLOSED_LOOP_TOLERANCE"]

#: Undefined symbols the library objects must not have: heap and stdio.
BANNED_SYMBOL = re.compile(
    r"^_*(malloc|calloc|realloc|free|aligned_alloc|posix_memalign|memalign|valloc|"
    r"(v|f|s|sn|as|d)?printf|puts|putchar|fputs|fputc|fwrite|fopen|_malloc_r|_free_r|_printf_r)(_r)?$"
)
#: Undefined symbols that betray double arithmetic in a float build.
DOUBLE_SYMBOL = re.compile(
    r"^(" + "|".join(MATH_FUNCTIONS) + r")$|^__aeabi_(d[a-z0-9]+|f2d|i2d|ui2d|l2d|ul2d)$|^__(extendsfdf2|truncdfsf2)$"
)
#: Targets of the issue for module_step with the wrapper on a Cortex-M4F.
M4_TEXT_TARGET = 8 * 1024
M4_STACK_TARGET = 1024
CLOSED_LOOP_TOLERANCE = 1e-9
#: The host-timing step: calls per run and runs (median reported).
TIMING_CALLS = 20_000
TIMING_REPEATS = 9
M4_FLAGS = "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os"


@dataclass
class CheckReport:
    """The steps of :func:`run_check` and their outcome.

    Attributes
    ----------
    precision : str
        ``"double"`` or ``"float"``.
    prefix : str
        The bundle's symbol prefix.
    steps : list of CheckStep
        In order; each has a name, a status (``ok``, ``FAIL``, ``skipped``) and details.
    provenance : dict
        The bundle's provenance record.
    """

    precision: str
    prefix: str
    steps: list[CheckStep] = field(default_factory=list)
    provenance: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(s.status != "FAIL" for s in self.steps)

    def add(self, step: CheckStep) -> CheckStep:
        self.steps.append(step)
        return step

    def step(self, name: str) -> CheckStep:
        for s in self.steps:
            if s.name == name:
                return s
        raise KeyError(name)

    def lines(self) -> list[str]:
        out = []
        for s in self.steps:
            out.append(s.line())
            for extra in s.details.get("lines", []):
                out.append("          " + extra)
        out.append(f"check {'passed' if self.passed else 'FAILED'} ({self.precision}, prefix {self.prefix})")
        return out

    def as_dict(self) -> dict:
        return {"provenance": self.provenance, "precision": self.precision, "prefix": self.prefix,
                "passed": self.passed,
                "steps": [{"name": s.name, "status": s.status, "summary": s.summary,
                           **{k: v for k, v in s.details.items()}} for s in self.steps]}

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), indent=2, default=float) + "\n"


def _library_objects(build: Path, bundle: Bundle) -> list[Path]:
    names = [n[:-2] for n in bundle.files if n.endswith(".c") and n not in ("main.c", f"{bundle.config.prefix}parity.c")]
    return [build / f"{n}.o" for n in sorted(names)]


def _symbols(nm: str, obj: Path) -> list[tuple[str, str]]:
    """(type, name) of every symbol of an object (``nm`` POSIX format)."""
    out = _run([nm, "-P", str(obj)]).stdout
    rows = []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2:
            rows.append((parts[1], parts[0]))
    return rows


def _undefined(nm: str, obj: Path) -> list[str]:
    return sorted({name for kind, name in _symbols(nm, obj) if kind == "U"})


def _writable(nm: str, obj: Path) -> list[str]:
    return sorted(f"{name} ({kind})" for kind, name in _symbols(nm, obj) if kind in "bBdDgGsSC")


def _symbol_check(bundle: Bundle, objects: list[Path], nm: str, float_profile: bool) -> tuple[list[str], dict]:
    problems, undefined_all, writable_all = [], {}, {}
    for obj in objects:
        undefined = _undefined(nm, obj)
        undefined_all[obj.name] = undefined
        banned = [s for s in undefined if BANNED_SYMBOL.match(s)]
        if banned:
            problems.append(f"{obj.name} needs {banned}")
        if float_profile:
            doubles = [s for s in undefined if DOUBLE_SYMBOL.match(s)]
            if doubles:
                problems.append(f"{obj.name} (float profile) calls double functions {doubles}")
        writable = _writable(nm, obj)
        writable_all[obj.name] = writable
        if writable:
            problems.append(f"{obj.name} has writable data {writable}")
    return problems, {"undefined": undefined_all, "writable": writable_all}


# --- the steps -------------------------------------------------------------------------------

def _host_build(bundle: Bundle, work: Path, tools) -> CheckStep:
    _run([tools["make"], "-C", str(work), "all"])
    example = work / "build" / f"{bundle.config.prefix}example"
    proc = subprocess.run([str(example)], capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        raise _StepFailed(f"example exited {proc.returncode}: {proc.stdout.strip()[-300:]}")
    last = proc.stdout.strip().splitlines()[-1]
    return CheckStep("host-build", "ok", f"cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic -Wdouble-promotion: "
                     f"clean; example: {last}", {"example_output": proc.stdout})


def _parity_inputs(bundle: Bundle, samples: int, seed: int):
    """Per function: inputs (rounded for float), reference outputs, kept mask, kappa."""
    prepared = {}
    for index, exported in enumerate(bundle.functions):
        rng = np.random.default_rng([seed, index])
        inputs = par.sample_inputs(exported.key, exported.function, par.sample_count(exported.key, samples), rng,
                                   bundle.config.gains)
        if bundle.config.precision == "float":
            inputs = par.round_to_float(inputs)
        reference = par.reference_outputs(exported.function, inputs)
        keep = par.switching_guard(exported.key, exported.function, inputs, reference)
        kappa = par.condition_numbers(exported.function, inputs, reference) if bundle.config.precision == "float" else None
        prepared[exported.key] = (inputs, reference, keep, kappa)
    return prepared


def _run_parity(bundle: Bundle, prepared, harness: list[str], work: Path, target: str) -> CheckStep:
    results = []
    for exported in bundle.functions:
        inputs, reference, keep, kappa = prepared[exported.key]
        in_path, out_path = work / f"parity_{exported.key}.in", work / f"parity_{exported.key}_{target}.out"
        in_path.write_bytes(par.pack_records(inputs))
        _run(harness + [exported.key, str(in_path), str(out_path)], timeout=900)
        c_out = par.unpack_records(out_path.read_bytes(), exported.function, inputs[0].shape[0])
        results.append(par.compare(exported.key, exported.function, bundle.config.precision, c_out, reference,
                                   keep, kappa, target))
    ok = all(r.passed for r in results)
    worst = max(results, key=lambda r: r.max_error)
    summary = (f"{len(results)} functions x {results[0].n_samples} samples, max err {worst.max_error:.2e} "
               f"({worst.function} {worst.worst_output})")
    if bundle.config.precision == "float":
        summary += f", well-conditioned max {max(r.max_error_well_conditioned for r in results):.2e}"
    return CheckStep(f"parity-{target}", "ok" if ok else "FAIL", summary,
                     {"results": [r.as_dict() for r in results], "lines": [r.line() for r in results]})


_EXTERNAL_PROBE = """
import sys, numpy as np, casadi as ca
library = sys.argv[1]
data = np.load(sys.argv[2], allow_pickle=False)
out = {}
for name in sys.argv[3:]:
    f = ca.external(name, library)
    args = [data[f"{name}_in{i}"] for i in range(f.n_in())]
    res = f.call([ca.DM(a) for a in args])
    for j, r in enumerate(res):
        out[f"{name}_out{j}"] = np.asarray(r.full(), dtype=float).ravel(order="F")
np.savez(sys.argv[2].replace(".npz", "_out.npz"), **out)
"""


def _casadi_external(bundle: Bundle, work: Path) -> CheckStep:
    """``casadi.external`` loads every function of the host shared library and agrees with CasADi.

    Run in a child Python: a casadi_int mismatch crashes the loader (SIGSEGV), which must be a
    FAIL of this step, not of the check.
    """
    import sys

    library = next((work / "build-pic").glob("lib*bundle.so"))
    if bundle.config.precision != "double":
        return CheckStep("casadi-external", "skipped", "float profile: casadi.external calls with double arguments "
                                                       "(casadi_real = float is for the MCU and ctypes)")
    rng = np.random.default_rng(7)
    names, inputs, expected = [], {}, {}
    for exported in bundle.functions:
        name = bundle.config.prefix + exported.key
        f = exported.function
        sample = par.sample_inputs(exported.key, f, 1, rng, bundle.config.gains)
        for i, a in enumerate(sample):
            inputs[f"{name}_in{i}"] = np.asarray(a, dtype=float).reshape(-1)
        for j, r in enumerate(par.reference_outputs(f, sample)):
            expected[f"{name}_out{j}"] = r.reshape(-1)
        names.append(name)
    probe = work / "external_probe.npz"
    np.savez(probe, **inputs)
    proc = subprocess.run([sys.executable, "-c", _EXTERNAL_PROBE, str(library), str(probe), *names],
                          capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        reason = " | ".join((proc.stderr or "").strip().splitlines()[-3:]) or f"exit {proc.returncode}"
        return CheckStep("casadi-external", "FAIL", f"casadi.external on {library.name} failed: {reason}")
    got = np.load(work / "external_probe_out.npz")
    worst = max(float(np.max(np.abs(got[k] - v), initial=0.0)) for k, v in expected.items())
    ok = worst <= 1e-12 * (1 + max(float(np.max(np.abs(v), initial=0.0)) for v in expected.values()))
    return CheckStep("casadi-external", "ok" if ok else "FAIL",
                     f"casadi.external loads {len(names)} functions of {library.name} (casadi_int = long long); "
                     f"max deviation from CasADi {worst:.2e}", {"max_deviation": worst})


def _closed_loop(bundle: Bundle, work: Path) -> CheckStep:
    from vrs_symbolic.codegen.closed_loop import circle_closed_loop, trajectory_deviation
    from vrs_symbolic.codegen.native import NativeBundle

    library = next((work / "build-pic").glob("lib*bundle.so"))
    native = NativeBundle(library, bundle.config.prefix, bundle.config.precision, bundle.functions)
    exported = bundle.function("module_step")
    options = bundle.config.options
    loop_c = circle_closed_loop(native.function("module_step"), gains=bundle.config.gains, options=options)
    loop_ref = circle_closed_loop(exported.function, gains=bundle.config.gains, options=options)
    deviation = trajectory_deviation(loop_c, loop_ref)
    gated = bundle.config.precision == "double"
    ok = deviation <= CLOSED_LOOP_TOLERANCE or not gated
    summary = (f"one module on a circle, {len(loop_c.torques)} periods, C (ctypes) vs CasADi: max state deviation "
               f"{deviation:.2e}" + (f" (<= {CLOSED_LOOP_TOLERANCE:g})" if gated else " (float: reported, not held to 1e-9)"))
    return CheckStep("closed-loop", "ok" if ok else "FAIL", summary, {"max_state_deviation": deviation})


def _host_timing(bundle: Bundle, work: Path, cc: str) -> CheckStep:
    """ns per call of module_update and module_step on the host, on a closed-loop input stream
    (:mod:`vrs_symbolic.codegen.timing`); reported, not held to a figure (a shared host's load moves it)."""
    from vrs_symbolic.codegen.timing import N_DISTINCT, closed_loop_inputs, time_module_update

    p = bundle.config.prefix
    library = work / "build" / f"lib{p}bundle.a"
    if not library.exists():
        return CheckStep("host-timing", "skipped", f"{library.name} was not built")
    step = bundle.function("module_step").function
    inputs = closed_loop_inputs(step, N_DISTINCT, gains=bundle.config.gains, options=bundle.config.options)
    if bundle.config.precision == "float":
        inputs = par.round_to_float(inputs)
    try:
        ns = time_module_update(work, library, inputs, prefix=p, calls=TIMING_CALLS, repeats=TIMING_REPEATS, cc=cc)
    except (subprocess.CalledProcessError, RuntimeError) as exc:
        detail = getattr(exc, "stderr", None) or str(exc)
        return CheckStep("host-timing", "FAIL", f"the timing harness failed: {str(detail).strip()[-400:]}")
    return CheckStep("host-timing", "ok",
                     f"host {p}module_update {ns['module_update']:.0f} ns per call, {p}module_step "
                     f"{ns['module_step']:.0f} ns (median of {TIMING_REPEATS} runs of {TIMING_CALLS} calls, closed-loop "
                     "inputs; this machine at its load)", {"ns": ns})


def _m4(bundle: Bundle, work: Path, tools) -> CheckStep:
    _run([tools["make"], "-C", str(work), "m4"])
    build = work / "build-m4"
    p = bundle.config.prefix
    objects = _library_objects(build, bundle)
    sizes = {o.name: _sections(tools["m4_size"], o) for o in objects}
    problems, symbols = _symbol_check(bundle, objects, tools["m4_nm"], bundle.config.precision == "float")
    module_objs = [f"{p}module_step.o", f"{p}module.o"]
    module_text = sum(sizes[o]["text"] for o in module_objs)
    elf = build / f"{p}module_update.elf"
    image = _sections(tools["m4_size"], elf)
    # Our share of the linked image: the sizes of the functions our objects define.
    own_names = {name for o in objects for kind, name in _symbols(tools["m4_nm"], o) if kind in "tT"}
    own_text = 0
    for line in _run([tools["m4_nm"], "-S", "-P", str(elf)]).stdout.splitlines():
        parts = line.split()
        if len(parts) >= 4 and parts[1] in "tT" and parts[0] in own_names:
            own_text += int(parts[3], 16)
    ci_files = sorted(build.glob("*.ci"))
    stack_update = stack_report(ci_files, f"{p}module_update")
    stack_pursuit = stack_report(ci_files, f"{p}pursuit_update")
    objdump = shutil.which("arm-none-eabi-objdump")
    stack_image = image_stack_report(objdump, elf, f"{p}module_update") if objdump else None
    if stack_update["dynamic"]:
        problems.append(f"dynamic stack frames {stack_update['dynamic']}")
    if stack_image and stack_image["indirect_calls"]:
        problems.append(f"indirect calls in {stack_image['indirect_calls']}: stack bound unknown")
    worst_stack = stack_image["bytes"] if stack_image else stack_update["bytes"]
    float_profile = bundle.config.precision == "float"
    if float_profile and (image["text"] > M4_TEXT_TARGET or worst_stack > M4_STACK_TARGET):
        problems.append(f"module_step + wrapper image: .text {image['text']} B (target {M4_TEXT_TARGET}), "
                        f"stack {worst_stack} B (target {M4_STACK_TARGET})")
    math_calls = sorted({s for o in module_objs for s in symbols["undefined"][o]})
    text_target = f"target <= {M4_TEXT_TARGET}" if float_profile else "the 8 KiB target is for the float profile"
    stack_target = f"target <= {M4_STACK_TARGET}" if float_profile else "the 1 KiB target is for the float profile"
    lines = [
        f"arm-none-eabi-gcc {M4_FLAGS} -ffunction-sections -fdata-sections",
        "objects .text/.rodata/.data/.bss (B): "
        + ", ".join(f"{n} {s['text']}/{s['rodata']}/{s['data']}/{s['bss']}" for n, s in sizes.items()),
        f"linked image of {p}module_update (module_step + wrapper + newlib libm, --gc-sections): .text {image['text']} B "
        f"({text_target}), .rodata {image['rodata']} B, .data {image['data']} B, .bss {image['bss']} B; "
        f"our functions {own_text} B of it, the rest libm (.data is newlib's reent/errno: ours is 0)",
        f"stack (gcc -fstack-usage, own frames): {p}module_update {stack_update['bytes']} B via "
        + " -> ".join(stack_update["path"]),
    ]
    if stack_image:
        lines.append(f"stack (whole image incl. libm, from the disassembly): {stack_image['bytes']} B "
                     f"({stack_target}) via " + " -> ".join(stack_image["path"]))
    lines += [f"stack (gcc -fstack-usage, own frames): {p}pursuit_update {stack_pursuit['bytes']} B",
              f"undefined symbols of {' + '.join(module_objs)}: {' '.join(math_calls)}"]
    summary = (f"module_step + wrapper: .text {image['text']} B linked with libm (ours {own_text} B), "
               f".data/.bss of ours 0, worst stack {worst_stack} B; undefined: "
               + " ".join(s for s in math_calls if not s.startswith(p)))
    if problems:
        summary += "; " + "; ".join(problems)
    return CheckStep("m4", "FAIL" if problems else "ok", summary, {
        "flags": M4_FLAGS, "objects": sizes, "module_step_wrapper_object_text": module_text,
        "image": image, "image_own_text": own_text, "stack_module_update": stack_update,
        "stack_image_module_update": stack_image, "stack_pursuit_update": stack_pursuit,
        "symbols": symbols, "lines": lines})


def _newlib_libm(m4_cc: str) -> str | None:
    """Path of the hard-float Cortex-M4 libm.a, or None (newlib not installed)."""
    proc = subprocess.run([m4_cc, *M4_FLAGS.split(), "-print-file-name=libm.a"], capture_output=True, text=True)
    path = proc.stdout.strip()
    return path if proc.returncode == 0 and os.path.isabs(path) and os.path.exists(path) else None


def run_check(bundle: Bundle, *, samples: int = 10_000, seed: int = 2024, cross: bool = True,
              keep_work: str | os.PathLike | None = None, log=None, sanitize: bool = False,
              fuzz_calls: int | None = None) -> CheckReport:
    """Run every step on a written bundle (``bundle.directory``); see the module docstring.

    Parameters
    ----------
    bundle : Bundle
        A bundle written by :func:`~vrs_symbolic.codegen.bundle.generate_bundle`.
    samples : int, default 10000
        Random inputs per function for the parity checks (>= 1).
    seed : int, default 2024
        Seed of those inputs.
    cross : bool, default True
        Also run the ARM steps (Cortex-M4F objects, qemu parity) where the toolchains exist.
    sanitize : bool, default False
        Add the ``sanitize`` step (:mod:`vrs_symbolic.codegen.sanitize`: the wrapper fuzzed
        under ASan + UBSan).
    fuzz_calls : int, optional
        Iterations of that fuzzing (default: the sanitize module's).
    keep_work : str or path-like, optional
        Keep the scratch build there instead of a deleted temporary folder.
    log : callable, optional
        Receives each step's line as it completes (e.g. ``print``).

    Returns
    -------
    CheckReport
        The steps, each ok / FAIL / skipped with a reason; ``passed`` is False on any FAIL.
    """
    if bundle.directory is None:
        raise ValueError("run_check: write the bundle first (generate_bundle / write_bundle)")
    if samples < 1:
        raise ValueError(f"samples: expected >= 1, got {samples}")
    report = CheckReport(bundle.config.precision, bundle.config.prefix, provenance=bundle.provenance)
    tools = toolchains()
    say = log or (lambda line: None)

    def record(step: CheckStep) -> None:
        report.add(step)
        say(step.line())

    if not tools["cc"] or not tools["make"]:
        record(CheckStep("host-build", "FAIL", "no host C compiler (cc) or make on PATH"))
        return report
    tmp = None
    if keep_work is not None:
        work = Path(keep_work)
        work.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="vrs_codegen_check_")
        work = Path(tmp.name)
    try:
        for name in bundle.files:
            shutil.copy2(Path(bundle.directory) / name, work / name)
        try:
            record(_host_build(bundle, work, tools))
        except _StepFailed as exc:
            record(CheckStep("host-build", "FAIL", str(exc)))
            return report
        objects = _library_objects(work / "build", bundle)
        problems, symbols = _symbol_check(bundle, objects, tools["nm"] or "nm", bundle.config.precision == "float")
        record(CheckStep("symbols", "FAIL" if problems else "ok",
                         "; ".join(problems) if problems else
                         f"{len(objects)} library objects: no malloc/free/printf, no writable data"
                         + (", no double math calls" if bundle.config.precision == "float" else ""),
                         {"host_symbols": symbols}))
        t0 = time.perf_counter()
        prepared = _parity_inputs(bundle, samples, seed)
        harness = [str(work / "build" / f"{bundle.config.prefix}parity")]
        try:
            step = _run_parity(bundle, prepared, harness, work, "host")
            step.details["seconds"] = time.perf_counter() - t0
            record(step)
        except _StepFailed as exc:
            record(CheckStep("parity-host", "FAIL", str(exc)))
        try:
            _run([tools["make"], "-C", str(work), "shared"])
            record(_casadi_external(bundle, work))
            record(_closed_loop(bundle, work))
        except _StepFailed as exc:
            record(CheckStep("closed-loop", "FAIL", str(exc)))
        record(_host_timing(bundle, work, tools["cc"]))
        if sanitize:
            record(sanitizer_step(bundle, work, tools["cc"], calls=fuzz_calls or DEFAULT_FUZZ_CALLS, seed=seed))
        if not cross:
            record(CheckStep("m4", "skipped", "cross-compilation disabled (cross=False)"))
            record(CheckStep("parity-qemu", "skipped", "cross-compilation disabled (cross=False)"))
            return report
        newlib = _newlib_libm(tools["m4_cc"]) if tools["m4_cc"] else None
        if tools["m4_cc"] and tools["m4_nm"] and tools["m4_size"] and newlib:
            try:
                record(_m4(bundle, work, tools))
            except _StepFailed as exc:
                record(CheckStep("m4", "FAIL", str(exc)))
        else:
            what = "newlib's libm for arm-none-eabi" if tools["m4_cc"] else "arm-none-eabi-gcc"
            record(CheckStep("m4", "skipped", f"{what} not found (Debian: gcc-arm-none-eabi "
                                              "libnewlib-arm-none-eabi)"))
        if tools["armhf_cc"] and tools["qemu"]:
            try:
                _run([tools["make"], "-C", str(work), "armhf-parity"])
                harness = [tools["qemu"], str(work / "build-armhf" / f"{bundle.config.prefix}parity")]
                record(_run_parity(bundle, prepared, harness, work, "qemu"))
            except _StepFailed as exc:
                record(CheckStep("parity-qemu", "FAIL", str(exc)))
        else:
            missing = [n for n, k in (("arm-linux-gnueabihf-gcc", "armhf_cc"), ("qemu-arm", "qemu")) if not tools[k]]
            record(CheckStep("parity-qemu", "skipped", f"{' and '.join(missing)} not found (Debian: "
                                                       "gcc-arm-linux-gnueabihf qemu-user)"))
        return report
    finally:
        if tmp is not None:
            tmp.cleanup()
