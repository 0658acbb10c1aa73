"""Domain errors of the application layer (mapped to HTTP in ``_app``)."""

from __future__ import annotations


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


__all__ = [
    "Conflict",
    "InvalidInput",
    "NotFound",
    "PayloadTooLarge",
    "StoreError",
    "UnsupportedMediaType",
]
