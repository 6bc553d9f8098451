"""Progress of long commands: a tqdm bar on an interactive terminal, the plain lines elsewhere.

tqdm, not rich: one small pure-Python package with no dependencies of its own, made for
exactly this (a bar on stderr, ``tqdm.write`` for lines above it, off when asked), where rich
is a whole terminal-rendering library (markup, tables, consoles) that the toolkit would use
one corner of.

Without a terminal (a pipe, a log file, CI: ``CI`` set) nothing changes: the same lines as
before, no bar, no control characters. ``VRS_NO_PROGRESS_BAR=1`` turns the bar off on a
terminal too.
"""

from __future__ import annotations

import io
import os
import sys
import time
from typing import Callable, Sequence

__all__ = ["interactive", "ProgressBar", "Phases"]


def interactive(stream=None) -> bool:
    """Whether progress bars are drawn on ``stream``: a terminal, not CI, not turned off.

    Parameters
    ----------
    stream : file-like, optional
        Where the bar would go; default ``sys.stderr``.

    Returns
    -------
    bool
        ``stream`` is a TTY, ``TERM`` is not ``dumb`` and neither ``CI`` nor
        ``VRS_NO_PROGRESS_BAR`` is set (to anything but ``""``, ``0`` or ``false``).
    """
    stream = sys.stderr if stream is None else stream
    for name in ("CI", "VRS_NO_PROGRESS_BAR"):
        if os.environ.get(name, "").strip().lower() not in ("", "0", "false"):
            return False
    if os.environ.get("TERM") == "dumb":
        return False
    return bool(getattr(stream, "isatty", lambda: False)())


class ProgressBar:
    """A bar over ``total`` steps on an interactive terminal; the plain lines anywhere else.

    Parameters
    ----------
    total : int or None
        Number of steps (``None``: a counter without an end).
    desc : str
        Label in front of the bar.
    log : callable, default print
        Where :meth:`write` sends its lines without a terminal (unchanged output).
    stream : file-like, optional
        The terminal; default ``sys.stderr``.
    unit : str, default "step"
        Unit of the steps, shown with the rate.
    enabled : bool, optional
        Draw the bar; default :func:`interactive` of ``stream``.

    Examples
    --------
    >>> from vrs_symbolic.progress import ProgressBar
    >>> with ProgressBar(3, "demo", enabled=False) as bar:
    ...     for k in range(3):
    ...         bar.write(f"step {k}")
    ...         bar.update()
    step 0
    step 1
    step 2
    """

    def __init__(self, total: int | None, desc: str, *, log: Callable[[str], object] = print, stream=None,
                 unit: str = "step", enabled: bool | None = None):
        self.log = log
        self.stream = sys.stderr if stream is None else stream
        self.enabled = interactive(self.stream) if enabled is None else bool(enabled)
        self._bar = None
        if self.enabled:
            from tqdm import tqdm

            try:  # a terminal that reports no size (some ptys) gets 80 x 24: tqdm draws nothing at 0 x 0
                sized = os.get_terminal_size(self.stream.fileno()).columns > 0
            except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
                sized = False
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream, leave=True, dynamic_ncols=sized,
                             ncols=None if sized else 80, nrows=None if sized else 24)

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        """Advance by ``n`` steps; ``postfix`` is shown after the bar (terminal only).

        Parameters
        ----------
        n : int, default 1
            Steps done since the last call.
        postfix : str, optional
            Short status text after the bar.
        """
        if self._bar is not None:
            if postfix is not None:
                self._bar.set_postfix_str(postfix, refresh=False)
            self._bar.update(n)

    def write(self, line: str) -> None:
        """A line of output through ``log``; on a terminal the bar steps aside for it.

        Parameters
        ----------
        line : str
            The line, without its newline.
        """
        if self._bar is not None:
            from tqdm import tqdm

            with tqdm.external_write_mode(file=self.stream):
                self.log(line)
        else:
            self.log(line)

    def close(self) -> None:
        """End the bar (it stays on screen, complete)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> "ProgressBar":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Phases:
    """The phases of a long command, each announced by one line on stderr as it starts.

    ``PREFIX: phase K/N NAME`` (and, with a detail, ``: DETAIL``) when a phase starts, and
    ``PREFIX: done in T s`` at :meth:`close`; the same clean lines with or without a
    terminal (on a terminal a running bar steps aside for them). A phase that has a bar of its
    own (the scenarios of ``vrs reproduce``, the trials of a campaign) keeps it.

    Parameters
    ----------
    names : sequence of str
        The phases in the order they run (a phase may be skipped; its number stays).
    prefix : str
        What each line starts with, e.g. ``"vrs reproduce"``.
    stream : file-like, optional
        Default ``sys.stderr`` (looked up when a line is written).
    enabled : bool, default True
        ``False``: no lines at all (``--no-progress``).

    Examples
    --------
    >>> import sys
    >>> phases = Phases(["simulate", "report"], "demo", stream=sys.stdout)
    >>> phases.start("simulate")
    demo: phase 1/2 simulate
    >>> phases.start("report", "REPORT.md")
    demo: phase 2/2 report: REPORT.md
    """

    def __init__(self, names: Sequence[str], prefix: str, *, stream=None, enabled: bool = True):
        self.names = list(names)
        if len(set(self.names)) != len(self.names) or not self.names:
            raise ValueError(f"names: expected distinct phase names, got {self.names!r}")
        self.prefix = prefix
        self._stream = stream
        self.enabled = bool(enabled)
        self.current: str | None = None
        self._t0 = time.perf_counter()

    def _write(self, line: str) -> None:
        if not self.enabled:
            return
        stream = sys.stderr if self._stream is None else self._stream
        if interactive(stream):
            from tqdm import tqdm

            with tqdm.external_write_mode(file=stream):
                print(line, file=stream, flush=True)
        else:
            print(line, file=stream, flush=True)

    def start(self, name: str, detail: str = "") -> None:
        """Announce the phase ``name`` (one of :attr:`names`).

        Parameters
        ----------
        name : str
            The phase.
        detail : str, optional
            A few words after the name.
        """
        if name not in self.names:
            raise ValueError(f"name: expected one of the phases {self.names}, got {name!r}")
        self.current = name
        self._write(f"{self.prefix}: phase {self.names.index(name) + 1}/{len(self.names)} {name}"
                    + (f": {detail}" if detail else ""))

    def close(self) -> None:
        """The closing line, with the time since the phases were made."""
        self._write(f"{self.prefix}: done in {time.perf_counter() - self._t0:.1f} s")
        self.current = None
