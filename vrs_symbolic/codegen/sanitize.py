"""``vrs codegen --check --sanitize``: the bundle's wrapper under AddressSanitizer and UBSan.

The library sources and a fuzz harness (``templates/fuzz.c.in``, written into the check's
scratch folder only: it is not part of the bundle) are built with
``-fsanitize=address,undefined -fno-sanitize-recover=all`` and run on random calls, half in
range (the bundle's gain set perturbed, moderate poses and speeds) and half out of range (NaN,
infinities, huge, zero, negative and subnormal entries, NULL pointers). The step fails on any
sanitizer finding, and when the wrapper breaks its contract: ``OK`` with a non-finite output
or state, or an error status that wrote the state or the outputs.
"""

from __future__ import annotations

import subprocess
from importlib import resources
from pathlib import Path

from vrs_symbolic.codegen.bundle import Bundle

__all__ = ["SANITIZE_FLAGS", "DEFAULT_FUZZ_CALLS", "render_fuzz_harness", "sanitizer_step"]

SANITIZE_FLAGS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1"]
#: iterations of the harness (each makes three wrapper calls)
DEFAULT_FUZZ_CALLS = 100_000


def _numbers(values) -> str:
    return ", ".join(repr(float(v)) for v in values)


def render_fuzz_harness(bundle: Bundle) -> str:
    """The C text of the fuzz harness for ``bundle`` (its prefix and its gain set's values)."""
    gains = bundle.config.gains
    text = resources.files("vrs_symbolic.codegen").joinpath("templates", "fuzz.c.in").read_text(encoding="utf-8")
    for key, value in (("@@GAINS@@", _numbers(gains.module.to_vector())), ("@@MODEL@@", _numbers(gains.model.to_vector())),
                       ("@@PURSUIT@@", _numbers(gains.pursuit.to_vector())), ("@@PU@@", bundle.config.upper),
                       ("@@P@@", bundle.config.prefix)):
        text = text.replace(key, value)
    return text


def sanitizer_step(bundle: Bundle, work: Path, cc: str, *, calls: int = DEFAULT_FUZZ_CALLS, seed: int = 2024):
    """Build the library and the harness with the sanitizers in ``work`` and run it.

    Returns
    -------
    CheckStep
        ``sanitize``: ok with the call counts, FAIL with the first lines of the finding.
    """
    from vrs_symbolic.codegen.check import CheckStep

    if isinstance(calls, bool) or not isinstance(calls, int) or calls < 1:
        raise ValueError(f"calls: expected a positive integer, got {calls!r}")
    p = bundle.config.prefix
    harness = work / f"{p}fuzz.c"
    harness.write_text(render_fuzz_harness(bundle), encoding="utf-8")
    sources = sorted(n for n in bundle.files if n.endswith(".c") and n not in ("main.c", f"{p}parity.c"))
    exe = work / f"{p}fuzz"
    build = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", *SANITIZE_FLAGS, "-I", str(work), str(harness),
                            *[str(work / s) for s in sources], "-o", str(exe), "-lm"],
                           capture_output=True, text=True, timeout=600)
    if build.returncode != 0:
        tail = " | ".join(build.stderr.strip().splitlines()[-8:])
        return CheckStep("sanitize", "FAIL", f"sanitizer build failed: {tail}")
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:exitcode=86",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1:exitcode=87", "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([str(exe), str(calls), str(seed)], capture_output=True, text=True, timeout=1800, env=env)
    counts = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    if proc.returncode != 0:
        finding = [ln for ln in proc.stderr.splitlines() if ln.strip()][:6]
        return CheckStep("sanitize", "FAIL", f"exit {proc.returncode}; {counts}; " + " | ".join(finding),
                         {"exit": proc.returncode, "stderr_head": proc.stderr[:4000]})
    return CheckStep("sanitize", "ok", f"ASan+UBSan, {counts} (in-range and out-of-range inputs, seed {seed}): "
                                       "no finding, OK only with finite outputs, no state written on error",
                     {"counts": counts, "calls": calls, "seed": seed})
