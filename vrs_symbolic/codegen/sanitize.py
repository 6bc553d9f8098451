"""``vrs codegen --check --sanitize``: the bundle's wrapper under AddressSanitizer and UBSan.

The library sources and a fuzz harness (``templates/fuzz.c.in``, written into the check's
scratch folder only: it is not part of the bundle) are built with
``-fsanitize=address,undefined -fno-sanitize-recover=all`` and run on random calls, half in
range (the bundle's gain set perturbed, moderate poses and speeds) and half out of range (NaN,
infinities, huge, zero, negative and subnormal entries, NULL pointers). The step fails on any
sanitizer finding, and when the wrapper breaks its contract: ``OK`` with a non-finite output
or state, or an error status that wrote the state or the outputs; and when an in-range
configuration fails ``module_config_check`` (the harness would not reach the law).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

from vrs_symbolic.codegen.bundle import Bundle, _fill, _template, module_gain_vector
from vrs_symbolic.codegen.steps import CheckStep

__all__ = ["SANITIZE_FLAGS", "DEFAULT_FUZZ_CALLS", "render_fuzz_harness", "parse_fuzz_counts", "sanitizer_step"]

SANITIZE_FLAGS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1"]
#: iterations of the harness (each makes three wrapper calls)
DEFAULT_FUZZ_CALLS = 100_000


def _numbers(values) -> str:
    return ", ".join(repr(float(v)) for v in values)


def render_fuzz_harness(bundle: Bundle) -> str:
    """The C text of the fuzz harness for ``bundle`` (its prefix and its gain set's values).

    The module gains are the ``gains`` vector of the bundle's ``module_step`` (with rate-aware
    options, the rate-aware numbers follow the module gains), as in the bundle's ``main.c``.
    """
    config = bundle.config
    gains = config.gains
    speed_cap = ("" if not config.options.speed_cap else
                 f"\n    for (i = 0; i < {config.upper}SPEED_CAP_SIZE; ++i) pi.speed_cap[i] = draw(0.0, 10.0, in_range);")
    return _fill(_template("fuzz.c.in"), {
        "GAINS": _numbers(module_gain_vector(config)), "MODEL": _numbers(gains.model.to_vector()),
        "PURSUIT": _numbers(gains.pursuit.to_vector()), "SPEED_CAP_DRAW": speed_cap,
        "PU": config.upper, "P": config.prefix}, "fuzz.c.in")


FUZZ_COUNTS = re.compile(r"calls (\d+) ok (\d+) errors (\d+) broken (\d+); in-range configurations (\d+): "
                         r"module_config_check OK (\d+), pursuit_config_check OK (\d+)")


def parse_fuzz_counts(line: str) -> dict[str, int]:
    """The counts of the harness's last line, by name (``calls``, ``ok``, ``errors``, ``broken``,
    ``in_range``, ``module_config_ok``, ``pursuit_config_ok``)."""
    m = FUZZ_COUNTS.search(line)
    if m is None:
        raise ValueError(f"line: expected the fuzz harness's counts, got {line!r}")
    names = ("calls", "ok", "errors", "broken", "in_range", "module_config_ok", "pursuit_config_ok")
    return dict(zip(names, (int(g) for g in m.groups())))


def sanitizer_step(bundle: Bundle, work: Path, cc: str, *, calls: int = DEFAULT_FUZZ_CALLS, seed: int = 2024):
    """Build the library and the harness with the sanitizers in ``work`` and run it.

    Returns
    -------
    CheckStep
        ``sanitize``: ok with the call counts, FAIL with the first lines of the finding.
    """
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
    parsed = parse_fuzz_counts(counts)
    if parsed["module_config_ok"] != parsed["in_range"]:
        # the in-range draws would not reach the law: the harness and the bundle are out of step
        return CheckStep("sanitize", "FAIL", f"{counts}: in-range configurations failed module_config_check "
                                             "(the harness's gains do not fit the bundle's module_step)",
                         {"counts": counts, "parsed": parsed, "calls": calls, "seed": seed})
    return CheckStep("sanitize", "ok", f"ASan+UBSan, {counts} (in-range and out-of-range inputs, seed {seed}): "
                                       "no finding, OK only with finite outputs, no state written on error",
                     {"counts": counts, "parsed": parsed, "calls": calls, "seed": seed})
