"""Import contracts of the package, from its source (``ast``): module-level AND function-level imports.

- the symbolic layer imports nothing of the package above it except :data:`SYMBOLIC_MAY_IMPORT`
  (the parameter dataclasses of ``param_blocks``, a module without file I/O, and the number
  parser ``_expr``; the set may only shrink);
- no import cycle between modules, or between the subpackages, except the known ones below,
  which may only shrink (a cycle that is gone must be removed from the list, so the list stays
  exact). A function-level import that closes a cycle counts: it only hides it;
- the subpackages (and top-level modules) sit in the layers of :data:`LAYERS`, and none imports
  from a layer above its own (module-level or function-level).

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
#: Subpackage cycles still in the tree (top-level modules count as their own package): none. (The
#: slot schedule of issue 21 closed the last: the simulator runs the planner, which bounded the
#: module speeds through the verifier, which simulates. The planner now takes the closed-form bound
#: from ``sampled_bound``, below both; the scenario-level planning that resolves a scenario as the
#: simulator does is ``sim.scenario_plan``; ``vrs verify --schedule`` is ``verify.slot_schedule``;
#: the --vary syntax the verifier reads is ``variation_spec``; ``choose_plant_rate``, which runs and
#: measures simulations, is ``campaign.plant_rate``.)
KNOWN_PACKAGE_CYCLES: frozenset = frozenset()

#: The layers of the package, lowest first: a subpackage or top-level module may import its own
#: layer and the ones below, never one above. Every one of them is in exactly one layer (a new one
#: must be placed here). The three layers of the design (symbolic, numeric, export) in finer steps.
_LAYERS = (
    # the package itself holds ``__version__`` and a table of its public names, loaded on first use
    # (by name, at run time): statically it imports nothing
    ("base", ("", "errors", "files", "interrupts", "progress", "formations")),
    # frozen parameter blocks, the number parser, the --vary syntax, the closed-form sampled bound
    ("blocks", ("_expr", "catalog", "param_blocks", "gain_set", "variation_spec", "sampled_bound")),
    ("symbolic", ("symbolic",)),
    # TOML parameters, paths, formations, scenarios, the derivations writer
    ("inputs", ("params", "limits", "plots", "paths", "formation", "scenarios", "derive")),
    ("slot schedule", ("schedule",)),  # schedules and their planner: no simulation
    ("simulator", ("sim",)),
    ("on runs", ("metrics", "verify")),  # what a run measured; stability checks (which may simulate)
    ("runs", ("campaign", "runner", "control_bridge", "codegen")),
    ("tools", ("tune", "animate")),
    ("report", ("report",)),
    ("cli", ("cli", "cli_reference")),
)
LAYERS = tuple((name, frozenset(f"{PACKAGE}.{m}" if m else PACKAGE for m in members)) for name, members in _LAYERS)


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


def _top(name: str) -> str:
    return ".".join(name.split(".")[:2])


def test_every_subpackage_has_one_layer(graph):
    placed = [m for _, members in LAYERS for m in members]
    assert len(placed) == len(set(placed)), f"in two layers: {sorted({m for m in placed if placed.count(m) > 1})}"
    tops = {_top(name) for name in graph}
    assert not tops - set(placed), f"place these in LAYERS: {sorted(tops - set(placed))}"
    assert not set(placed) - tops, f"gone, remove them from LAYERS: {sorted(set(placed) - tops)}"


def upward_imports(graph, layers) -> list[str]:
    """The imports of ``graph`` from a layer above the importer's (``layers`` as :data:`LAYERS`)."""
    layer = {m: i for i, (_, members) in enumerate(layers) for m in members}
    return [f"{importer} -> {target} (line, level: {where}): layer {layers[layer[_top(importer)]][0]!r} imports "
            f"layer {layers[layer[_top(target)]][0]!r}"
            for importer, targets in sorted(graph.items()) for target, where in sorted(targets.items())
            if _top(target) in layer and _top(importer) in layer and layer[_top(target)] > layer[_top(importer)]]


def test_no_import_from_a_higher_layer(graph):
    upward = upward_imports(graph, LAYERS)
    assert not upward, "imports from a higher layer:\n" + "\n".join(upward)


def test_the_layer_check_sees_an_upward_import():
    # a function-level import of a higher layer is refused, one of a lower layer or of its own is not
    layers = (("low", frozenset({"pkg.a", "pkg.c"})), ("high", frozenset({"pkg.b"})))
    g = {"pkg.a": {"pkg.b.x": [(3, "function")], "pkg.c": [(1, "module")]}, "pkg.b.x": {"pkg.a": [(1, "module")]},
         "pkg.c": {}}
    assert upward_imports(g, layers) == ["pkg.a -> pkg.b.x (line, level: [(3, 'function')]): layer 'low' imports "
                                         "layer 'high'"]
    del g["pkg.a"]["pkg.b.x"]
    assert upward_imports(g, layers) == []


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
