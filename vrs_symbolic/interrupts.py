"""Ctrl-C and SIGTERM across native solvers that would swallow them.

CasADi checks for signals inside ipopt's callbacks: a Python handler that raises there (the
default ``KeyboardInterrupt``, the CLI's SIGTERM handler) is caught by CasADi, reported as a
warning ("KeyboardInterruptException"), and the solve merely ends early -- the program runs on
with the next solve. :func:`deferred_signals` holds SIGINT and SIGTERM while such a call runs
(it then finishes normally, within its iteration limit) and delivers the signal to the handler
that was in force as soon as the call returns.
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["deferred_signals"]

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
