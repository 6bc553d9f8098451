"""The host and cross tools ``vrs codegen --check`` runs: where they are, running one (a failure
names the command and the end of its output), section sizes of an object or image.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

__all__ = ["toolchains"]


class _StepFailed(Exception):
    pass


def toolchains() -> dict[str, str | None]:
    """Paths of the tools the check uses (None where absent)."""
    names = {"cc": "cc", "make": "make", "nm": "nm", "size": "size", "m4_cc": "arm-none-eabi-gcc",
             "m4_nm": "arm-none-eabi-nm", "m4_size": "arm-none-eabi-size", "armhf_cc": "arm-linux-gnueabihf-gcc",
             "qemu": "qemu-arm"}
    return {k: shutil.which(v) for k, v in names.items()}


def _run(cmd: list[str], cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-15:]
        raise _StepFailed(f"`{' '.join(cmd)}` exited {proc.returncode}: " + " | ".join(tail))
    return proc


def _sections(size_tool: str, path: Path) -> dict[str, int]:
    """Section sizes (System V format) summed by kind: .text*, .rodata*, .data*, .bss*."""
    sums = {"text": 0, "rodata": 0, "data": 0, "bss": 0}
    for line in _run([size_tool, "-A", str(path)]).stdout.splitlines():
        parts = line.split()
        if len(parts) < 2 or not parts[1].isdigit():
            continue
        for kind in sums:
            if parts[0] == f".{kind}" or parts[0].startswith(f".{kind}."):
                sums[kind] += int(parts[1])
    return sums
