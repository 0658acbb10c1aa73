"""The one process-pool recipe of the application layer."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor


def spawn_pool(n_workers: int, niceness: int = 0) -> ProcessPoolExecutor:
    """A pool of ``n_workers`` fresh ("spawn") processes, ``niceness`` below this one.

    Spawned, not forked: a worker never inherits the parent's threads, open
    SQLite connections or locks (forking a threaded server can deadlock), and
    it imports the pipeline itself, so the parent stays light. ``niceness``
    (0-19, POSIX ``nice``) lowers the workers' CPU priority: the server's
    job workers run at 10, so that requests are answered first and jobs take
    the CPU that is left (on 2 cores a busy worker otherwise halves the rate
    at which submissions are accepted: bench_api.py).
    """
    if not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"`n_workers` must be an integer >= 1, got {n_workers!r}")
    if isinstance(niceness, bool) or not isinstance(niceness, int) or not 0 <= niceness <= 19:
        raise ValueError(f"`niceness` must be an integer from 0 to 19, got {niceness!r}")
    return ProcessPoolExecutor(max_workers=n_workers,
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=_lower_priority if niceness else None,
                               initargs=(niceness,) if niceness else ())


def _lower_priority(niceness: int) -> None:
    """Worker initializer: run ``niceness`` below the parent (where the OS has nice)."""
    if hasattr(os, "nice"):
        os.nice(niceness)
