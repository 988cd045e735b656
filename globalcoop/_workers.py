"""loky's worker pools that die with the process that started them.

loky keeps idle workers for reuse (300 s by default), and a worker whose
parent was killed (SIGKILL, SIGTERM without a handler) goes on with what was
dispatched to it. Every pool globalcoop starts watches its coordinator from
each worker's first instruction and exits within half a second of its death.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from typing import Any

import joblib

__all__ = ["LOKY_IDLE_TIMEOUT", "loky_parallel", "watch_coordinator"]

#: Seconds an idle loky worker waits for work before it exits (loky's default is 300).
LOKY_IDLE_TIMEOUT = 10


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
