"""The worst stack of a generated function: over the objects' call graph (``-fstack-usage
-fcallgraph-info=su``, :func:`stack_report`) and over a linked image from its disassembly, libm
included (:func:`image_stack_report`). Recursion is an error: the worst stack is then unbounded.
"""

from __future__ import annotations

import re
from pathlib import Path

from vrs_symbolic.codegen.tools import _run, _StepFailed

__all__ = ["image_stack_report", "stack_report"]

_CI_NODE = re.compile(r'node: \{ title: "(?P<title>[^"]+)" label: "(?P<label>[^"]*)"')
_CI_EDGE = re.compile(r'edge: \{ sourcename: "(?P<src>[^"]+)" targetname: "(?P<dst>[^"]+)"')


def _read_callgraph(ci_files: list[Path]) -> tuple[dict[str, tuple[int, str]], dict[str, set[str]]]:
    nodes: dict[str, tuple[int, str]] = {}
    edges: dict[str, set[str]] = {}
    for ci in ci_files:
        text = ci.read_text()
        for m in _CI_NODE.finditer(text):
            label = m.group("label").replace("\\n", "\n")
            sm = re.search(r"(\d+) bytes \(([^)]*)\)", label)
            if sm:
                nodes[m.group("title")] = (int(sm.group(1)), sm.group(2))
            else:
                nodes.setdefault(m.group("title"), (-1, "external"))
        for m in _CI_EDGE.finditer(text):
            edges.setdefault(m.group("src"), set()).add(m.group("dst"))
    return nodes, edges


def stack_report(ci_files: list[Path], root: str) -> dict:
    """Worst stack depth from ``root`` along the call graph of ``-fcallgraph-info=su``.

    Frames of functions outside the objects (libm's ``sinf`` ...) are unknown and counted as 0;
    they are listed under ``external``. ``dynamic`` frames (VLA / alloca) are reported.
    """
    nodes, edges = _read_callgraph(ci_files)
    if root not in nodes:
        raise _StepFailed(f"stack: {root} not found in the call graph {sorted(nodes)[:10]}")
    memo: dict[str, tuple[int, list[str]]] = {}
    external: set[str] = set()
    dynamic: list[str] = []

    def worst(name: str, active: tuple[str, ...]) -> tuple[int, list[str]]:
        if name in active:
            raise _StepFailed(f"stack: recursion through {name}: the worst stack is unbounded")
        if name in memo:
            return memo[name]
        own, kind = nodes.get(name, (-1, "external"))
        if own < 0:
            external.add(name)
            memo[name] = (0, [f"{name} (external, not counted)"])
            return memo[name]
        if kind != "static":
            dynamic.append(f"{name} ({kind})")
        best, best_path = 0, []
        for callee in sorted(edges.get(name, ())):
            depth, path = worst(callee, active + (name,))
            if depth > best or not best_path:
                best, best_path = depth, path
        memo[name] = (own + best, [f"{name} ({own} B)"] + best_path)
        return memo[name]

    total, path = worst(root, ())
    return {"root": root, "bytes": total, "path": path, "external": sorted(external), "dynamic": dynamic}


_FUNCTION_LABEL = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
_INSN = re.compile(r"^\s*([0-9a-f]+):\s+(\S+)\s*(.*)$")
_REG_LIST = re.compile(r"\{([^}]*)\}")


def _register_count(reg_list: str) -> tuple[int, int]:
    """(number of core / single registers, number of double registers) in ``{r4, r5, d8-d15}``."""
    core, doubles = 0, 0
    for item in (x.strip() for x in reg_list.split(",") if x.strip()):
        m = re.match(r"([a-z]+)(\d*)(?:-([a-z]+)(\d+))?$", item)
        if not m:
            core += 1
            continue
        count = int(m.group(4)) - int(m.group(2)) + 1 if m.group(3) else 1
        if m.group(1) == "d":
            doubles += count
        else:
            core += count  # r0-r12, sl, fp, ip, lr and s-registers are 4 bytes each
    return core, doubles


def image_stack_report(objdump: str, image: Path, root: str) -> dict:
    """Worst stack from ``root`` over the whole linked image, libm included, from its disassembly.

    Each function's frame is the sum of its stack decrements (push / stmdb sp! / vpush /
    sub sp, #n / str ... [sp, #-n]!), a conservative bound when a function has several paths;
    calls are ``bl`` and tail branches to another function. An indirect call (``blx rN``) makes
    the bound unknown and is reported.
    """
    listing = _run([objdump, "-d", "--no-show-raw-insn", str(image)]).stdout.splitlines()
    frames: dict[str, int] = {}
    calls: dict[str, set[str]] = {}
    indirect: set[str] = set()
    current = None
    for line in listing:
        m = _FUNCTION_LABEL.match(line)
        if m:
            current = m.group(2)
            frames[current], calls[current] = 0, set()
            continue
        m = _INSN.match(line)
        if not m or current is None:
            continue
        op, operands = m.group(2), m.group(3)
        if op in ("push", "push.w", "vpush", "vpush.64", "vpush.32") or (op.startswith(("stmdb", "vstmdb")) and operands.startswith("sp!")):
            core, doubles = _register_count(_REG_LIST.search(operands).group(1))
            frames[current] += 4 * core + 8 * doubles
        elif re.match(r"sub(w|s|\.w)?$", op) and re.match(r"sp, (sp, )?#\d+", operands):
            frames[current] += int(re.search(r"#(\d+)", operands).group(1))
        elif op.startswith("str") and re.search(r"\[sp, #-(\d+)\]!", operands):
            frames[current] += int(re.search(r"\[sp, #-(\d+)\]!", operands).group(1))
        elif op.startswith("bl") and not op.startswith("blx"):
            target = re.search(r"<([^>+]+)>", operands)
            if target:
                calls[current].add(target.group(1))
        elif op.startswith("blx"):
            indirect.add(current)
        elif re.match(r"b(\.w|\.n)?$", op):
            target = re.search(r"<([^>+]+)>", operands)  # no "+0x": a branch to another function
            if target and target.group(1) != current:
                calls[current].add(target.group(1))
    if root not in frames:
        raise _StepFailed(f"stack: {root} not found in {image.name}")
    memo: dict[str, tuple[int, list[str]]] = {}

    def worst(name: str, active: tuple[str, ...]) -> tuple[int, list[str]]:
        if name in active:
            raise _StepFailed(f"stack: recursion through {name} in {image.name}")
        if name not in memo:
            best, best_path = 0, []
            for callee in sorted(calls.get(name, ())):
                depth, path = worst(callee, active + (name,))
                if depth > best:
                    best, best_path = depth, path
            memo[name] = (frames.get(name, 0) + best, [f"{name} ({frames.get(name, 0)} B)"] + best_path)
        return memo[name]

    total, path = worst(root, ())
    reachable, todo = set(), [root]
    while todo:
        name = todo.pop()
        if name not in reachable:
            reachable.add(name)
            todo += list(calls.get(name, ()))
    return {"root": root, "bytes": total, "path": path, "indirect_calls": sorted(indirect & reachable)}
