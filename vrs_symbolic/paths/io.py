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

import numpy as np

from vrs_symbolic._expr import shown
from vrs_symbolic.params import atomic_write_text
from vrs_symbolic.paths import _hooks
from vrs_symbolic.paths._checks import PathError
from vrs_symbolic.paths.geometry import Path

__all__ = ["csv_text", "parse_waypoints", "read_csv", "read_corridor", "WIDTH_COLUMNS", "save_csv"]

#: Width columns a waypoint CSV may carry (header names): a centred total width, or the
#: racetrack-database pair of free distances to the right and to the left of the line.
WIDTH_COLUMNS = ("width_m", "w_tr_right_m", "w_tr_left_m")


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


def _fields(line: str) -> list[str]:
    """The fields of one row (the separators of :func:`parse_waypoints`)."""
    if "," in line:
        fields = line.split(",")
    elif ";" in line:
        fields = line.split(";")
    else:
        fields = line.split()
    fields = [f.strip() for f in fields]
    while fields and not fields[-1]:
        fields.pop()
    return fields


def _width_table(text: str, label: str) -> tuple[dict[str, int], list[list[str]]] | None:
    """``({width column: index}, data rows as fields)`` or None when the header names no width column.

    The header is the one non-numeric line before the data, or else the last ``#`` comment
    line before it (the racetrack-database ``# x_m,y_m,w_tr_right_m,w_tr_left_m``).
    """
    header: list[str] | None = None
    rows: list[tuple[int, list[str]]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            if not rows:
                comment = _fields(line.lstrip("#").strip())
                if any(f in WIDTH_COLUMNS for f in comment):
                    header = comment
            continue
        fields = _fields(line)
        try:
            float(fields[0]), float(fields[1])
        except (ValueError, IndexError):
            if not rows:
                header = fields
            continue
        rows.append((lineno, fields))
    if header is None:
        return None
    cols = {name: header.index(name) for name in WIDTH_COLUMNS if name in header}
    if not cols:
        return None
    if ("w_tr_right_m" in cols) != ("w_tr_left_m" in cols):
        missing = "w_tr_left_m" if "w_tr_right_m" in cols else "w_tr_right_m"
        raise PathError(f"{label}: header names {sorted(cols)} but not {missing!r}: the racetrack widths come as a pair "
                        "(w_tr_right_m, w_tr_left_m)")
    if "width_m" in cols and len(cols) > 1:
        raise PathError(f"{label}: header names both 'width_m' and the pair w_tr_right_m, w_tr_left_m; expected one of them")
    return cols, rows


def read_corridor(file: Any, *, scale: float = 1.0, closed: bool = False):
    """The corridor of a waypoint CSV's width columns, on the arc length of :func:`read_csv`'s path.

    Parameters
    ----------
    file : str, os.PathLike or text stream
        A waypoint CSV (format of :func:`read_csv`) whose header names a ``width_m`` column
        (total free width, centred on the line) or the pair ``w_tr_right_m, w_tr_left_m``
        (free distance to the right / left of the line), metres.
    scale : float, default 1.0
        Factor applied to coordinates and widths (as :func:`read_csv`).
    closed : bool, default False
        As :func:`read_csv`: the loop closes back to the first waypoint.

    Returns
    -------
    Corridor or None
        None when the file has no width column. Stations are the cumulative chord length of
        the waypoints (the arc length :meth:`~vrs_symbolic.paths.geometry.Path.from_waypoints` gives them).

    Raises
    ------
    PathError
        Half of the racetrack pair; a width that is missing, not a number or not > 0 (the
        file, its line and the column are named).
    """
    from vrs_symbolic.paths._checks import check_positive
    from vrs_symbolic.paths.corridor import Corridor

    scale = check_positive(scale, "scale")
    text, label = _read_text(file)
    table = _width_table(text, label)
    if table is None:
        return None
    cols, rows = table
    xy, widths = [], []
    for lineno, fields in rows:
        values = []
        for name, j in cols.items():
            try:
                w = float(fields[j])
            except (IndexError, ValueError):
                got = fields[j] if j < len(fields) else "nothing"
                raise PathError(f"{label}, line {lineno}: column {name!r}: expected a width in metres, got {got!r}") from None
            if not (math.isfinite(w) and w > 0):
                raise PathError(f"{label}, line {lineno}: column {name!r}: expected a finite width > 0, got {w!r}")
            values.append(w * scale)
        xy.append((float(fields[0]) * scale, float(fields[1]) * scale))
        widths.append(values)
    arr, wid = np.array(xy), np.array(widths)
    keep = np.concatenate([[True], np.hypot(*np.diff(arr, axis=0).T) > 1e-10 * float(np.ptp(arr, axis=0).max())])
    arr, wid = arr[keep], wid[keep]
    if closed and len(arr) > 2 and math.hypot(*(arr[-1] - arr[0])) <= 1e-10 * float(np.ptp(arr, axis=0).max()):
        arr, wid = arr[:-1], wid[:-1]
    poly, wpoly = (np.vstack([arr, arr[:1]]), np.vstack([wid, wid[:1]])) if closed else (arr, wid)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
    names = list(cols)
    if "width_m" in cols:
        return Corridor.from_widths(s, wpoly[:, 0], float(s[-1]), closed)
    return Corridor(s, wpoly[:, names.index("w_tr_left_m")], wpoly[:, names.index("w_tr_right_m")], float(s[-1]), closed)


_hooks.register("read_csv", read_csv)
_hooks.register("save_csv", save_csv)
