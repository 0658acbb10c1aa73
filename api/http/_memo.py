"""Answers kept by what they are a function of: a bounded, thread-safe LRU of bytes.

The HTTP layer keeps the encoded JSON of answers that are pure functions of
a key it can read cheaply (an index row's values, a track's identity and the
fits that place its origin, the catalogue file's state): a repeated read is
then a look-up instead of a file read, a validation and an encoding. The key
must hold everything the answer depends on; nothing is ever invalidated by
hand, an entry whose key no longer occurs is simply never asked for again and
falls out. Bounded by entries and by the bytes kept.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable


class AnswerMemo:
    """A least-recently-used map key -> bytes, bounded by ``max_entries`` and ``max_bytes``.

    Parameters
    ----------
    max_entries : int
        Most entries kept (>= 1).
    max_bytes : int
        Most bytes of values kept (>= 1); a value larger than that is
        computed and returned but not kept.
    """

    def __init__(self, max_entries: int, max_bytes: int) -> None:
        if int(max_entries) < 1 or int(max_bytes) < 1:
            raise ValueError("`max_entries` and `max_bytes` must be >= 1")
        self.max_entries, self.max_bytes = int(max_entries), int(max_bytes)
        self._entries: OrderedDict[Hashable, bytes] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def nbytes(self) -> int:
        """Bytes of values kept now."""
        return self._bytes

    def get(self, key: Hashable, compute: Callable[[], bytes]) -> bytes:
        """The value kept for ``key``, else ``compute()`` (kept if it fits)."""
        with self._lock:
            value = self._entries.get(key)
            if value is not None:
                self._entries.move_to_end(key)
                return value
        value = compute()  # outside the lock: other readers go on meanwhile
        if len(value) > self.max_bytes:
            return value
        with self._lock:
            previous = self._entries.pop(key, None)
            if previous is not None:
                self._bytes -= len(previous)
            self._entries[key] = value
            self._bytes += len(value)
            while len(self._entries) > self.max_entries or self._bytes > self.max_bytes:
                _, dropped = self._entries.popitem(last=False)
                self._bytes -= len(dropped)
        return value

    def clear(self) -> None:
        """Forget everything kept."""
        with self._lock:
            self._entries.clear()
            self._bytes = 0
