"""Where independent jobs run: inline (``workers <= 1``), local processes, or a Dask cluster.

The recorder and the closed loop submit pure functions to :func:`executor`
(``with executor(scheduler=None, workers=2) as pool: pool.submit(fn, job)``), so results never
depend on where a job ran; a ``scheduler`` address (``tcp://host:8786``) needs the ``dask`` extra.
Local workers die with their parent (``PR_SET_PDEATHSIG``, and a watcher thread), ignore Ctrl-C,
and are killed when the parent leaves the pool on an exception.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from urllib.parse import urlsplit

from tawm_data.common.errors import UserError

CONNECT_TIMEOUT_S = 5.0  # a scheduler that does not answer in this long is reported unreachable
_PR_SET_PDEATHSIG = 1

__all__ = ["InlineExecutor", "executor"]


class InlineExecutor(Executor):
    """Runs each job at submission, in this process; its future is already done."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        fut: Future = Future()
        fut.set_result(fn(*args, **kwargs))
        return fut


def check_workers(workers: int, flag: str = "--workers") -> None:
    """Refuse a negative worker count (0 means one per CPU core where the caller allows it)."""
    if workers < 0:
        raise UserError(f"{flag} must be >= 0 (got {workers}): give a number of worker processes")


def check_scheduler(address: str) -> None:
    """Refuse, within CONNECT_TIMEOUT_S, a scheduler address that nothing answers at (writes nothing)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise UserError("--scheduler needs Dask: pip install 'tawm[dask]'") from None
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls"):
        return  # inproc://, ucx://, ...: no socket to probe; Client's own timeout applies
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise UserError(f"--scheduler {address!r} is not an address like tcp://HOST:8786")
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise UserError(f"no Dask scheduler answers at {address} ({err.strerror or type(err).__name__}): "
                        "start one (dask scheduler) or drop --scheduler") from None


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:  # re-parented: the parent is gone
            os._exit(1)
        time.sleep(0.5)


def _worker_init(parent: int) -> None:
    """Runs first in every local worker: end with the parent, leave Ctrl-C to it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker would inherit the CLI's handler
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the line above took effect
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


@contextlib.contextmanager
def _process_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init, initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        # Do not wait for running jobs (an episode can take a minute): stop the workers now.
        for proc in list(getattr(pool, "_processes", {}).values()):  # private, but stable since 3.8
            proc.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


@contextlib.contextmanager
def executor(scheduler: str | None, workers: int) -> Iterator[Executor]:
    """An executor for ``workers`` local processes, or for the Dask cluster at ``scheduler``."""
    check_workers(workers)
    if scheduler:
        check_scheduler(scheduler)
        from distributed import Client

        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except OSError as err:  # answered the port but is not a Dask scheduler, or timed out
            raise UserError(f"cannot connect to the Dask scheduler at {scheduler} ({err}); "
                            "check the address or drop --scheduler") from None
        with client:
            yield client.get_executor()
    elif workers <= 1:
        yield InlineExecutor()
    else:
        with _process_pool(workers) as pool:
            yield pool
