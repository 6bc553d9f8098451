"""The whole on-board controller linked for a Cortex-M4F: .text by part and the worst stack per entry point.

:func:`onboard_footprint` links, from a bundle's ``make m4`` objects (float profile, ``-Os``,
``-ffunction-sections``), one image holding ``vrs_onboard_update`` (sensing, reference,
admittance, tracking), ``vrs_path_update`` (the path search on the 2,000-point table),
``vrs_pursuit_update`` (the PPC-PID), ``vrs_estimator_step`` and ``vrs_vrs_step`` (the leader's
VRS), with newlib's libm and ``--gc-sections``: what one module running everything flashes.
The path table (2 x 2000 reals) is the application's .rodata and not in the image.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from vrs_symbolic.codegen.stack import image_stack_report
from vrs_symbolic.codegen.tools import _run, _sections

__all__ = ["ONBOARD_ENTRY_POINTS", "ONBOARD_TEXT_TARGET", "ONBOARD_STACK_TARGET", "onboard_footprint"]

#: The entry points of the on-board image (prefix ``vrs_`` replaced by the bundle's).
ONBOARD_ENTRY_POINTS = ("onboard_update", "path_update", "pursuit_update", "estimator_step", "vrs_step")
#: Issue 24's targets for that image on a Cortex-M4F, float profile.
ONBOARD_TEXT_TARGET = 16 * 1024
ONBOARD_STACK_TARGET = 2 * 1024

_M4_FLAGS = "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os"


def onboard_footprint(build: str | Path, prefix: str = "vrs_") -> dict | None:
    """Link the on-board image from ``build`` (a bundle's ``build-m4/``) and measure it.

    Returns None without ``arm-none-eabi-gcc`` / ``-nm`` / ``-size`` / ``-objdump``. Otherwise
    ``image`` (.text / .rodata / .data / .bss of the ELF, B), ``text_by_part`` (.text of the
    image's functions by the object that defines them, ``"libm / libc"`` for the rest, B) and
    ``stack_bytes`` (worst stack of each entry point over the image, libm included, from its
    disassembly, B).
    """
    tools = {k: shutil.which(f"arm-none-eabi-{k}") for k in ("gcc", "nm", "size", "objdump")}
    if not all(tools.values()):
        return None
    build = Path(build)
    entries = [prefix + e for e in ONBOARD_ENTRY_POINTS]
    elf = build / f"{prefix}onboard.elf"
    _run([tools["gcc"], *_M4_FLAGS.split(), "-nostartfiles", "--specs=nano.specs", "--specs=nosys.specs",
          "-Wl,--gc-sections", f"-Wl,-e,{entries[0]}", *[f"-Wl,-u,{e}" for e in entries[1:]], "-o", str(elf),
          str(build / f"{prefix}module.o"), str(build / f"lib{prefix}bundle.a"), "-lm"])
    owner = {}
    for obj in sorted(build.glob("*.o")):
        for line in _run([tools["nm"], str(obj)]).stdout.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[1] in "tT":
                owner[parts[2]] = obj.stem
    by_part: dict[str, int] = {}
    for line in _run([tools["nm"], "-S", str(elf)]).stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tTW":
            key = owner.get(parts[3], "libm / libc")
            by_part[key] = by_part.get(key, 0) + int(parts[1], 16)
    return {"image": _sections(tools["size"], elf),
            "text_by_part": dict(sorted(by_part.items(), key=lambda kv: -kv[1])),
            "stack_bytes": {e: image_stack_report(tools["objdump"], elf, e)["bytes"] for e in entries}}
