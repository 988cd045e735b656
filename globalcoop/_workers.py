"""loky's worker pools that die with the process that started them.

loky keeps idle workers for reuse (300 s by default), and a worker whose
parent was killed (SIGKILL, SIGTERM without a handler) goes on with what was
dispatched to it. Every pool globalcoop starts watches its coordinator from
each worker's first instruction and exits within half a second of its death.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import joblib
from threadpoolctl import ThreadpoolController

__all__ = ["LOKY_IDLE_TIMEOUT", "loky_parallel", "one_blas_thread", "watch_coordinator"]

#: Seconds an idle loky worker waits for work before it exits (loky's default is 300).
LOKY_IDLE_TIMEOUT = 10


@functools.cache
def _controller() -> ThreadpoolController:
    # made once (threadpoolctl's own limits look the libraries up each time: 1.5 ms a run); the BLAS of
    # numpy and scipy, which globalcoop imports first, are loaded by the first run
    return ThreadpoolController()


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Within the block, BLAS and OpenMP run on one thread, as in the experiment runner's runs.

    A run's numbers must not depend on the machine's core count:
    OpenBLAS's threaded kernels sum in another order with another thread
    count, and SLSQP's steps (its least-squares subproblems are BLAS calls)
    then differ in the last bits, which a long run turns into another
    result. Parallel work is the workers' (``n_jobs``), not BLAS's.
    """
    with _controller().limit(limits=1):
        yield


def watch_coordinator(coordinator: int) -> None:
    """loky's worker initializer: exit as soon as the coordinator that started the worker is gone.

    A worker's parent is the coordinator; when the coordinator dies (SIGKILL
    included) the worker is re-parented, which a daemon thread notices
    within half a second. A worker that finishes starting up after its
    coordinator died exits at once.
    """
    if os.getppid() != coordinator:
        os._exit(1)

    def watch():
        while os.getppid() == coordinator:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="globalcoop-watchdog", daemon=True).start()


def _watch_then(coordinator: int, init: Callable[..., Any], args: tuple) -> None:
    watch_coordinator(coordinator)
    init(*args)


def loky_parallel(
    n_jobs: int, *, initializer: Callable[..., Any] | None = None, initargs: tuple = (), **kwargs: Any
) -> joblib.Parallel:
    """A ``joblib.Parallel`` on loky whose workers watch this process and idle out after :data:`LOKY_IDLE_TIMEOUT`.

    ``initializer(*initargs)`` runs in each worker after the watch starts;
    other keywords go to ``joblib.Parallel``.
    """
    me = os.getpid()
    init, args = (watch_coordinator, (me,)) if initializer is None else (_watch_then, (me, initializer, initargs))
    return joblib.Parallel(
        n_jobs=n_jobs, backend="loky", idle_worker_timeout=LOKY_IDLE_TIMEOUT, initializer=init, initargs=args, **kwargs
    )
