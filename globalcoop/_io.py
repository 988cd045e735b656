"""Writing files so that a crash or a full disk never leaves half of one (temporary file, fsync, rename), and names
made safe as parts of file names."""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write", "file_part", "follow_umask", "remove_stale_temporaries"]


def file_part(name: str) -> str:
    """A name as part of a file name: letters, digits, ``.``, ``_`` and ``-`` kept, the rest ``_``.

    Where a character had to be replaced, 6 hex digits of the name's SHA-256
    follow, so that two names never share a file (``a:b`` and ``a_b``).

    Examples
    --------
    >>> file_part("case1"), file_part("pymoo:ackley")
    ('case1', 'pymoo_ackley-965c7a')
    """
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", name)[:120]
    if safe == name:
        return safe
    return f"{safe}-{hashlib.sha256(name.encode('utf-8')).hexdigest()[:6]}"


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``; on a clean exit it is fsynced and renamed onto ``path``.

    On an exception the temporary file is removed and ``path`` is left as it
    was, so a reader sees either the old file or the whole new one.
    """
    path = Path(path)
    # the writer's pid in the name: a later writer removes what a killed one left (remove_stale_temporaries)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600: the file follows the umask, as open() would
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


def follow_umask(root: str | Path, recursive: bool = True) -> None:
    """Give ``root`` (and what lies under it) the caller's umask where a library made them private (0700, 0600).

    cocoex's observer makes its folders and files for the owner alone; under
    ``umask 002`` a shared group folder could then not be read by the group.
    """
    mask = _umask()
    for path in [Path(root), *(Path(root).rglob("*") if recursive else ())]:
        try:
            st = path.lstat()
        except OSError:
            continue
        if path.is_symlink():
            continue
        mode = st.st_mode & 0o777
        if path.is_dir() and mode == 0o700:
            os.chmod(path, 0o777 & ~mask)
        elif path.is_file() and mode == 0o600:
            os.chmod(path, 0o666 & ~mask)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def remove_stale_temporaries(directory: str | Path, older_than: float = 600.0) -> int:
    """Remove the temporary files :func:`atomic_path` left in ``directory`` when its writer was killed.

    A ``.<name>.<pid>.<random>.tmp`` file goes when no process ``pid`` is
    alive any more; one without a pid (an older writer's) when older than
    ``older_than`` seconds. Returns how many were removed.
    """
    import time

    now, gone = time.time(), 0
    for p in Path(directory).glob(".*.tmp"):
        m = re.fullmatch(r"\..+\.(\d+)\.[^.]+\.tmp", p.name)
        try:
            dead = not _alive(int(m.group(1))) if m else now - p.stat().st_mtime > older_than
            if p.is_file() and dead:
                p.unlink()
                gone += 1
        except OSError:  # gone already, or not ours to remove: leave it
            continue
    return gone


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True
