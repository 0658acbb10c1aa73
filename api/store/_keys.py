"""API keys: random tokens stored as SHA-256 hashes, with scope read or write.

A key is shown once, when made (``impactlab keys create --scope write``). The
index keeps only ``sha256(token)``: the tokens carry 256 bits of randomness,
so a fast hash is enough (no dictionary to attack).
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass

from api.core import NotFound

from ._store import TrialStore, utc_now

SCOPES = ("read", "write")
KEY_PREFIX = "ilk_"


@dataclass(frozen=True)
class Principal:
    """Who is calling: a key's id and scope, or the open mode."""

    key_id: str | None
    scope: str


def _hash(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def create_key(store: TrialStore, scope: str, label: str | None = None) -> tuple[str, str]:
    """Make a new key; return ``(key_id, token)``. Only the hash is stored."""
    if scope not in SCOPES:
        raise ValueError(f"`scope` must be one of {SCOPES}, got {scope!r}")
    key_id = secrets.token_hex(4)
    token = KEY_PREFIX + secrets.token_urlsafe(32)
    with store.transaction() as conn:
        conn.execute(
            "INSERT INTO api_keys (key_id, key_hash, scope, label, created) VALUES (?, ?, ?, ?, ?)",
            (key_id, _hash(token), scope, label, utc_now()),
        )
    return key_id, token


def list_keys(store: TrialStore) -> list[dict]:
    """The stored keys (id, scope, label, created), never the tokens."""
    with store.connect() as conn:
        rows = conn.execute(
            "SELECT key_id, scope, label, created FROM api_keys ORDER BY created").fetchall()
    return [dict(row) for row in rows]


def revoke_key(store: TrialStore, key_id: str) -> None:
    """Delete a key (:class:`NotFound` if there is none with that id)."""
    with store.transaction() as conn:
        if conn.execute("DELETE FROM api_keys WHERE key_id = ?", (key_id,)).rowcount == 0:
            raise NotFound(f"unknown key {key_id!r}")


def count_keys(store: TrialStore) -> int:
    """How many keys exist."""
    with store.connect() as conn:
        return int(conn.execute("SELECT COUNT(*) FROM api_keys").fetchone()[0])


def authenticate(store: TrialStore, token: str) -> Principal | None:
    """The key's principal, or None for an unknown token."""
    with store.connect() as conn:
        row = conn.execute(
            "SELECT key_id, scope FROM api_keys WHERE key_hash = ?", (_hash(token),)).fetchone()
    return None if row is None else Principal(key_id=row["key_id"], scope=row["scope"])
