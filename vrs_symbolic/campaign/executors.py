"""Where units of work run: a ``concurrent.futures``-style executor, chosen by one function.

- ``workers=1`` (no dask): :class:`InlineExecutor`, in this process (the same code path, serial);
- ``workers=K``: a :class:`concurrent.futures.ProcessPoolExecutor` of K spawned processes that
  ignore Ctrl-C (the parent handles it and stops cleanly);
- ``dask="local"``: a ``dask.distributed.LocalCluster`` of ``workers`` single-threaded worker
  processes on the loopback interface, through ``Client.get_executor()``;
- ``dask="tcp://HOST:PORT"``: a running dask scheduler, likewise.

Every executor has ``submit`` returning futures with ``result()``, ``cancel()`` and ``done()``,
``n_workers`` (how many calls run at once, to size the units of work by), and is a context manager that shuts down what it started. The campaign runner, ``vrs
landscape`` and the tuner's multi-start design all take one (:func:`open_executor`). Results
never depend on the executor: the units of work are fixed before they are submitted.
"""

from __future__ import annotations

import multiprocessing
import os
import warnings
from concurrent.futures import Future, ProcessPoolExecutor

from vrs_symbolic.limits import check_count, limit
from vrs_symbolic.params import ParamError

__all__ = ["InlineExecutor", "open_executor", "default_workers", "DASK_LOCAL"]

DASK_LOCAL = "local"


def default_workers() -> int:
    """One process per CPU (at least one)."""
    return max(1, os.cpu_count() or 1)


class InlineExecutor:
    """``submit`` runs the call at once, in this process."""

    n_workers = 1  # how many calls run at once: what callers size their units of work by

    def submit(self, fn, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 -- handed to the caller by result()
            future.set_exception(exc)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _ignore_interrupts() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _probe_scheduler(address: str, timeout_s: float) -> None:
    """Connect to the dask scheduler at ``address`` and ask for its identity, within ``timeout_s``.

    A port that accepts TCP but never answers (not a scheduler, or a hung one) would otherwise
    hold ``Client()`` forever.

    Raises
    ------
    ParamError
        No answer (or no connection) within ``timeout_s``; the message names the address.
    """
    import asyncio

    from distributed.comm import connect

    try:
        asyncio.get_running_loop()
        return  # called from inside an event loop (a notebook): Client's own timeout is all there is
    except RuntimeError:
        pass

    async def identity():
        comm = await connect(address, timeout=timeout_s)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(identity(), timeout_s))
    except (OSError, asyncio.TimeoutError, TimeoutError) as exc:
        raise ParamError(f"dask: no dask scheduler answered at {address!r} within {timeout_s:g} s "
                         f"(limit dask.connect_timeout_s; {type(exc).__name__}: {exc})") from None
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise ParamError(f"dask: {address!r} answered, but not as a dask scheduler (got {str(reply)[:80]!r})")


class _DaskExecutor:
    """``Client.get_executor()`` with the client (and a LocalCluster it started) closed on exit."""

    def __init__(self, address: str, workers: int):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ParamError("dask: dask.distributed is not installed (pip install 'vrs-symbolic[campaign]')") from exc
        self.cluster = None
        if address == DASK_LOCAL:
            self.cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                        host="127.0.0.1", dashboard_address=None, silence_logs=40)
            self.client = Client(self.cluster)
        else:
            if not address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
                raise ParamError(f"dask: expected 'local' or a scheduler address such as tcp://HOST:PORT, got {address!r}")
            if not address.startswith("inproc://"):
                from urllib.parse import urlsplit

                try:
                    port = urlsplit(address).port
                except ValueError:
                    port = None
                if port is None or not urlsplit(address).hostname:
                    raise ParamError(f"dask: expected a scheduler address such as tcp://HOST:PORT (PORT an integer "
                                     f"0-65535), got {address!r}")
            timeout = limit("dask.connect_timeout_s").maximum
            _probe_scheduler(address, timeout)  # Client's own timeout does not cover a peer that never answers
            self.client = Client(address, timeout=f"{timeout:g}s")
        self._executor = self.client.get_executor(pure=False)

    @property
    def n_workers(self) -> int:
        """The cluster's worker threads (a scheduler's own cluster: what it has now)."""
        return max(1, sum(self.client.nthreads().values()))

    def submit(self, fn, *args, **kwargs):
        return self._executor.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        try:
            # ClientExecutor.shutdown(wait=True) waits for every queued future: dropping the
            # queue (Ctrl-C) must not wait for it
            self._executor.shutdown(wait=wait and not cancel_futures)
        finally:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown(wait=exc[0] is None)
        return False


class _ProcessExecutor(ProcessPoolExecutor):
    @property
    def n_workers(self) -> int:
        return self._max_workers

    def __exit__(self, exc_type, exc, tb):
        self.shutdown(wait=True, cancel_futures=exc_type is not None)
        return False


def open_executor(workers: int | None = None, dask: str | None = None):
    """The executor for ``workers`` processes, or dask (``"local"`` or a scheduler address).

    Parameters
    ----------
    workers : int or None
        Processes (default :func:`default_workers`); with ``dask="local"`` the LocalCluster's
        worker count; ignored with a scheduler address (its cluster has its workers: the
        executor's ``n_workers`` says how many).
    dask : str or None
        None: local processes; ``"local"``: a LocalCluster on 127.0.0.1; ``"tcp://HOST:PORT"``.
    """
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParamError(f"workers: expected an integer >= 1, got {workers!r}")
    check_count("workers", workers, "workers")
    cpus = default_workers()
    if workers > cpus and (dask is None or str(dask) == "local"):
        # allowed (up to the workers limit), but a user asking for more than the machine has should know
        warnings.warn(f"workers: {workers} local processes on {cpus} CPUs; beyond the CPUs they add memory "
                      "(each loads its own compiled Functions), not speed", stacklevel=2)
    if dask is not None:
        return _DaskExecutor(str(dask), workers)
    if workers == 1:
        return InlineExecutor()
    # spawn, not fork: the parent holds casadi, compiler threads and matplotlib state
    return _ProcessExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                            initializer=_ignore_interrupts)
