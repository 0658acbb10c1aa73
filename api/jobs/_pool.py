"""The one process-pool recipe of the application layer."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor


def spawn_pool(n_workers: int) -> ProcessPoolExecutor:
    """A pool of ``n_workers`` fresh ("spawn") processes.

    Spawned, not forked: a worker never inherits the parent's threads, open
    SQLite connections or locks (forking a threaded server can deadlock), and
    it imports the pipeline itself, so the parent stays light.
    """
    if not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"`n_workers` must be an integer >= 1, got {n_workers!r}")
    return ProcessPoolExecutor(max_workers=n_workers,
                               mp_context=multiprocessing.get_context("spawn"))
