"""Waypoint CSV files: reading them into a :class:`~vrs_symbolic.paths.geometry.Path`, writing one.

Read: :func:`~vrs_symbolic.paths.io.read_csv` (also :meth:`~vrs_symbolic.paths.geometry.Path.from_csv`) takes plain ``x,y`` files and the
racetrack-database format (``# x_m,y_m,w_tr_right_m,w_tr_left_m``, extra columns ignored),
with commas, semicolons or whitespace as separators. Write: :func:`save_csv` (also
:meth:`~vrs_symbolic.paths.geometry.Path.save_csv`) writes ``x_m,y_m`` rows atomically, so that a failed write never
leaves a truncated file behind.
"""

from __future__ import annotations

import math
import os
import pathlib
from typing import Any

from vrs_symbolic._expr import shown
from vrs_symbolic.params import atomic_write_text
from vrs_symbolic.paths._checks import PathError
from vrs_symbolic.paths.geometry import Path

__all__ = ["csv_text", "parse_waypoints", "read_csv", "save_csv"]


def read_csv(
    file: Any,
    *,
    scale: float = 1.0,
    closed: bool = False,
    ds: float = 0.25,
    name: str | None = None,
    quote_rows: bool = True,
) -> Path:
    """Path from a waypoint CSV file.

    Parameters
    ----------
    file : str, os.PathLike or text stream
        Rows of two or more columns; the first two are x and y in metres (further
        columns, e.g. the track widths of the racetrack database, are ignored). Fields
        are separated by commas, semicolons or whitespace. Lines starting with ``#``
        (e.g. the racetrack-database header ``# x_m,y_m,w_tr_right_m,w_tr_left_m``)
        and blank lines are ignored anywhere; one non-numeric header line (e.g.
        ``x,y``) may precede the data.
    scale : float, default 1.0
        Factor applied to the coordinates.
    closed : bool, default False
        Close the loop (racetracks).
    ds : float, default 0.25
        Arc-length spacing of the samples.
    name : str, optional
        Default: the file name without extension.
    quote_rows : bool, default True
        Quote a rejected row in the message (cut to 60 characters); False names only the
        line number (for files the caller does not own).

    Returns
    -------
    Path

    Raises
    ------
    PathError
        Missing or unreadable file (its path is named); a non-numeric row after the
        data started, a second header line, a row with fewer than two columns or a
        NaN/inf coordinate (file, 1-based line number and the text are named); no data
        rows; and everything :meth:`~vrs_symbolic.paths.geometry.Path.from_waypoints` rejects (prefixed by the file).
    """
    text, label = _read_text(file)
    if name is None:
        name = pathlib.Path(label).stem or "csv"
    rows = parse_waypoints(text, label, quote_rows=quote_rows)
    try:
        return Path.from_waypoints(rows, closed=closed, scale=scale, ds=ds, name=name)
    except PathError as exc:
        raise PathError(f"{label}: {exc}") from None


def _read_text(file: Any) -> tuple[str, str]:
    """``(text, label)`` of a file name or a text/binary stream; ``label`` names it in messages."""
    if hasattr(file, "read"):
        label = str(getattr(file, "name", "<stream>"))
        try:
            text = file.read()
        except OSError as exc:
            raise PathError(f"{label}: cannot read the waypoint file: {exc}") from None
        if isinstance(text, bytes):
            text = text.decode("utf-8-sig")
        return text, label
    if not isinstance(file, (str, os.PathLike)):
        raise PathError(f"file: expected a path or a text stream, got {file!r}")
    fpath = pathlib.Path(file)
    label = str(fpath)
    if not fpath.is_file():
        raise PathError(f"{label}: waypoint file not found" if not fpath.exists() else f"{label}: not a file")
    try:
        # utf-8-sig: spreadsheet exports often start with a byte-order mark
        text = fpath.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise PathError(f"{label}: cannot read the waypoint file: {exc}") from None
    return text, label


def parse_waypoints(text: str, label: str = "<text>", *, quote_rows: bool = True) -> list[tuple[float, float]]:
    """The ``(x, y)`` rows of a waypoint CSV text.

    Parameters
    ----------
    text : str
        The file contents (format: see :func:`~vrs_symbolic.paths.io.read_csv`).
    label : str, default "<text>"
        Names the source in messages (the file name).
    quote_rows : bool, default True
        Quote a rejected row in the message (at most 60 characters of it).

    Returns
    -------
    list of (float, float)
        At least two finite rows, in file order (not yet deduplicated or scaled).

    Raises
    ------
    PathError
        A non-numeric row after the data started, a second header line, a row with
        fewer than two columns, a NaN/inf coordinate (``label``, 1-based line number and
        the text are named); fewer than two rows.
    """
    rows: list[tuple[float, float]] = []
    header_seen = False

    def quoted(raw: str) -> str:
        return shown(raw.strip()) if quote_rows else "(row not shown: the file is outside the scenario's folder)"

    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if "," in line:
            fields = line.split(",")
        elif ";" in line:
            fields = line.split(";")
        else:
            fields = line.split()
        fields = [f.strip() for f in fields]
        while fields and not fields[-1]:  # a trailing delimiter
            fields.pop()
        try:
            x = float(fields[0]) if fields else None
            y = float(fields[1]) if len(fields) > 1 else None
            numeric = True
        except ValueError:
            numeric = False
        if not numeric:
            if not rows and not header_seen:
                header_seen = True
                continue
            where = "after the data started" if rows else "(only one header line is allowed before the data)"
            raise PathError(f"{label}, line {lineno}: non-numeric row {where}: {quoted(raw)}")
        if y is None:
            raise PathError(
                f"{label}, line {lineno}: expected at least 2 columns (x, y), got {len(fields)}: {quoted(raw)}"
            )
        if not (math.isfinite(x) and math.isfinite(y)):
            raise PathError(f"{label}, line {lineno}: waypoint is not finite (NaN or inf): {quoted(raw)}")
        rows.append((x, y))
    if not rows:
        raise PathError(f"{label}: no waypoint rows found")
    if len(rows) < 2:
        raise PathError(f"{label}: a path needs at least two distinct waypoints, got 1 row")
    return rows


def csv_text(path: Path) -> str:
    """The waypoint CSV text of ``path``: a ``# x_m,y_m`` comment line, then one row per sample.

    Coordinates are written with ``repr``, the shortest text that reads back as the
    same float: :func:`parse_waypoints` of this text gives ``path.points`` bit for bit.
    (:func:`~vrs_symbolic.paths.io.read_csv` then resamples that polyline at its ``ds``.)
    """
    if not isinstance(path, Path):
        raise TypeError(f"path: expected a vrs_symbolic.paths.Path, got {type(path).__name__}: {path!r}")
    lines = [f"# x_m,y_m  path {path.name!r}, {'closed' if path.closed else 'open'}, length {path.length!r} m"]
    lines += [f"{x!r},{y!r}" for x, y in path.points.tolist()]
    return "\n".join(lines) + "\n"


def save_csv(path: Path, file: Any) -> None:
    """Write the samples of ``path`` as ``x_m,y_m`` rows (loadable by :func:`~vrs_symbolic.paths.io.read_csv`).

    Parameters
    ----------
    path : Path
        The path to write.
    file : str or os.PathLike
        Target file; missing parent folders are created.

    Notes
    -----
    The text goes to a temporary file in the target's folder, which then replaces the
    target (``atomic_write_text``): readers never see a partial
    file, and an existing file survives a failed write untouched.
    """
    if not isinstance(file, (str, os.PathLike)):
        raise PathError(f"file: expected a file name, got {file!r}")
    atomic_write_text(file, csv_text(path))
