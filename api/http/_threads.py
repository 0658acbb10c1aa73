"""Thread limits per kind of work: at most N worker threads at once, per event loop.

CPU-bound or contended work (a listing's SQL statement, a prediction's ODE)
in many threads at once only trades the GIL and the index back and forth;
a limit keeps the other requests waiting in the event loop instead.
"""

from __future__ import annotations

import asyncio
import weakref

import anyio


class ThreadLimit:
    """A ``CapacityLimiter`` of ``tokens`` for each running event loop (made on first use)."""

    def __init__(self, tokens: int) -> None:
        if int(tokens) < 1:
            raise ValueError(f"`tokens` must be >= 1, got {tokens!r}")
        self.tokens = int(tokens)
        self._per_loop: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def limiter(self) -> anyio.CapacityLimiter:
        """The running event loop's limiter."""
        loop = asyncio.get_running_loop()
        limiter = self._per_loop.get(loop)
        if limiter is None:
            limiter = self._per_loop[loop] = anyio.CapacityLimiter(self.tokens)
        return limiter
