"""Evaluate casadi Functions fast: low-overhead buffers, optional compilation to C.

``FastFunction(f)`` wraps any ``casadi.Function`` (SX/MX, or an external loaded from a
shared object) with pre-bound numpy buffers, so a call from the simulation loop costs about
a microsecond instead of tens. ``compile_function(f)`` generates C for ``f`` with casadi's
own code generator, builds it with the host C compiler and loads it back with
``casadi.external``: the same Function, evaluated natively. Builds are cached by a hash of
the serialised graph, the casadi version, the compiler (its path and ``--version``) and its
flags (:func:`compiler_flags`): a build by another compiler or at another optimisation level is
never loaded in place of this one.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path as FsPath

import casadi as ca
import numpy as np

BACKENDS = ("compiled", "vm")
#: The optimisation level, chosen by measurement (``python bench/bench_cflags.py --repeat 3``, issue
#: 23 item 3): on fig10's linked step (163 KB of C, gcc, 2 shared cores; medians of 3 interleaved
#: probes, each a cold build in an empty cache then warm runs) -O1 built in 0.55x the time of -O2
#: (3.98 s against 7.28 s on the loaded machine) and the warm ``simulate("fig10")`` took 0.65x
#: (not slower: the difference is mostly the machine's load), with bit-identical module states
#: (no -ffast-math: the level changes no number). ``$VRS_CC_OPT`` overrides it (one of OPT_LEVELS).
DEFAULT_OPT = "-O1"
OPT_LEVELS = ("-O0", "-O1", "-O2", "-O3", "-Os")
_CFLAGS_REST = ["-fPIC", "-shared"]


def compiler_flags() -> list[str]:
    """The flags of every build: the optimisation level (``$VRS_CC_OPT`` or :data:`DEFAULT_OPT`), ``-fPIC -shared``."""
    opt = os.environ.get("VRS_CC_OPT") or DEFAULT_OPT
    if opt not in OPT_LEVELS:
        raise ValueError(f"VRS_CC_OPT: expected one of {OPT_LEVELS}, got {opt!r}")
    return [opt, *_CFLAGS_REST]


def cache_dir() -> FsPath:
    """Where compiled Functions are kept (``$VRS_CACHE_DIR`` or ``~/.cache/vrs-symbolic``)."""
    base = os.environ.get("VRS_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "vrs-symbolic")
    path = FsPath(base)
    where = "VRS_CACHE_DIR" if os.environ.get("VRS_CACHE_DIR") else "the cache folder"
    if path.exists() and not path.is_dir():
        raise ValueError(f"{where}: {str(path)!r} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{where}: cannot create the folder {str(path)!r} ({exc.strerror or exc})") from None
    return path


def c_compiler() -> str | None:
    for cc in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


@functools.lru_cache(maxsize=8)
def compiler_identity(cc: str) -> str:
    """``cc`` as the cache key names it: its resolved path and the first line of ``cc --version``."""
    path = shutil.which(cc) or cc
    try:
        proc = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
        version = (proc.stdout or proc.stderr).strip().splitlines()[0] if (proc.stdout or proc.stderr).strip() else ""
    except (OSError, subprocess.SubprocessError):
        version = "unknown version"
    return f"{os.path.realpath(path)} {version}"


def function_digest(f: ca.Function, cc: str | None = None) -> str:
    """The cache key of ``f``'s build: its serialised graph, the casadi version, the compiler
    (``cc``, default :func:`c_compiler`) and :func:`compiler_flags`."""
    cc = cc or c_compiler() or "no-compiler"
    key = "\n".join([ca.__version__, compiler_identity(cc), " ".join(compiler_flags())])
    return hashlib.sha256(f.serialize().encode() + key.encode()).hexdigest()[:16]


def compile_function(f: ca.Function) -> ca.Function:
    """``f`` generated to C, compiled and loaded as ``casadi.external`` (cached).

    A cached library that no longer loads (truncated or corrupt, e.g. by a killed build or a
    full disk) is rebuilt once instead of leaving every later run on the VM.

    Raises ``RuntimeError`` when no C compiler is available or the build fails.
    """
    cc = c_compiler()
    if cc is None:
        raise RuntimeError("compile_function: no C compiler found (set CC or install gcc)")
    name = f.name()
    so = cache_dir() / f"{name}_{function_digest(f, cc)}.so"
    if so.exists():
        try:
            return ca.external(name, str(so))
        except RuntimeError as exc:
            warnings.warn(f"compile_function: the cached {so.name} does not load ({str(exc).splitlines()[0][:200]}); "
                          "rebuilding it", RuntimeWarning, stacklevel=2)
            so.unlink(missing_ok=True)
    _build(f, cc, so)
    return ca.external(name, str(so))


def _build(f: ca.Function, cc: str, so: FsPath) -> None:
    """Generate C for ``f`` and compile it into ``so`` (written atomically)."""
    name = f.name()
    with tempfile.TemporaryDirectory(prefix="vrs_jit_") as tmp:
        # generate into the build folder without chdir (chdir is process-wide: not thread-safe)
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(f)
        gen.generate(tmp + os.sep)
        tmp_so = FsPath(tmp) / f"{name}.so"
        proc = subprocess.run([cc, *compiler_flags(), os.path.join(tmp, f"{name}.c"), "-o", str(tmp_so), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compile_function: {cc} failed for {name}: {proc.stderr.strip()[:2000]}")
        part = so.with_suffix(f".{os.getpid()}.part")
        try:
            shutil.copyfile(tmp_so, part)
            os.replace(part, so)  # atomic: concurrent builders never see half a file
        finally:
            part.unlink(missing_ok=True)


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """A hash of every ``.py`` file of the package (names and contents): what builds the graphs."""
    root = FsPath(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def recipe_digest(recipe: str, cc: str) -> str:
    """The key of a recipe's build: the recipe, :func:`source_digest`, casadi, the compiler and its flags."""
    key = "\n".join([recipe, source_digest(), ca.__version__, compiler_identity(cc), " ".join(compiler_flags())])
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def _check_recipe(recipe) -> None:
    if not isinstance(recipe, str) or not recipe:
        raise TypeError(f"recipe: expected a non-empty string, got {recipe!r}")


def _recipe_index(recipe: str, cc: str) -> FsPath:
    return cache_dir() / f"recipe_{recipe_digest(recipe, cc)}.txt"


def _cached_recipe(recipe: str, cc: str) -> ca.Function | None:
    """The cached build of ``recipe`` loaded, or None (no index, or one that does not resolve to a loadable library)."""
    index = _recipe_index(recipe, cc)
    try:
        name, so_name = index.read_text().split()
        so = index.parent / so_name
        if so.is_file():
            return ca.external(name, str(so))
    except (OSError, ValueError, RuntimeError):
        pass
    return None


def _record_recipe(recipe: str, f: ca.Function, g: ca.Function, cc: str) -> None:
    """Index ``recipe`` -> the library of ``f`` when ``g`` is its compiled build (written atomically)."""
    so = cache_dir() / f"{f.name()}_{function_digest(f, cc)}.so"
    if g is f or not so.is_file():
        return
    index = _recipe_index(recipe, cc)
    part = index.with_suffix(f".{os.getpid()}.part")
    try:
        part.write_text(f"{f.name()} {so.name}\n")
        os.replace(part, index)
    except OSError:
        pass  # a cache that cannot be written only costs the next process the graph
    finally:
        part.unlink(missing_ok=True)


def prepare_recipe(recipe: str, build, backend: str = "compiled") -> ca.Function:
    """``prepare(build(), backend)``, without calling ``build`` when a build of ``recipe`` is cached.

    ``recipe`` names the Function completely: the builder and the repr of all its arguments (the
    caller's promise). The key adds :func:`source_digest`, so any change to the package's code
    builds the graph again, and the compiler and its flags. A hit costs a file read and
    ``casadi.external`` instead of building and serialising the graph (0.4 s for fig10's linked
    step, issue 23); an index that does not resolve to a loadable library is ignored.
    """
    _check_recipe(recipe)
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {BACKENDS}, got {backend!r}")
    cc = c_compiler()
    if backend == "vm" or cc is None:
        return prepare(build(), backend)
    cached = _cached_recipe(recipe, cc)
    if cached is not None:
        return cached
    f = build()
    g = prepare(f, backend)
    _record_recipe(recipe, f, g, cc)
    return g


def serialized_recipe(recipe: str, build) -> ca.Function:
    """``build()``, or its graph loaded from the cache where an earlier process saved it (no compiler).

    For Functions evaluated a few times per run on CasADi's VM, whose graph costs more to build
    than to load (the linked plant's Jacobian of the before-run stiffness check: 55 ms to build, 6
    ms to load for cross9). The key is :func:`recipe_digest` without a compiler: the recipe, the
    package's source and casadi's version. A file that does not load is built again.
    """
    _check_recipe(recipe)
    key = hashlib.sha256("\n".join([recipe, source_digest(), ca.__version__]).encode()).hexdigest()[:16]
    path = cache_dir() / f"graph_{key}.casadi"
    try:
        if path.is_file():
            return ca.Function.load(str(path))
    except RuntimeError:
        pass  # a truncated or foreign file: built again below
    f = build()
    part = path.with_suffix(f".{os.getpid()}.part")
    try:
        f.save(str(part))
        os.replace(part, path)
    except (OSError, RuntimeError):
        pass  # a cache that cannot be written only costs the next process the graph
    finally:
        part.unlink(missing_ok=True)
    return f


def prepare_recipes(recipes, max_workers: int | None = None) -> list[ca.Function]:
    """:func:`prepare_recipe` for several ``(recipe, build)`` pairs, compiled: the cached ones loaded,
    the others built and compiled in parallel (:func:`compile_functions`)."""
    recipes = list(recipes)
    for recipe, _ in recipes:
        _check_recipe(recipe)
    cc = c_compiler()
    if cc is None:
        return [prepare(build()) for _, build in recipes]
    found = [_cached_recipe(recipe, cc) for recipe, _ in recipes]
    missing = [i for i, g in enumerate(found) if g is None]
    graphs = [recipes[i][1]() for i in missing]
    for i, f, g in zip(missing, graphs, compile_functions(graphs, max_workers)):
        _record_recipe(recipes[i][0], f, g, cc)
        found[i] = g
    return found


def build_missing_recipes(recipes, max_workers: int | None = None) -> int:
    """Build, side by side, those of the ``(recipe, build)`` pairs whose build is not cached; the cached ones are
    neither loaded nor built (a file check each). Returns how many were built (0 without a C compiler)."""
    recipes = list(recipes)
    cc = c_compiler()
    if cc is None:
        return 0
    missing = []
    for recipe, build in recipes:
        _check_recipe(recipe)
        index = _recipe_index(recipe, cc)
        try:
            cached = (index.parent / index.read_text().split()[1]).is_file()
        except (OSError, IndexError):
            cached = False
        if not cached:
            missing.append((recipe, build))
    if missing:
        prepare_recipes(missing, max_workers)
    return len(missing)


def compile_functions(functions, max_workers: int | None = None) -> list[ca.Function]:
    """Compile independent Functions in parallel (each build is a C compiler process), cached.

    Returns the loaded Functions in order; a Function whose build fails is returned as it is
    (evaluated on the VM), with the warning of :func:`prepare`.
    """
    from concurrent.futures import ThreadPoolExecutor

    functions = list(functions)
    if not functions:
        return []
    workers = max_workers or min(len(functions), os.cpu_count() or 1)
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"max_workers: expected a positive integer, got {max_workers!r}")
    with ThreadPoolExecutor(max_workers=int(workers)) as pool:  # the compiler runs outside the GIL
        return list(pool.map(prepare, functions))


def prepare(f: ca.Function, backend: str = "compiled") -> ca.Function:
    """``f`` on the requested backend; falls back to the VM (with a warning) without a compiler."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {BACKENDS}, got {backend!r}")
    if backend == "vm":
        return f
    try:
        return compile_function(f)
    except RuntimeError as exc:
        warnings.warn(f"{exc}; evaluating {f.name()} on the casadi virtual machine", RuntimeWarning, stacklevel=2)
        return f


class FastFunction:
    """A casadi Function with pre-bound numpy argument and result buffers.

    Call with positional arguments (array-likes of the input's size, column-major for
    matrices); returns the list of result buffers (flat, column-major) which the next call
    overwrites: copy what you keep.
    """

    def __init__(self, f: ca.Function):
        self.function = f
        self._buffer, self._trigger = f.buffer()
        self._args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))
        for i in range(f.n_in()):
            if f.nnz_in(i) != f.numel_in(i):
                raise ValueError(f"FastFunction: input {f.name_in(i)} of {f.name()} is sparse; only dense inputs are supported")

    def set(self, input: int | str, value) -> None:
        """Set an argument that stays the same across calls (gains, parameters), by name or position."""
        if isinstance(input, str) and input not in self.function.name_in():
            raise ValueError(f"input: expected an input of {self.function.name()} ({self.function.name_in()}), "
                             f"got {input!r}")
        index = self.function.index_in(input) if isinstance(input, str) else input
        self._args[index][:] = np.asarray(value, dtype=float).ravel(order="F")

    def __call__(self, *args, **named):
        """Evaluate with ``args`` by position and ``named`` by input name (``None``: keep the last
        value); returns the result buffers (:meth:`result` reads one by name)."""
        for buf, value in zip(self._args, args):
            if value is not None:
                buf[:] = np.asarray(value, dtype=float).ravel(order="F") if np.ndim(value) > 1 else value
        for name, value in named.items():
            if value is not None:
                self.set(name, value)
        self._trigger()
        return self._res

    def result(self, name: str) -> np.ndarray:
        """The buffer of the output ``name`` from the last call (overwritten by the next)."""
        if name not in self.function.name_out():
            raise ValueError(f"name: expected an output of {self.function.name()} ({self.function.name_out()}), "
                             f"got {name!r}")
        return self._res[self.function.index_out(name)]
