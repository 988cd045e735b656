"""The gradient kernels compiled on the machine's other core while the first evaluation compiles.

From an empty numba cache the first evaluation compiles the forward kernels
(about 10 s) and the first gradient then the adjoint's (about 10 s more).
Numba compiles under one lock per process, so a thread cannot share the
work, but a second process can: when the first compiled evaluator of a
process finds the gradient kernels missing from the cache, it starts one
background interpreter that compiles them into the same cache (and does
nothing else), and the process's first gradient waits for it, then loads
them from the cache. ``GLOBALCOOP_BACKGROUND_COMPILE=0`` turns this off.

A lock file beside the cache keeps the other processes of the machine (a
joblib pool starting at once) from starting one each; a process that did
not start the compilation never waits on it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

#: The environment variable that turns the background compilation off ("0").
SWITCH = "GLOBALCOOP_BACKGROUND_COMPILE"
#: A lock older than this [s] is a crashed compilation's, and is taken over.
STALE_S = 600.0
#: The longest a first gradient waits for the background compilation [s], then compiles itself.
WAIT_S = 180.0
LOCK_NAME = "globalcoop-gradients.compiling"

_child: subprocess.Popen | None = None


def start(folder: Path, cached: bool) -> bool:
    """Start compiling the gradient kernels in a background interpreter, unless ``cached`` or already under way.

    ``folder`` is numba's cache folder for the kernels. Returns whether a
    compilation was started (at most once a process).
    """
    global _child
    if cached or _child is not None or os.environ.get(SWITCH, "1") == "0":
        return False
    lock = folder / LOCK_NAME
    try:
        if lock.exists() and time.time() - lock.stat().st_mtime > STALE_S:
            lock.unlink(missing_ok=True)
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except OSError:  # under way in another process, or a cache folder this process cannot write
        return False
    os.close(fd)
    root = str(Path(__file__).resolve().parents[2])  # the tree this process imports globalcoop from
    env = {**os.environ, SWITCH: "0", "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
    code = f"from globalcoop.robots.compiling import compile_gradient_kernels; compile_gradient_kernels({str(lock)!r})"
    try:
        _child = subprocess.Popen(
            [sys.executable, "-c", code],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
    except OSError:
        lock.unlink(missing_ok=True)
        return False
    return True


def wait(timeout: float = WAIT_S) -> None:
    """Wait (at most ``timeout`` s) for the compilation this process started, if it is still running."""
    if _child is not None and _child.poll() is None:
        try:
            _child.wait(timeout)
        except subprocess.TimeoutExpired:
            pass


def compile_gradient_kernels(lock: str | None = None) -> None:
    """Compile (or load) the adjoint's kernels for the signatures every gradient call uses, then drop ``lock``.

    The background interpreter's whole work: the kernels alone, from case1's
    arrays, without a forward evaluation (the parent is compiling those).
    """
    import numpy as np

    from .. import _kernel
    from .scenario import get_scenario

    try:
        sc = get_scenario("case1")
        arrays = _kernel.scenario_arrays(sc)
        n, m = sc.n_robots, sc.n_segments
        for repair in (False, True):
            free = m - 1 if repair else m
            x = np.array(sc.initial_guess("straight")[: 2 * n * free], dtype=float)  # writable, as _writable gives
            _, _, U, pos, dpos, dlast, _, _ = _kernel.gradient_row(x, *arrays, repair)
            cols = _kernel.decision_columns(n, free)
            _kernel.smooth_constraints_row(U, pos, dpos, dlast, cols, arrays[3], repair)
    finally:
        if lock is not None:
            Path(lock).unlink(missing_ok=True)
