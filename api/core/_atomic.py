"""Crash-safe file writes: temporary name in the same directory, fsync, rename.

A crash at any point leaves either no file or the complete file under its
final name; temporaries are hidden (``.tmp-<pid>-<token>-<name>``) and removed
by :func:`remove_stale_temporaries` once their writer process is gone.
"""

from __future__ import annotations

import json
import os
import re
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ._errors import Conflict

TEMP_PREFIX = ".tmp-"
_TEMP_RE = re.compile(r"\.tmp-(\d+)-[0-9a-f]+-")


def fsync_path(path: Path) -> None:
    """Flush a file's (or directory's) data to disk."""
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) if path.is_dir() else os.O_RDONLY
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temporary_name(final: Path) -> Path:
    """A hidden temporary path next to ``final``, tagged with this process id."""
    return final.with_name(f"{TEMP_PREFIX}{os.getpid()}-{secrets.token_hex(6)}-{final.name}")


@contextmanager
def atomic_path(final: Path, *, exclusive: bool = True) -> Iterator[Path]:
    """Yield a temporary path; on success publish it as ``final`` atomically.

    Parameters
    ----------
    final : Path
        Where the complete file appears.
    exclusive : bool
        If True (default) never replace an existing ``final``: a hard link
        publishes the file and :class:`Conflict` is raised if it exists.
    """
    tmp = temporary_name(final)
    try:
        yield tmp
        fsync_path(tmp)
        if exclusive:
            try:
                os.link(tmp, final)
            except FileExistsError:
                raise Conflict(f"{final.name} already exists") from None
            os.unlink(tmp)
        else:
            os.replace(tmp, final)
        fsync_path(final.parent)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json_atomic(final: Path, payload: object, *, exclusive: bool = True) -> None:
    """Write ``payload`` as strict JSON (no NaN/inf) to ``final`` atomically."""
    text = json.dumps(payload, allow_nan=False, indent=1, sort_keys=True)
    with atomic_path(final, exclusive=exclusive) as tmp:
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(root: Path) -> list[Path]:
    """Delete temporaries under ``root`` whose writer process no longer runs.

    Also catches a writer's own temporaries derived from ours (for example
    ``..tmp-<pid>-<token>-recording.h5.<x>.tmp`` made by ``Recording.save``).
    """
    removed = []
    for path in root.rglob(f"*{TEMP_PREFIX}*"):
        match = _TEMP_RE.search(path.name)
        if match is None or path.is_dir():
            continue
        if int(match.group(1)) != os.getpid() and not _pid_alive(int(match.group(1))):
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed
