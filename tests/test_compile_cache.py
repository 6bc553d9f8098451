"""The compile cache's key (issue 23 item 3): it names the compiler and its flags."""

from __future__ import annotations

import casadi as ca
import pytest

from vrs_symbolic.sim import compiled


def _f() -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function("vrs_test_cache_key", [x], [ca.sin(x) * x])


def test_the_key_names_the_optimisation_level(monkeypatch):
    f = _f()
    monkeypatch.delenv("VRS_CC_OPT", raising=False)
    default = compiled.function_digest(f)
    assert compiled.compiler_flags()[0] == compiled.DEFAULT_OPT
    monkeypatch.setenv("VRS_CC_OPT", "-O2" if compiled.DEFAULT_OPT != "-O2" else "-O1")
    assert compiled.function_digest(f) != default
    monkeypatch.setenv("VRS_CC_OPT", compiled.DEFAULT_OPT)
    assert compiled.function_digest(f) == default


def test_the_key_names_the_compiler(monkeypatch):
    f = _f()
    a = compiled.function_digest(f, "cc")
    monkeypatch.setattr(compiled, "compiler_identity", lambda cc: "/opt/other-cc 99.1")
    assert compiled.function_digest(f, "cc") != a


def test_a_bad_optimisation_level_is_refused_naming_the_variable(monkeypatch):
    monkeypatch.setenv("VRS_CC_OPT", "-Ofast")
    with pytest.raises(ValueError, match="VRS_CC_OPT.*-Ofast"):
        compiled.compiler_flags()


def test_a_build_at_the_chosen_level_loads_and_agrees_with_the_vm(monkeypatch, tmp_path):
    if compiled.c_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    f = _f()
    g = compiled.compile_function(f)
    assert float(g(0.7)) == float(f(0.7))
    assert (tmp_path / f"{f.name()}_{compiled.function_digest(f)}.so").is_file()


def test_a_cached_recipe_loads_without_building_the_graph(monkeypatch, tmp_path):
    if compiled.c_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    built = []

    def build():
        built.append(1)
        return _f()

    def must_not_build():
        raise AssertionError("the graph was built for a cached recipe")

    first = compiled.prepare_recipe("vrs_test_recipe(1)", build)
    again = compiled.prepare_recipe("vrs_test_recipe(1)", must_not_build)
    assert built == [1] and float(again(0.7)) == float(first(0.7)) == float(_f()(0.7))
    compiled.prepare_recipe("vrs_test_recipe(2)", build)  # another recipe: built
    monkeypatch.setenv("VRS_CC_OPT", "-O2" if compiled.DEFAULT_OPT != "-O2" else "-O1")
    compiled.prepare_recipe("vrs_test_recipe(1)", build)  # other flags: built
    assert built == [1, 1, 1]


def test_a_recipe_index_that_does_not_resolve_is_ignored(monkeypatch, tmp_path):
    if compiled.c_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    compiled.prepare_recipe("vrs_test_recipe(3)", _f)
    index = next(tmp_path.glob("recipe_*.txt"))
    for text in ("vrs_test_cache_key gone.so\n", "garbage\n"):
        index.write_text(text)
        built = []
        g = compiled.prepare_recipe("vrs_test_recipe(3)", lambda built=built: built.append(1) or _f())
        assert built == [1] and float(g(0.7)) == float(_f()(0.7))


def test_the_vm_backend_always_builds(monkeypatch, tmp_path):
    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    f = _f()
    assert compiled.prepare_recipe("vrs_test_recipe(4)", lambda: f, backend="vm") is f
    with pytest.raises(ValueError, match="backend"):
        compiled.prepare_recipe("vrs_test_recipe(4)", lambda: f, backend="gpu")
    with pytest.raises(TypeError, match="recipe"):
        compiled.prepare_recipe("", lambda: f)


def test_prepare_recipes_builds_only_the_missing_graphs(monkeypatch, tmp_path):
    if compiled.c_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    compiled.prepare_recipe("vrs_test_recipe(5)", _f)
    built = []

    def other():
        built.append(1)
        x = ca.SX.sym("x")
        return ca.Function("vrs_test_cache_other", [x], [ca.cos(x)])

    def must_not_build():
        raise AssertionError("the graph was built for a cached recipe")

    a, b = compiled.prepare_recipes([("vrs_test_recipe(5)", must_not_build), ("vrs_test_recipe(6)", other)])
    assert built == [1] and float(a(0.5)) == float(_f()(0.5)) and float(b(0.5)) == float(other()(0.5))


def test_build_missing_recipes_builds_the_missing_ones_and_leaves_the_cached_alone(monkeypatch, tmp_path):
    if compiled.c_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    compiled.prepare_recipe("vrs_test_recipe(7)", _f)
    loads = []
    real_external = ca.external
    monkeypatch.setattr(compiled.ca, "external", lambda *a: loads.append(a) or real_external(*a))

    def must_not_build():
        raise AssertionError("the graph was built for a cached recipe")

    assert compiled.build_missing_recipes([("vrs_test_recipe(7)", must_not_build)]) == 0
    assert loads == []  # a cached recipe is neither built nor loaded
    x = ca.SX.sym("x")
    assert compiled.build_missing_recipes([("vrs_test_recipe(7)", must_not_build),
                                           ("vrs_test_recipe(8)", lambda: ca.Function("vrs_test_cache_8", [x], [x * x]))]) == 1
    g = compiled.prepare_recipe("vrs_test_recipe(8)", must_not_build)  # now cached
    assert float(g(3.0)) == 9.0


def test_a_serialized_recipe_is_built_once_then_loaded_and_a_bad_file_is_rebuilt(tmp_path, monkeypatch):
    import numpy as np

    from vrs_symbolic.sim.compiled import serialized_recipe

    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path))
    builds = []

    def build():
        builds.append(1)
        x = ca.SX.sym("x", 2)
        return ca.Function("square_sum", [x], [ca.sumsqr(x) + ca.sin(x[0])])

    first = serialized_recipe("square_sum()", build)
    again = serialized_recipe("square_sum()", build)
    assert len(builds) == 1 and again.name() == "square_sum"
    assert float(again([0.5, 2.0])) == float(first([0.5, 2.0])) == 0.25 + 4.0 + float(np.sin(0.5))
    (saved,) = tmp_path.glob("graph_*.casadi")
    saved.write_text("not a casadi file")
    assert float(serialized_recipe("square_sum()", build)([1.0, 0.0])) == 1.0 + float(np.sin(1.0))
    assert len(builds) == 2  # the bad file built again (and replaced)
    with pytest.raises(TypeError, match="recipe"):
        serialized_recipe("", build)
