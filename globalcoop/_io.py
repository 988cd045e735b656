"""Writing files so that a crash or a full disk never leaves half of one (temporary file, fsync, rename), and names
made safe as parts of file names."""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write", "file_part", "remove_stale_temporaries"]


def file_part(name: str) -> str:
    """A name as part of a file name: letters, digits, ``.``, ``_`` and ``-`` kept, the rest ``_``."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``; on a clean exit it is fsynced and renamed onto ``path``.

    On an exception the temporary file is removed and ``path`` is left as it
    was, so a reader sees either the old file or the whole new one.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
    return Path(path)


def remove_stale_temporaries(directory: str | Path, older_than: float = 600.0) -> int:
    """Remove the temporary files :func:`atomic_path` left in ``directory`` when its writer was killed.

    Only ``.<name>.<random>.tmp`` files older than ``older_than`` seconds go
    (a live writer's file is younger). Returns how many were removed.
    """
    import time

    now, gone = time.time(), 0
    for p in Path(directory).glob(".*.tmp"):
        try:
            if p.is_file() and now - p.stat().st_mtime > older_than:
                p.unlink()
                gone += 1
        except OSError:  # gone already, or not ours to remove: leave it
            continue
    return gone
