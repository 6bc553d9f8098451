"""Ctrl-C and SIGTERM: a request to stop after the current unit of work, and signals held across
native solvers that would swallow them.

* :class:`StopRequest` and :func:`interrupt_to_stop`: the first Ctrl-C (or SIGTERM) ends a long run
  after its current unit of work (a tuner iteration, a campaign chunk). Outside ``tune/`` so that
  the campaigns use it without importing the tuner (``vrs_symbolic.tune.core`` re-exports both).
* :func:`deferred_signals`: CasADi checks for signals inside ipopt's callbacks: a Python handler
  that raises there (the default ``KeyboardInterrupt``, the CLI's SIGTERM handler) is caught by
  CasADi, reported as a warning, and the solve merely ends early -- the program runs on with the
  next solve. :func:`deferred_signals` holds SIGINT and SIGTERM while such a call runs (it then
  finishes normally, within its iteration limit) and delivers the signal to the handler that was
  in force as soon as the call returns.
"""


from __future__ import annotations

import contextlib
import signal
import sys
import threading
from contextlib import contextmanager

__all__ = ["StopRequest", "interrupt_to_stop", "deferred_signals"]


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





_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def deferred_signals():
    """Hold SIGINT and SIGTERM for the block; on exit, give the first one received to the
    handler in force before (so a Ctrl-C becomes ``KeyboardInterrupt`` after the block).

    Ignored signals stay ignored; outside the main thread (where no handler can be set) the
    block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {}
    for sig in _SIGNALS:
        old = signal.getsignal(sig)
        if old is signal.SIG_IGN or old is None:  # None: a handler not installed from Python; leave it
            continue
        previous[sig] = old
        signal.signal(sig, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        if received:
            signum = received[0]
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            else:  # SIG_DFL: the default action (end the process)
                signal.raise_signal(signum)
