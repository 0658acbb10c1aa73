"""The one process-pool recipe of the application layer."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

WORKER_NICENESS = 10
"""How much lower than the server's a worker process's CPU priority is (``os.nice``):
on a busy machine the service's answers come before batch work."""


def _lower_priority() -> None:
    """A worker's initializer: lower its CPU priority by ``WORKER_NICENESS``."""
    try:
        os.nice(WORKER_NICENESS)
    except (AttributeError, OSError):  # no nice() here: the same priority as the server
        pass


def spawn_pool(n_workers: int) -> ProcessPoolExecutor:
    """A pool of ``n_workers`` fresh ("spawn") processes, at a lower CPU priority.

    Spawned, not forked: a worker never inherits the parent's threads, open
    SQLite connections or locks (forking a threaded server can deadlock), and
    it imports the pipeline itself, so the parent stays light. Workers run
    ``WORKER_NICENESS`` below the server, so that jobs (tracking, fits) use
    the CPU the service's requests leave.
    """
    if not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"`n_workers` must be an integer >= 1, got {n_workers!r}")
    return ProcessPoolExecutor(max_workers=n_workers,
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=_lower_priority)
