"""The public API (``vrs_symbolic.__all__``), its numpydoc docstrings, and the Sphinx site."""

import doctest
import re
import importlib.util
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import vrs_symbolic
from vrs_symbolic.cli import main

ROOT = Path(__file__).resolve().parent.parent


def _api_objects():
    for name in vrs_symbolic.__all__:
        if name == "__version__":
            continue
        obj = getattr(vrs_symbolic, name)
        if inspect.ismodule(obj):  # verify, tune: the subpackage and its function of that name
            obj = getattr(obj, name)
        yield name, obj


def test_every_public_name_imports_from_the_package():
    for name in vrs_symbolic.__all__:
        assert getattr(vrs_symbolic, name) is not None, name
    assert inspect.ismodule(vrs_symbolic.verify) and callable(vrs_symbolic.verify.verify)
    assert inspect.ismodule(vrs_symbolic.tune) and callable(vrs_symbolic.tune.tune)
    with pytest.raises(AttributeError):
        vrs_symbolic.no_such_name  # noqa: B018


def test_import_is_light():
    # the public names load on first use: importing the package loads neither casadi nor matplotlib
    code = "import sys, vrs_symbolic; print(sorted(m for m in ('casadi', 'matplotlib') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.skipif(importlib.util.find_spec("numpydoc") is None, reason="numpydoc not installed (pip install -e '.[docs]')")
def test_public_api_has_numpydoc_docstrings():
    from numpydoc.docscrape import ClassDoc, FunctionDoc

    problems = []
    for name, obj in _api_objects():
        if not (obj.__doc__ or "").strip():
            problems.append(f"{name}: no docstring")
            continue
        if inspect.isclass(obj):
            doc = ClassDoc(obj, config={"show_class_members": False})
            if issubclass(obj, Exception):
                continue
            if not (doc["Parameters"] or doc["Attributes"]):
                problems.append(f"{name}: no Parameters or Attributes section")
            continue
        doc = FunctionDoc(obj)
        documented = {n.strip() for p in doc["Parameters"] for n in p.name.split(",")}
        documented = {n.lstrip("*") for n in documented}
        params = [p for p in inspect.signature(obj).parameters.values() if p.name not in ("self", "cls")]
        missing = [p.name for p in params if p.name not in documented]
        if missing:
            problems.append(f"{name}: parameters not documented: {missing}")
        returns_none = inspect.signature(obj).return_annotation in (None, "None")
        if not returns_none and not doc["Returns"]:
            problems.append(f"{name}: no Returns section")
    assert problems == []


def test_docstring_examples_run():
    from vrs_symbolic.progress import ProgressBar

    finder, runner = doctest.DocTestFinder(), doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for obj in (vrs_symbolic.simulate, vrs_symbolic.Formation, ProgressBar):
        for test in finder.find(obj, obj.__name__, globs={}):
            runner.run(test)
    assert runner.failures == 0 and runner.tries >= 3


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"vrs-symbolic {vrs_symbolic.__version__}"


def test_version_matches_the_package_metadata():
    text = (ROOT / "pyproject.toml").read_text()
    assert f'version = "{vrs_symbolic.__version__}"' in text


def test_docs_extra_and_ci_agree():
    # CI runs the README's test command verbatim; it installs the docs extra so the site is built
    readme, ci = (ROOT / "README.md").read_text(), (ROOT / ".ci" / "run").read_text()
    command = "pip install -e '.[test,docs]' && python -m pytest -q"
    assert command in readme and command in ci
    assert "docs = [" in (ROOT / "pyproject.toml").read_text()


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None or importlib.util.find_spec("numpydoc") is None,
                    reason="sphinx / numpydoc not installed (pip install -e '.[docs]')")
def test_sphinx_builds_with_warnings_as_errors(tmp_path):
    # -n: nitpicky, every cross-reference resolves; -W: any warning fails
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-n", "--keep-going", "-q", "-b", "html",
                           str(ROOT / "docs"), str(tmp_path / "html")], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    html = tmp_path / "html"
    import vrs_symbolic

    pages = {p.name for p in (html / "api").glob("*.html")}
    for name, _ in _api_objects():
        obj = getattr(vrs_symbolic, name)
        if inspect.ismodule(obj):  # verify, tune: the subpackage's function of the same name
            obj = getattr(obj, name)
        # one page per public object, under its defining module or the module users import it from
        # (GainSet lives in gain_set and is documented as vrs_symbolic.params.GainSet)
        found = [p for p in pages if p.endswith(f".{name}.html")
                 and getattr(importlib.import_module(p[: -len(f".{name}.html")]), name, None) is obj]
        assert len(found) == 1, (name, found)
        assert f'id="{found[0][: -len(".html")]}"' in (html / "api" / found[0]).read_text(), name
    assert (html / "tutorials" / "path.html").is_file()
    import html as html_text

    cli = html_text.unescape(re.sub(r"<[^>]+>", "", (html / "cli.html").read_text()))
    from vrs_symbolic.cli import COMMANDS

    for command in COMMANDS:  # the CLI reference has every command, its options as the parser has them
        assert f"vrs {command}" in cli, command
    assert "--trials" in cli and "--vary" in cli and "--rate" in cli  # options, with their two hyphens
    for page in ("formats", "changelog", "internals", "firmware", "readings"):
        assert (html / f"{page}.html").is_file(), page


_FIGURE = re.compile(r"^\.\. (?:figure|image):: (\S+)\s*$", re.MULTILINE)


def _tutorials() -> list[Path]:
    return sorted(p for p in (ROOT / "docs" / "tutorials").glob("*.rst") if p.name != "index.rst")


def test_every_tutorial_renders_its_equations_and_shows_a_figure_that_exists():
    """Issue 26: each tutorial has at least one ``.. math::`` block and one figure (or image)
    whose file exists, drawn by docs/_static/make_tutorial_figures.py and kept below 150 KB."""
    spec = importlib.util.spec_from_file_location("make_tutorial_figures",
                                                  ROOT / "docs" / "_static" / "make_tutorial_figures.py")
    figures = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(figures)
    tutorials = _tutorials()
    assert {p.stem for p in tutorials} == set(figures.COMMANDS) and len(tutorials) >= 7
    for page in tutorials:
        text = page.read_text(encoding="utf-8")
        assert re.search(r"^\.\. math::", text, re.MULTILINE), f"{page.name}: no .. math:: block"
        targets = _FIGURE.findall(text)
        assert targets, f"{page.name}: no figure or image"
        for target in targets:
            path = (page.parent / target).resolve()
            assert path.is_file(), f"{page.name}: {target} does not exist"
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size < 150_000, target
        own = page.parent.parent / "_static" / "tutorials" / f"{page.stem}.png"
        assert f"../_static/tutorials/{page.stem}.png" in targets and own.is_file(), page.name


def test_tutorial_equations_carry_the_paper_numbers_of_the_symbolic_layer():
    """Every ``\\tag{N}`` of a tutorial is an equation the symbolic layer implements with that
    number in its comments (``# eq (N)``), so the pages quote the equations the code runs."""
    code = "\n".join(p.read_text() for p in (ROOT / "vrs_symbolic" / "symbolic").glob("*.py"))
    numbered = {int(n) for n in re.findall(r"eqs? \((\d+)\)", code)}
    numbered |= {int(n) for a, b in re.findall(r"eqs \((\d+)\)-\((\d+)\)", code) for n in range(int(a), int(b) + 1)}
    tags = set()
    for page in _tutorials():
        for tag in re.findall(r"\\tag\{([^}]+)\}", page.read_text(encoding="utf-8")):
            tags |= {int(n) for n in tag.split("-")}
    assert tags and tags <= numbered, sorted(tags - numbered)
    assert {1, 2, 3, 4, 5, 6, 16, 17, 18, 19, 20, 21, 22, 25, 26, 27} <= tags
