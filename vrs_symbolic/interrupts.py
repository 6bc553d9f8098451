"""Ctrl-C and SIGTERM as a request to stop after the current unit of work (a tuner iteration, a
campaign chunk): :class:`StopRequest` and :func:`interrupt_to_stop`.

Outside ``tune/`` so that the campaigns use it without importing the tuner
(``vrs_symbolic.tune.core`` re-exports both names).
"""

from __future__ import annotations

import signal
import sys
from contextlib import contextmanager

__all__ = ["StopRequest", "interrupt_to_stop"]


class StopRequest:
    """A flag a long run polls between units of work (set by Ctrl-C or SIGTERM via :func:`interrupt_to_stop`)."""

    def __init__(self) -> None:
        self.requested = False
        self.reason = ""

    def request(self, reason: str = "interrupted") -> None:
        self.requested = True
        self.reason = reason


_TUNE_STOP_MESSAGE = "[tune] {what}: stopping after this iteration, keeping the best result so far (Ctrl-C again to abort)"


@contextmanager
def interrupt_to_stop(stop: StopRequest, *, stream=None, message: str | None = _TUNE_STOP_MESSAGE,
                      keep_ignored: bool = False):
    """Turn the first Ctrl-C (or SIGTERM) into ``stop.request()``: the run ends after its current
    unit of work (a tuner iteration, a campaign chunk) and keeps what it has; a second one raises
    ``KeyboardInterrupt`` as usual. ``message`` (``{what}``: "Ctrl-C" or "SIGTERM") is printed on
    ``stream`` (default stderr) at the first one; None prints nothing.

    Only installs the handlers in the main thread (signals cannot be caught elsewhere); with
    ``keep_ignored``, not for a signal that is ignored either (a background job's SIGINT stays
    ignored). The handlers in force before come back on exit.
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    stream = sys.stderr if stream is None else stream
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    if keep_ignored:
        previous = {sig: old for sig, old in previous.items() if old is not signal.SIG_IGN}

    def handler(signum, frame):
        what = "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"
        if stop.requested:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            raise KeyboardInterrupt
        stop.request(f"interrupted ({what})")
        if message is not None:
            print("\n" + message.format(what=what), file=stream, flush=True)

    for sig in previous:  # SIGTERM behaves as Ctrl-C
        signal.signal(sig, handler)
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
