"""The whole on-board controller linked for a Cortex-M4F: .text by part and the worst stack per entry point.

:func:`onboard_footprint` links, from a bundle's ``make m4`` build (float profile, ``-Os``,
``-ffunction-sections``), one image holding ``vrs_onboard_update`` (sensing, reference,
admittance, tracking), ``vrs_path_update`` (the path search on the 2,000-point table),
``vrs_pursuit_update`` (the PPC-PID), ``vrs_estimator_step`` and ``vrs_vrs_step`` (the leader's
VRS), with newlib's libm and ``--gc-sections``: what one module running everything flashes.
The path table (2 x 2000 reals) is the application's .rodata and not in the image.

By default the image is built with link-time optimisation (the bundle's sources compiled again
with ``-flto`` next to the objects, in ``build-m4/lto/``: what a firmware build with ``-flto``
flashes); ``lto=False`` links ``make m4``'s own objects (``-Os`` alone).
"""

from __future__ import annotations

import re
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
_LTO_FLAGS = ("-flto", "-ffunction-sections", "-fdata-sections")
# a compiler's clone of a function (f.constprop.0, f.isra.0, f.part.0, f.lto_priv.0): the function's part
_CLONE = re.compile(r"\..*$")


def _lto_objects(build: Path, cc: str) -> list[Path]:
    """The bundle's sources of ``build``'s objects compiled with ``-flto`` into ``build/lto/``."""
    out = build / "lto"
    out.mkdir(exist_ok=True)
    objects = []
    for obj in sorted(build.glob("*.o")):
        target = out / obj.name
        source = build.parent / f"{obj.stem}.c"
        objects.append(target)
        if target.exists() and target.stat().st_mtime >= max(source.stat().st_mtime, obj.stat().st_mtime):
            continue  # compiled for an earlier image of the same build
        _run([cc, *_M4_FLAGS.split(), *_LTO_FLAGS, "-I", str(build.parent), "-c", str(build.parent / f"{obj.stem}.c"),
              "-o", str(target)])
    return objects


def onboard_footprint(build: str | Path, prefix: str = "vrs_", lto: bool = True,
                      entry_points: tuple[str, ...] = ONBOARD_ENTRY_POINTS) -> dict | None:
    """Link the on-board image from ``build`` (a bundle's ``build-m4/``) and measure it.

    ``lto``: build the image with ``-flto`` from the bundle's sources (default), or link the
    ``make m4`` objects as they are. ``entry_points``: the functions the image keeps (a part of
    :data:`ONBOARD_ENTRY_POINTS`, without the prefix: what the rest of the image costs).

    Returns None without ``arm-none-eabi-gcc`` / ``-nm`` / ``-size`` / ``-objdump``. Otherwise
    ``lto`` (bool), ``image`` (.text / .rodata / .data / .bss of the ELF, B), ``text_by_part``
    (.text of the image's functions by the object that defines them, ``"libm / libc"`` for the
    rest, B; with ``-flto`` code inlined across files counts in the part it was inlined into),
    ``stack_bytes`` (worst stack of each entry point over the image, libm included, from its
    disassembly, B), ``symbols`` (each function of the image and its .text, largest first, B)
    and, with ``lto``, ``objects`` (``image``, ``text_by_part`` and ``symbols`` of the same image
    linked from the ``make m4`` objects, where every function keeps its own part).
    """
    unknown = sorted(set(entry_points) - set(ONBOARD_ENTRY_POINTS))
    if not entry_points or unknown:
        raise ValueError(f"entry_points: expected some of {ONBOARD_ENTRY_POINTS}, got {entry_points!r}")
    tools = {k: shutil.which(f"arm-none-eabi-{k}") for k in ("gcc", "nm", "size", "objdump")}
    if not all(tools.values()):
        return None
    build = Path(build)
    entries = [prefix + e for e in entry_points]
    owner = {}
    for obj in sorted(build.glob("*.o")):
        for line in _run([tools["nm"], str(obj)]).stdout.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[1] in "tT":
                owner[_CLONE.sub("", parts[2])] = obj.stem
    name = f"{prefix}onboard" + ("" if tuple(entry_points) == ONBOARD_ENTRY_POINTS else "-" + "-".join(entry_points))
    plain = _link(tools, build, entries, owner, prefix, build / f"{name}.elf", lto=False)
    if not lto:
        measured, extra = plain, {}
    else:
        measured = _link(tools, build, entries, owner, prefix, build / f"{name}-lto.elf", lto=True)
        extra = {"objects": {k: v for k, v in plain.items() if k != "elf"}}
    elf = measured.pop("elf")
    return {"lto": lto, **measured,
            "stack_bytes": {e: image_stack_report(tools["objdump"], elf, e)["bytes"] for e in entries}, **extra}


def _link(tools: dict, build: Path, entries: list[str], owner: dict, prefix: str, elf: Path, lto: bool) -> dict:
    """Link the image ``elf`` (``-flto`` from the sources, or the ``make m4`` objects): its sections,
    .text by part and by function."""
    if lto:
        objects = _lto_objects(build, tools["gcc"])
        module = next(o for o in objects if o.stem == f"{prefix}module")
        inputs = [str(module), "-Wl,--start-group", *[str(o) for o in objects if o != module], "-Wl,--end-group"]
    else:
        inputs = [str(build / f"{prefix}module.o"), str(build / f"lib{prefix}bundle.a")]
    _run([tools["gcc"], *_M4_FLAGS.split(), *(_LTO_FLAGS if lto else ()), "-nostartfiles", "--specs=nano.specs",
          "--specs=nosys.specs", "-Wl,--gc-sections", f"-Wl,-e,{entries[0]}", *[f"-Wl,-u,{e}" for e in entries[1:]],
          "-o", str(elf), *inputs, "-lm"])
    by_part: dict[str, int] = {}
    symbols: list[tuple[str, int]] = []
    seen = set()  # identical functions merged by the linker (-flto): one address, several names, counted once
    for line in _run([tools["nm"], "-S", str(elf)]).stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tTW" and parts[0] not in seen:
            seen.add(parts[0])
            key = _owner_of(_CLONE.sub("", parts[3]), owner)
            by_part[key] = by_part.get(key, 0) + int(parts[1], 16)
            symbols.append((parts[3], int(parts[1], 16)))
    return {"image": _sections(tools["size"], elf), "text_by_part": dict(sorted(by_part.items(), key=lambda kv: -kv[1])),
            "symbols": sorted(symbols, key=lambda kv: -kv[1]), "elf": elf}


def _owner_of(name: str, owner: dict) -> str:
    """The object of a function: by name, else the longest object stem it is prefixed with (a generated
    file's static casadi_f0 is ``<stem>_f0``; one inlined in its object has no symbol there), else the library."""
    if name in owner:
        return owner[name]
    stems = [s for s in set(owner.values()) if name.startswith(s + "_")]
    return max(stems, key=len) if stems else "libm / libc"
