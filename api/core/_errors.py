"""Domain errors of the application layer (mapped to HTTP in ``api.http._handlers``)."""

from __future__ import annotations

import re


class StoreError(Exception):
    """Base class of the trial store's errors."""


class NotFound(StoreError, KeyError):
    """An id (trial, track or fit version, job, key) that does not exist."""

    def __str__(self) -> str:  # KeyError quotes its argument; keep it readable
        return str(self.args[0]) if self.args else "not found"


class Conflict(StoreError):
    """A write that conflicts with the current state (e.g. a second recording)."""


class InvalidInput(StoreError, ValueError):
    """A value the store or pipeline cannot accept (bad frames, unreadable file)."""


class PayloadTooLarge(StoreError):
    """An upload larger than the configured limit."""


class UnsupportedMediaType(StoreError):
    """An upload whose Content-Type is not one of the supported recording types."""


class InsufficientStorage(StoreError):
    """A write the data directory's disk has no room for (ENOSPC, quota, SQLite full)."""


class TooManyJobs(StoreError):
    """A job submission over the queue limit; retry after ``retry_after_s`` seconds."""

    def __init__(self, message: str, retry_after_s: int = 5) -> None:
        super().__init__(message)
        self.retry_after_s = int(retry_after_s)


class DataDirBusy(StoreError):
    """Another impactlab server holds the data directory's lock (``server.lock``)."""

    def __init__(self, message: str, pid: int | None = None) -> None:
        super().__init__(message)
        self.pid = pid


_ABSOLUTE_PATH = re.compile(r"(?<![\w.:/~>-])/(?!api/)(?:[^\s'\"/:,;()]+/)+[^\s'\"/:,;()]*")
_TEMP_PID = re.compile(r"\.tmp-\d+-")
_PID = re.compile(r"\b(pid|process) \d+\b", re.IGNORECASE)


def public_message(text: str, *roots: str) -> str:
    """``text`` fit for a client: no absolute paths, no process ids.

    ``roots`` (the data directory, ...) are replaced by ``<data>``-style
    placeholders first; any other absolute path by its last component.
    """
    for index, root in enumerate(root for root in roots if root):
        text = text.replace(str(root), "<data>" if index == 0 else "<dir>")
    text = _ABSOLUTE_PATH.sub(lambda match: "<path>/" + match.group(0).rstrip("/").rsplit("/", 1)[-1],
                              text)
    text = _TEMP_PID.sub(".tmp-", text)
    return _PID.sub(lambda match: match.group(1) + " <n>", text)


__all__ = [
    "Conflict",
    "DataDirBusy",
    "InsufficientStorage",
    "InvalidInput",
    "NotFound",
    "PayloadTooLarge",
    "StoreError",
    "TooManyJobs",
    "UnsupportedMediaType",
    "public_message",
]
