"""One server per data directory: an exclusive ``flock`` on ``<data>/server.lock``.

The lock is taken when a server first opens its store (and by ``impactlab
serve`` before it binds its port) and held for the life of the process; the
kernel drops it when the process dies, however it dies, so a crashed server
never leaves a stale lock. The file holds the holder's pid, for the message.

Within one process the lock is shared (counted): several apps of one test
process may use one directory, one after the other or together.
"""

from __future__ import annotations

import fcntl
import os
import threading
from pathlib import Path

from api.core import DataDirBusy

LOCK_NAME = "server.lock"

_held: dict[str, list] = {}  # resolved data dir -> [fd, count]
_guard = threading.Lock()


def _holder_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def acquire_server_lock(data_dir: str | os.PathLike) -> Path:
    """Take (or share, within this process) the data directory's server lock.

    Returns the lock file's path. Raises :class:`DataDirBusy` naming the
    holder's pid when another process holds it.
    """
    directory = Path(data_dir).resolve()
    key = str(directory)
    path = directory / LOCK_NAME
    with _guard:
        if key in _held:
            _held[key][1] += 1
            return path
        directory.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder_pid(fd)
            os.close(fd)
            raise DataDirBusy(f"another impactlab server is using {directory} "
                              f"(pid {pid if pid is not None else 'unknown'}); stop it or "
                              "choose another --data-dir", pid) from None
        except BaseException:
            os.close(fd)
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        _held[key] = [fd, 1]
        return path


def release_server_lock(data_dir: str | os.PathLike) -> None:
    """Give back one hold of the lock; the last one unlocks (no error if not held)."""
    key = str(Path(data_dir).resolve())
    with _guard:
        entry = _held.get(key)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] == 0:
            del _held[key]
            os.close(entry[0])  # closing the only descriptor drops the flock


def holds_server_lock(data_dir: str | os.PathLike) -> bool:
    """Whether this process holds the data directory's lock."""
    return str(Path(data_dir).resolve()) in _held
