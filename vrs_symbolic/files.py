"""Files the toolkit writes: atomic replacement (a reader never sees half a file, a crash leaves the
old one), and the checkout's root for stable paths in reports and provenance.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path as FsPath

__all__ = ["REPO_ROOT", "atomic_output", "atomic_write_bytes", "atomic_write_text", "display_path"]

#: Root of the source checkout (the folder that holds ``gains/``, ``reports/`` ...); in an
#: installed package it is the folder above the package, which holds none of them.
REPO_ROOT = FsPath(__file__).resolve().parent.parent


def display_path(path: str | os.PathLike) -> str:
    """``path`` relative to the checkout when it lies inside it, else as given (stable in reports
    and provenance across machines)."""
    try:
        return str(FsPath(path).resolve().relative_to(REPO_ROOT))
    except (ValueError, OSError):
        return str(path)


def _umask() -> int:
    """The process umask (read without changing it where /proc allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # pragma: no cover - no /proc: the classic read-and-restore
    os.umask(mask)
    return mask  # pragma: no cover


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. EPERM: it exists
        return True
    return True


def _remove_stale_temporaries(folder: FsPath, name: str) -> None:
    """Delete temp files of earlier writes of ``name`` whose writer process is gone (SIGKILL)."""
    prefix = f".{name}."
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        if not (entry.name.startswith(prefix) and entry.name.endswith(".tmp")):
            continue
        pid_text = entry.name[len(prefix):].split(".", 1)[0]
        if pid_text.isdigit() and int(pid_text) != os.getpid() and not _pid_alive(int(pid_text)):
            try:
                os.unlink(entry.path)
            except OSError:
                pass


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike):
    """Context manager for an atomic write of ``path``: yields a temporary file name in the same
    folder to write to, which then replaces ``path``.

    The file gets the mode of the file it replaces, or for a new file ``0o666`` less the umask
    (as ``open`` would give); the temporary is removed on any error or interruption, and
    temporaries left by a killed earlier writer (``.NAME.PID.XXXX.tmp`` of a dead PID) are
    removed too.
    """
    path = FsPath(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(path.parent, path.name)
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        mode = 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent)
    try:
        os.close(fd)
        os.chmod(tmp, mode)
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_output`: temp file, then rename)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_output`: temp file, then rename)."""
    with atomic_output(path) as tmp:
        with os.fdopen(os.open(tmp, os.O_WRONLY | os.O_TRUNC), "wb") as fh:
            fh.write(data)
