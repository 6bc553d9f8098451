"""What ``vrs reproduce`` computed, kept between runs and keyed by the code and every input (issue 23).

A reproduction is a function of:

- every file of the package: its code and its shipped data (gains, scenarios, formations, paths);
- the versions of Python and of the libraries that compute or draw (casadi, numpy, scipy,
  matplotlib, control), and the platform;
- the C compiler and its flags (the generated-C section builds and runs C);
- matplotlib's configuration (its ``matplotlibrc`` and ``MPLBACKEND``: they change the figures);
- the ``VRS_*`` environment variables, except those that only change what a terminal shows;
- the arguments of the computation.

:func:`context_digest` hashes all but the arguments; each entry's key adds the computation's name
and its arguments (:func:`canonical`). An entry is read only under its own key, so changing any
of these recomputes it, and nothing in the report is read from an entry another code or input
made. A reproduction that names a scenario by a path of its own (not a shipped one) reads and
writes no entry: its files are outside what the key covers.

Entries are pickles under ``<folder>/<context>/``, the folder ``$VRS_RESULT_CACHE_DIR`` or
``results`` in the compile cache's folder (``$VRS_CACHE_DIR``), each written atomically; the
folders of the ``KEEP_CONTEXTS`` contexts used last are kept, older ones removed. An entry that does not load (truncated by a killed run) is
recomputed with a warning.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import platform
import shutil
import sys
import time
import warnings
from concurrent.futures import Future
from importlib import metadata
from pathlib import Path as FsPath

from vrs_symbolic.campaign.executors import InlineExecutor

__all__ = ["KEEP_CONTEXTS", "PRESENTATION_VARIABLES", "ResultCache", "canonical", "context_digest", "default_folder",
           "input_roots"]

#: How many contexts (code + inputs) keep their entries: the current one and the one before it.
KEEP_CONTEXTS = 2

#: ``VRS_*`` variables that change what a terminal shows or where files go, never a number.
PRESENTATION_VARIABLES = frozenset({"VRS_CACHE_DIR", "VRS_RESULT_CACHE_DIR", "VRS_COLUMNS", "VRS_NO_PROGRESS_BAR",
                                    "VRS_TRACEBACK"})

#: The libraries whose versions are part of the key (those that compute or draw a result).
LIBRARIES = ("casadi", "numpy", "scipy", "matplotlib", "control")


def input_roots() -> list[FsPath]:
    """The folders whose every file is part of the key: the package and the shipped data folders
    (``gains/`` is a folder of the checkout mapped into the package: it may lie outside it)."""
    from vrs_symbolic.catalog import shipped_folder

    package = FsPath(__file__).resolve().parent.parent
    roots = [package]
    for kind in ("gains", "scenario", "formation"):
        folder = shipped_folder(kind).resolve()
        if not any(folder == root or root in folder.parents for root in roots):
            roots.append(folder)
    return roots


def _files(root: FsPath):
    for path in sorted(root.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
            yield path


def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def _matplotlib_rc() -> str:
    """The matplotlibrc in force (its path and contents): it changes the figures."""
    try:
        import matplotlib
    except ImportError:
        return "no matplotlib"
    name = matplotlib.matplotlib_fname()
    try:
        return name + "\n" + FsPath(name).read_text(errors="replace")
    except OSError:
        return name


def _compiler() -> str:
    from vrs_symbolic.sim.compiled import c_compiler, compiler_flags, compiler_identity

    cc = c_compiler()
    return (compiler_identity(cc) if cc else "no compiler") + " " + " ".join(compiler_flags())


def context_digest(roots=None, environ=None) -> str:
    """The hash of everything a reproduction depends on besides its arguments (see the module).

    Parameters
    ----------
    roots : sequence of path, optional
        The folders hashed file by file (names and bytes); default ``input_roots()`` (the
        package and the shipped data folders).
    environ : mapping, optional
        The environment (default ``os.environ``): its ``VRS_*`` variables outside
        ``PRESENTATION_VARIABLES``, and ``MPLBACKEND``.
    """
    environ = os.environ if environ is None else environ
    h = hashlib.sha256()
    for root in (input_roots() if roots is None else [FsPath(r) for r in roots]):
        h.update(b"root\0" + str(root.name).encode() + b"\0")
        for path in _files(root):
            h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(json.dumps({
        "python": sys.version,
        "platform": platform.platform(),
        "libraries": {name: _version(name) for name in LIBRARIES},
        "compiler": _compiler(),
        "matplotlibrc": _matplotlib_rc(),
        "environment": {k: v for k, v in sorted(environ.items())
                        if (k.startswith("VRS_") and k not in PRESENTATION_VARIABLES) or k == "MPLBACKEND"},
    }, sort_keys=True).encode())
    return h.hexdigest()[:20]


def canonical(value, what: str = "key_args"):
    """``value`` as plain JSON data, or a ``TypeError`` naming ``what``: only values whose text
    is the same in every run may be part of a key (no object whose repr holds an address)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return repr(value)  # exact, and inf/nan survive
    if isinstance(value, (tuple, list)):
        return [canonical(v, f"{what}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise TypeError(f"{what}: expected string keys, got {sorted(map(repr, value))}")
        return {k: canonical(v, f"{what}[{k!r}]") for k, v in sorted(value.items())}
    raise TypeError(f"{what}: expected None, bool, int, float, str, or a list/tuple/dict of them, "
                    f"got {type(value).__name__} {value!r:.80}")


def _entry_name(name: str, key_args) -> str:
    text = json.dumps([name, canonical(key_args)], sort_keys=True)
    return f"{name}-{hashlib.sha256(text.encode()).hexdigest()[:20]}.pkl"


def _load(path: FsPath):
    """(True, value) from the entry at ``path``, or (False, None): none, or one that does not load."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return False, None
    try:
        return True, pickle.loads(data)
    except Exception as exc:  # noqa: BLE001 -- a truncated or foreign file: recompute it
        warnings.warn(f"result cache: the entry {path.name} does not load ({type(exc).__name__}: {exc}); "
                      "recomputing it", RuntimeWarning, stacklevel=3)
        return False, None


def _store(path: FsPath, value) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_suffix(f".{os.getpid()}.part")
    try:
        part.write_bytes(pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
        os.replace(part, path)  # atomic: a concurrent reader sees the whole entry or none
    finally:
        part.unlink(missing_ok=True)


def computed_and_stored(folder: str, entry: str, fn, args, kwargs):
    """``fn(*args, **kwargs)``, stored as the entry ``entry`` of ``folder`` (runs on a worker)."""
    value = fn(*args, **kwargs)
    _store(FsPath(folder) / entry, value)
    return value


def default_folder() -> FsPath:
    """Where the contexts' folders are: ``$VRS_RESULT_CACHE_DIR``, or ``results`` in the compile cache's folder."""
    chosen = os.environ.get("VRS_RESULT_CACHE_DIR")
    if not chosen:
        from vrs_symbolic.sim.compiled import cache_dir

        return cache_dir() / "results"
    path = FsPath(chosen)
    if path.exists() and not path.is_dir():
        raise ValueError(f"VRS_RESULT_CACHE_DIR: {chosen!r} exists and is not a folder")
    return path


class ResultCache:
    """The entries of one context, and what this run read from them.

    Parameters
    ----------
    folder : path, optional
        Where the contexts' folders are (default ``default_folder()``: ``$VRS_RESULT_CACHE_DIR``,
        or ``results`` in the compile cache's folder).
    context : str, optional
        The context digest (default :func:`context_digest`).
    enabled : bool, default True
        ``False``: nothing is read or written (every computation runs; ``vrs reproduce --no-cache``).

    Attributes
    ----------
    hits, misses : list of str
        The names of the computations read from an entry, and of those run.
    """

    def __init__(self, folder=None, *, context: str | None = None, enabled: bool = True):
        if not isinstance(enabled, bool):
            raise TypeError(f"enabled: expected a bool, got {enabled!r}")
        self.enabled = enabled
        self.hits: list[str] = []
        self.misses: list[str] = []
        if not enabled:
            self.context, self.folder = None, None
            return
        if folder is None:
            folder = default_folder()
        self.context = context_digest() if context is None else context
        if not isinstance(self.context, str) or not self.context or os.sep in self.context:
            raise ValueError(f"context: expected a digest (a non-empty name), got {self.context!r}")
        self.folder = FsPath(folder) / self.context
        self.folder.mkdir(parents=True, exist_ok=True)
        os.utime(self.folder)  # the folder's time says when the context was last used
        self._prune(FsPath(folder))
        for part in self.folder.glob("*.part"):  # left by a worker ended mid-write (Ctrl-C); an hour is never a live one
            if part.stat().st_mtime < time.time() - 3600:
                part.unlink(missing_ok=True)

    def _prune(self, parent: FsPath) -> None:
        contexts = sorted((p for p in parent.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
        for old in contexts[KEEP_CONTEXTS:]:
            if old != self.folder:
                shutil.rmtree(old, ignore_errors=True)

    def _entry(self, name: str, key_args) -> FsPath:
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"name: expected an identifier naming the computation, got {name!r}")
        return self.folder / _entry_name(name, key_args)

    def has(self, name: str, key_args) -> bool:
        """Whether the entry of ``name`` under ``key_args`` is there (it may still fail to load)."""
        return self.enabled and self._entry(name, key_args).is_file()

    def call(self, name: str, fn, *args, key_args=None, **kwargs):
        """``fn(*args, **kwargs)`` from its entry, or computed and stored.

        ``key_args`` (default ``args`` and ``kwargs``) is what the key holds besides the context:
        pass it when an argument is itself determined by the context and others (the runs a
        section reads), so that it need not be hashed.
        """
        return self.submit(None, name, fn, *args, key_args=key_args, **kwargs).result()

    def submit(self, executor, name: str, fn, *args, key_args=None, **kwargs) -> Future:
        """Like :meth:`call`, as a future: an entry found is a future already done; otherwise
        ``executor`` (``concurrent.futures``-style; ``None``: this process) runs it and stores
        it there. Nothing is submitted for an entry found: an executor that starts its workers
        at the first ``submit`` starts none for a run that finds everything."""
        if key_args is None:
            key_args = [list(args), kwargs]
        if not self.enabled:
            self.misses.append(name)
            return _run(executor, fn, args, kwargs)
        entry = self._entry(name, key_args)
        found, value = _load(entry)
        if found:
            self.hits.append(name)
            future: Future = Future()
            future.set_result(value)
            return future
        self.misses.append(name)
        return _run(executor, computed_and_stored, (str(self.folder), entry.name, fn, args, kwargs), {})

    def summary(self) -> str:
        """What this run computed, for the report's first line."""
        total = len(self.hits) + len(self.misses)
        if not self.hits:
            return f"all {total} computations ran now"
        return (f"{len(self.misses)} of {total} computations ran now; {len(self.hits)} were read from the result "
                f"cache, stored by an earlier run of the same code and inputs (context {self.context})")


def _run(executor, fn, args, kwargs) -> Future:
    if executor is None:
        executor = InlineExecutor()  # at once, here; a failure is handed over by result()
    return executor.submit(fn, *args, **kwargs)
