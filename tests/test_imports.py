"""Import contracts of the package, from its source (``ast``): module-level AND function-level imports.

- the symbolic layer imports nothing of the package above it except :data:`SYMBOLIC_MAY_IMPORT`
  (the parameter dataclasses of ``param_blocks``, a module without file I/O, and the number
  parser ``_expr``; the set may only shrink);
- no import cycle between modules, or between the subpackages, except the known ones below,
  which may only shrink (a cycle that is gone must be removed from the list, so the list stays
  exact). A function-level import that closes a cycle counts: it only hides it.

Imports under ``if TYPE_CHECKING:`` never run and are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "vrs_symbolic"

#: What ``vrs_symbolic.symbolic.*`` may import from the rest of the package (directly).
#: ``params`` (TOML reading) is left for ``symbolic/loop.py`` alone, to go next.
SYMBOLIC_MAY_IMPORT = frozenset({"vrs_symbolic._expr", "vrs_symbolic.param_blocks"})
#: ... and everything those reach in turn.
SYMBOLIC_MAY_REACH = SYMBOLIC_MAY_IMPORT | {"vrs_symbolic.errors"}

#: Module cycles still in the tree (issue 22): none. (Path's convenience constructors reach the
#: reader and the builders through ``paths._hooks``, where those register.)
KNOWN_MODULE_CYCLES: frozenset = frozenset()
#: Subpackage cycles still in the tree (top-level modules count as their own package). The slot
#: schedule of issue 21: the simulator runs a scenario's [formation_schedule] (schedule.run, which
#: plans with plan = true), the planner bounds the module speeds by the verifier's certified speed
#: at the control rate (verify.discrete), and the verifier's stability map simulates; the
#: uncertainty check reads the campaign's --vary syntax (campaign.variations) and the campaign's
#: metrics read the passage figures. To go: the simulator takes a planned schedule from its caller.
_SCHEDULE = frozenset({"vrs_symbolic.campaign", "vrs_symbolic.metrics", "vrs_symbolic.schedule", "vrs_symbolic.sim",
                       "vrs_symbolic.verify"})
KNOWN_PACKAGE_CYCLES = frozenset({_SCHEDULE})


def _is_type_checking_block(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def module_names(root: Path, package: str) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of ``root / package``."""
    names = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def import_graph(root: Path, package: str) -> dict[str, dict[str, list[tuple[int, str]]]]:
    """``{importer: {imported module of the package: [(line, "module" | "function"), ...]}}``.

    ``from a.b import c`` is an import of ``a.b.c`` when that is a module, else of ``a.b``;
    relative imports are resolved; imports inside functions are marked ``"function"``.
    """
    modules = module_names(root, package)

    def owner(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, dict[str, list[tuple[int, str]]]] = {}
    for name, path in modules.items():
        edges = graph.setdefault(name, {})
        here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]

        def add(target: str, line: int, where: str, importer=name, edges=edges) -> None:
            resolved = owner(target)
            if resolved is not None and resolved != importer:
                edges.setdefault(resolved, []).append((line, where))

        def visit(node: ast.AST, where: str, here=here, add=add) -> None:
            for child in ast.iter_child_nodes(node):
                if _is_type_checking_block(child):
                    continue
                if isinstance(child, ast.Import):
                    for alias in child.names:
                        add(alias.name, child.lineno, where)
                elif isinstance(child, ast.ImportFrom):
                    if child.level:
                        base = here[:len(here) - (child.level - 1)]
                        prefix = ".".join(base + ([child.module] if child.module else []))
                    else:
                        prefix = child.module or ""
                    for alias in child.names:
                        full = f"{prefix}.{alias.name}"
                        add(full if full in modules else prefix, child.lineno, where)
                inner = "function" if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) else where
                visit(child, inner)

        visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), "module")
    return graph


def cycles(graph: dict[str, set[str] | dict]) -> set[frozenset[str]]:
    """The strongly connected components of more than one node (Tarjan, iterative)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], set()
    counter = 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(graph.get(start, ())))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            for nxt in successors:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(graph.get(nxt, ()))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = set()
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.add(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.add(frozenset(component))
    return found


def subpackage_graph(graph) -> dict[str, set[str]]:
    """The graph between ``vrs_symbolic.X`` (a subpackage, or a top-level module)."""
    top = lambda name: ".".join(name.split(".")[:2])
    out: dict[str, set[str]] = {}
    for importer, targets in graph.items():
        for target in targets:
            if top(importer) != top(target):
                out.setdefault(top(importer), set()).add(top(target))
    return out


def _describe(graph, component) -> str:
    lines = []
    for a in sorted(component):
        for b, where in sorted(graph.get(a, {}).items()):
            if b in component:
                lines.append(f"  {a} -> {b} (line, level: {where})")
    return "\n".join(lines)


@pytest.fixture(scope="module")
def graph():
    return import_graph(ROOT, PACKAGE)


def test_symbolic_layer_imports_only_the_allowed_modules(graph):
    direct = {target: (importer, where) for importer, targets in graph.items()
              if importer.startswith(f"{PACKAGE}.symbolic")
              for target, where in targets.items() if not target.startswith(f"{PACKAGE}.symbolic")}
    extra = set(direct) - SYMBOLIC_MAY_IMPORT
    assert not extra, f"symbolic/ imports {sorted(extra)}: {[direct[e] for e in sorted(extra)]}"
    # what the allowed modules reach must stay below the numeric layer too
    reached, todo = set(), list(direct)
    while todo:
        name = todo.pop()
        if name in reached or name.startswith(f"{PACKAGE}.symbolic"):
            continue
        reached.add(name)
        todo.extend(graph.get(name, {}))
    assert reached <= SYMBOLIC_MAY_REACH, f"symbolic/ reaches {sorted(reached - SYMBOLIC_MAY_REACH)}"


def test_no_module_import_cycle_but_the_known_ones(graph):
    found = cycles(graph)
    new = found - KNOWN_MODULE_CYCLES
    assert not new, "new import cycle(s):\n" + "\n\n".join(_describe(graph, c) for c in new)
    gone = KNOWN_MODULE_CYCLES - found
    assert not gone, f"cycle(s) gone, remove them from KNOWN_MODULE_CYCLES: {[sorted(c) for c in gone]}"


def test_no_subpackage_import_cycle_but_the_known_ones(graph):
    found = cycles(subpackage_graph(graph))
    new = found - KNOWN_PACKAGE_CYCLES
    assert not new, f"new subpackage cycle(s): {[sorted(c) for c in new]}"
    gone = KNOWN_PACKAGE_CYCLES - found
    assert not gone, f"cycle(s) gone, remove them from KNOWN_PACKAGE_CYCLES: {[sorted(c) for c in gone]}"


def test_the_walker_sees_function_level_and_relative_imports(tmp_path):
    # a small package with a cycle closed by a function-level relative import, and a
    # TYPE_CHECKING import that must not count
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg.sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from ..a import x\n    return x\n")
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import a\n")
    g = import_graph(tmp_path, "pkg")
    assert g["pkg.a"] == {"pkg.sub.b": [(1, "module")]}
    assert g["pkg.sub.b"] == {"pkg.a": [(2, "function")]}
    assert g["pkg.c"] == {}
    assert cycles(g) == {frozenset({"pkg.a", "pkg.sub.b"})}
    assert cycles(subpackage_graph(g)) == {frozenset({"pkg.a", "pkg.sub"})}


def test_the_parameter_dataclasses_do_no_file_io(graph):
    # the layer below symbolic/: the frozen blocks and the gain set import no file reading or writing
    for name in ("vrs_symbolic.param_blocks", "vrs_symbolic.gain_set"):
        assert set(graph[name]) <= {"vrs_symbolic.errors", "vrs_symbolic.param_blocks"}, (name, graph[name])
        tree = ast.parse((ROOT / (name.replace(".", "/") + ".py")).read_text(encoding="utf-8"))
        imported = {alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import)
                    for alias in node.names}
        imported |= {(node.module or "").split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
        assert not imported & {"os", "tomllib", "tomli", "tempfile", "pathlib", "shutil", "io"}, (name, imported)
