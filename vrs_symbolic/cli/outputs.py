"""Output locations checked before a command starts its work.

A simulation, a tuning run or a check can take minutes; an ``--out`` that cannot be written
must fail at once with a one-line reason naming the option, not with a traceback afterwards.

``--out`` names a folder in every command that writes more than a report on stdout; a command
that writes one file (``vrs tune``, ``vrs animate``) writes it under a documented name in that
folder, or where ``--file`` says (:func:`output_target`).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

__all__ = ["output_folder", "output_file", "output_target"]


def _probe_writable(folder: Path, option: str) -> None:
    try:
        with tempfile.TemporaryFile(prefix=".vrs-probe.", dir=folder):
            pass
    except OSError as exc:
        raise ValueError(f"{option}: cannot write into the folder {str(folder)!r} ({exc.strerror or exc})") from None


def output_folder(value, option: str = "--out", *, files: tuple[str, ...] = ()) -> Path:
    """``value`` as a folder the command can write into (created later, by the writers).

    ``files``: the names the command writes in it; each that exists must be a regular file
    (the atomic rename would replace a fifo, a device or a folder of that name).

    Raises
    ------
    ValueError
        An empty name, an existing file or device that is not a folder, a folder (or the
        nearest existing folder above it, when it is still to be made) that cannot be
        written, or one of ``files`` that is not a regular file; the message names ``option``.
    """
    text = os.fspath(value) if value is not None else ""
    if not str(text).strip():
        raise ValueError(f"{option}: expected a folder name, got {text!r}")
    folder = Path(text)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{option}: {str(folder)!r} exists and is not a folder")
    existing = folder.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{option}: {str(existing)!r} is not a folder, so {text!r} cannot be made")
    _probe_writable(existing, option)
    for name in files:
        target = folder / name
        if os.path.lexists(target) and not target.is_file():
            raise ValueError(f"{option}: {str(target)!r} exists and is not a regular file; the command writes {name} "
                             "there")
    return folder


def output_file(value, option: str = "--out", *, suffix: str | None = None) -> Path:
    """``value`` as a file name the command can write (atomically) once its work is done.

    The file itself is not created; its folder is (if missing) and is probed for writing.

    Raises
    ------
    ValueError
        An empty name, a wrong ``suffix``, an existing folder or non-regular file (a device
        such as ``/dev/null`` would be replaced by the atomic rename), or a folder that cannot
        be written; the message names ``option``.
    """
    text = os.fspath(value) if value is not None else ""
    if not str(text).strip():
        raise ValueError(f"{option}: expected a file name, got {text!r}")
    path = Path(text)
    if suffix is not None and path.suffix != suffix:
        raise ValueError(f"{option}: expected a {suffix} file name, got {text!r}")
    if path.is_dir():
        raise ValueError(f"{option}: {text!r} is a folder; expected a file name")
    if path.exists() and not path.is_file():
        raise ValueError(f"{option}: {text!r} exists and is not a regular file")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise ValueError(f"{option}: {str(parent)!r} is not a folder, so {text!r} cannot be written")
    output_folder(parent, option)
    return path


def output_target(out, file, *, name: str, suffix: str, default_folder, command: str, stream=None) -> Path:
    """The one file a command writes: ``--file FILE``, else ``name`` in the folder ``--out``
    (``default_folder`` when not given); checked as :func:`output_file` and :func:`output_folder` do.

    An ``--out`` that ends in ``suffix`` and is not an existing folder is the file itself, as
    ``--out`` meant before it named a folder everywhere: accepted, with a one-line deprecation
    warning on ``stream`` (default stderr) that names ``--file``.

    Raises
    ------
    ValueError
        Both ``--out`` and ``--file`` given, or what :func:`output_file` and
        :func:`output_folder` refuse; the message names the option.
    """
    if out is not None and file is not None:
        raise ValueError(f"--file: expected --out DIR (the file is then DIR/{name}) or --file FILE, not both; got "
                         f"--out {os.fspath(out)!r} and --file {os.fspath(file)!r}")
    if file is not None:
        return output_file(file, "--file", suffix=suffix)
    if out is not None and Path(os.fspath(out)).suffix == suffix and not Path(os.fspath(out)).is_dir():
        print(f"vrs {command}: warning: --out {os.fspath(out)} names a file, which is deprecated: --out is the folder "
              f"of {name}; use --file {os.fspath(out)}", file=stream if stream is not None else sys.stderr)
        return output_file(out, "--out", suffix=suffix)
    folder = output_folder(out if out is not None else default_folder, "--out", files=(name,))
    return folder / name
