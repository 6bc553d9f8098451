"""The result cache of `vrs reproduce`: an entry is read only under the same code and inputs.

Each input the key covers is changed in turn and the computation must run again; the cache's
own code (its files, its folder) is exercised on small computations, and ``run_scenarios`` on
one short scenario (the whole reproduction's warm rerun is in tests/test_reproduce.py).
"""

import json
import sys

import pytest

from vrs_symbolic.report import result_cache
from vrs_symbolic.report.result_cache import (KEEP_CONTEXTS, PRESENTATION_VARIABLES, ResultCache, canonical,
                                              context_digest)


class Counted:
    """A computation that counts its runs."""

    def __init__(self):
        self.runs = 0

    def __call__(self, x, scale=1):
        self.runs += 1
        return {"value": x * scale}


@pytest.fixture
def roots(tmp_path):
    """Two input folders of a few files, standing in for the package and gains/."""
    code, gains = tmp_path / "package", tmp_path / "gains"
    (code / "sub").mkdir(parents=True)
    gains.mkdir()
    (code / "law.py").write_text("K = 1\n")
    (code / "sub" / "scenario.toml").write_text("duration = 10\n")
    (gains / "paper.toml").write_text("k_x = 1.0\n")
    return [code, gains]


def digest(roots, environ=None):
    return context_digest(roots, {} if environ is None else environ)


def test_the_context_is_the_same_for_the_same_files_and_environment(roots):
    assert digest(roots) == digest(roots)
    assert len(digest(roots)) == 20


@pytest.mark.parametrize("change", ["edit code", "edit data", "add a file", "rename a file", "remove a file",
                                    "touch a pycache only"])
def test_any_change_to_a_file_of_the_inputs_changes_the_context(roots, change):
    code, gains = roots
    before = digest(roots)
    if change == "edit code":
        (code / "law.py").write_text("K = 2\n")
    elif change == "edit data":
        (gains / "paper.toml").write_text("k_x = 1.5\n")
    elif change == "add a file":
        (gains / "tuned.toml").write_text("k_x = 3.0\n")
    elif change == "rename a file":
        (code / "law.py").rename(code / "law2.py")
    elif change == "remove a file":
        (code / "sub" / "scenario.toml").unlink()
    else:
        (code / "__pycache__").mkdir()
        (code / "__pycache__" / "law.cpython-311.pyc").write_bytes(b"\x00")
        assert digest(roots) == before  # compiled bytecode is not an input: the sources are
        return
    assert digest(roots) != before


def test_the_vrs_environment_is_part_of_the_context_but_not_its_presentation_variables(roots):
    base = digest(roots, {"HOME": "/a"})
    assert digest(roots, {"HOME": "/b"}) == base  # not a VRS_ variable
    assert digest(roots, {"HOME": "/a", "VRS_SUBSTEPS": "50"}) != base
    assert digest(roots, {"HOME": "/a", "VRS_CC_OPT": "-O2"}) != base
    assert digest(roots, {"HOME": "/a", "MPLBACKEND": "svg"}) != base
    for name in PRESENTATION_VARIABLES:
        assert digest(roots, {"HOME": "/a", name: "x"}) == base, name


@pytest.mark.parametrize("what", ["library", "python", "compiler", "matplotlibrc", "platform"])
def test_libraries_python_compiler_and_matplotlib_configuration_are_part_of_the_context(roots, monkeypatch, what):
    before = digest(roots)
    if what == "library":
        monkeypatch.setattr(result_cache, "_version", lambda name: "9.9" if name == "casadi" else "1.0")
    elif what == "python":
        monkeypatch.setattr(sys, "version", sys.version + " (another build)")
    elif what == "compiler":
        monkeypatch.setattr(result_cache, "_compiler", lambda: "/usr/bin/clang 99 -O1 -fPIC -shared")
    elif what == "matplotlibrc":
        monkeypatch.setattr(result_cache, "_matplotlib_rc", lambda: "matplotlibrc\nlines.linewidth: 3")
    else:
        monkeypatch.setattr(result_cache.platform, "platform", lambda: "another-os")
    assert digest(roots) != before


def test_the_default_context_covers_the_package_and_the_shipped_gains():
    roots = result_cache.input_roots()
    from vrs_symbolic.catalog import shipped_folder

    for kind in ("gains", "scenario", "formation"):
        folder = shipped_folder(kind).resolve()
        assert any(folder == r or r in folder.parents for r in roots), kind
    assert (roots[0] / "report" / "result_cache.py").is_file()  # the package itself, this file among its code


def test_a_computation_runs_once_then_is_read_and_any_argument_or_context_change_runs_it_again(tmp_path):
    fn = Counted()
    cache = ResultCache(tmp_path, context="ctx1")
    assert cache.call("double", fn, 2, scale=2) == {"value": 4}
    assert cache.call("double", fn, 2, scale=2) == {"value": 4}
    assert fn.runs == 1 and cache.hits == ["double"] and cache.misses == ["double"]
    cache.call("double", fn, 3, scale=2)  # another argument
    cache.call("double", fn, 2, scale=3)  # another keyword
    cache.call("triple", fn, 2, scale=2)  # another computation's name
    assert fn.runs == 4
    other = ResultCache(tmp_path, context="ctx2")  # another code or input
    assert other.call("double", fn, 2, scale=2) == {"value": 4} and fn.runs == 5


def test_key_args_replace_the_arguments_in_the_key(tmp_path):
    fn = Counted()
    cache = ResultCache(tmp_path, context="ctx")
    cache.call("section", fn, 5, key_args=["fig6"])
    assert cache.call("section", fn, 7, key_args=["fig6"]) == {"value": 5}  # the key, not the argument, decides
    cache.call("section", fn, 5, key_args=["fig6", "fig9"])
    assert fn.runs == 2


def test_summary_says_what_ran_and_what_was_read(tmp_path):
    fn = Counted()
    first = ResultCache(tmp_path, context="ctx")
    first.call("a", fn, 1)
    first.call("b", fn, 2)
    assert first.summary() == "all 2 computations ran now"
    second = ResultCache(tmp_path, context="ctx")
    second.call("a", fn, 1)
    second.call("c", fn, 3)
    assert second.summary().startswith("1 of 2 computations ran now; 1 were read from the result cache")
    assert "context ctx" in second.summary()


def test_off_it_runs_everything_and_writes_nothing(tmp_path):
    fn = Counted()
    cache = ResultCache(tmp_path / "results", enabled=False)
    cache.call("a", fn, 1)
    cache.call("a", fn, 1)
    assert fn.runs == 2 and not (tmp_path / "results").exists()
    assert not cache.has("a", [[1], {}])
    assert cache.summary() == "all 2 computations ran now"


def test_an_entry_that_does_not_load_is_computed_again_with_a_warning(tmp_path):
    fn = Counted()
    cache = ResultCache(tmp_path, context="ctx")
    cache.call("a", fn, 1)
    (entry,) = (tmp_path / "ctx").glob("a-*.pkl")
    entry.write_bytes(entry.read_bytes()[:5])  # truncated, as by a killed run
    with pytest.warns(RuntimeWarning, match="does not load"):
        assert cache.call("a", fn, 1) == {"value": 1}
    assert fn.runs == 2
    assert cache.call("a", fn, 1) == {"value": 1} and fn.runs == 2  # stored whole again
    assert not list((tmp_path / "ctx").glob("*.part"))


def test_a_failed_computation_stores_nothing(tmp_path):
    def fails():
        raise ArithmeticError("no")

    cache = ResultCache(tmp_path, context="ctx")
    with pytest.raises(ArithmeticError):
        cache.call("a", fails)
    assert not list((tmp_path / "ctx").iterdir())


def test_submit_runs_on_the_executor_only_what_it_does_not_find(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    class Recording(ThreadPoolExecutor):
        submitted = 0

        def submit(self, fn, *args, **kwargs):
            Recording.submitted += 1
            return super().submit(fn, *args, **kwargs)

    fn = Counted()
    with Recording(1) as pool:
        assert ResultCache(tmp_path, context="ctx").submit(pool, "a", fn, 4).result() == {"value": 4}
        again = ResultCache(tmp_path, context="ctx").submit(pool, "a", fn, 4)
        assert again.done() and again.result() == {"value": 4}
    assert Recording.submitted == 1 and fn.runs == 1


def test_only_the_contexts_used_last_keep_their_entries(tmp_path):
    import os
    import time

    for i in range(KEEP_CONTEXTS + 2):
        ResultCache(tmp_path, context=f"ctx{i}").call("a", Counted(), i)
        os.utime(tmp_path / f"ctx{i}", (time.time() - 100 + i,) * 2)  # used in this order, before now
    ResultCache(tmp_path, context="latest")
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert "latest" in kept and len(kept) == KEEP_CONTEXTS
    assert f"ctx{KEEP_CONTEXTS + 1}" in kept  # the one used last before this one


@pytest.mark.parametrize("bad", [object(), {1: "a"}, [1, {2, 3}], b"bytes"])
def test_a_key_holds_only_plain_data(bad):
    with pytest.raises(TypeError, match="key_args"):
        canonical(bad)


def test_canonical_floats_are_exact_and_dicts_sorted():
    assert canonical({"b": 0.1, "a": (1, float("inf"))}) == {"a": [1, "inf"], "b": "0.1"}
    assert json.dumps(canonical({"b": 1, "a": 2})) == '{"a": 2, "b": 1}'


@pytest.mark.parametrize("kwargs, error, match", [
    ({"enabled": "yes"}, TypeError, "enabled"),
    ({"context": ""}, ValueError, "context"),
    ({"context": "a/b"}, ValueError, "context"),
])
def test_bad_arguments_are_named(tmp_path, kwargs, error, match):
    with pytest.raises(error, match=match):
        ResultCache(tmp_path, **kwargs)


def test_a_computation_name_must_be_an_identifier(tmp_path):
    with pytest.raises(ValueError, match="name"):
        ResultCache(tmp_path, context="ctx").call("../escape", Counted(), 1)


def test_run_scenarios_reads_the_run_and_its_figures_then_reruns_them_under_another_context(tmp_path, monkeypatch):
    from vrs_symbolic.report import run as report_run

    simulated = []
    real = report_run.simulate
    monkeypatch.setattr(report_run, "simulate", lambda name: simulated.append(name) or real(name))
    first, second, other = tmp_path / "first", tmp_path / "second", tmp_path / "other"
    report_run.run_scenarios(["fig6"], first, log=lambda line: None, cache=ResultCache(tmp_path / "c", context="a"))
    report_run.run_scenarios(["fig6"], second, log=lambda line: None, cache=ResultCache(tmp_path / "c", context="a"))
    assert simulated == ["fig6"]
    for folder in ("metrics", "figures"):
        names = sorted(p.name for p in (first / folder).iterdir())
        assert names and names == sorted(p.name for p in (second / folder).iterdir())
        for name in names:
            assert (first / folder / name).read_bytes() == (second / folder / name).read_bytes(), name
    report_run.run_scenarios(["fig6"], other, log=lambda line: None, plots=False,
                             cache=ResultCache(tmp_path / "c", context="b"))
    assert simulated == ["fig6", "fig6"]


def test_the_folder_is_vrs_result_cache_dir_or_results_in_the_compile_cache(tmp_path, monkeypatch):
    from vrs_symbolic.report.result_cache import default_folder

    monkeypatch.setenv("VRS_CACHE_DIR", str(tmp_path / "compiled"))
    monkeypatch.delenv("VRS_RESULT_CACHE_DIR", raising=False)
    assert default_folder() == tmp_path / "compiled" / "results"
    monkeypatch.setenv("VRS_RESULT_CACHE_DIR", str(tmp_path / "mine"))
    cache = ResultCache(context="ctx")
    cache.call("a", Counted(), 1)
    assert list((tmp_path / "mine" / "ctx").glob("a-*.pkl"))
    (tmp_path / "afile").write_text("")
    monkeypatch.setenv("VRS_RESULT_CACHE_DIR", str(tmp_path / "afile"))
    with pytest.raises(ValueError, match="VRS_RESULT_CACHE_DIR"):
        ResultCache(context="ctx")
