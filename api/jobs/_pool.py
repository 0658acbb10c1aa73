"""The one process-pool recipe of the application layer."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor


BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread(environ=None) -> None:
    """One BLAS thread in the processes spawned from now on, unless the user chose otherwise.

    A spawned worker imports numpy afresh from this environment. It runs
    ``track``, which has its own small thread pool, and the fits; a
    threaded BLAS on top oversubscribes the cores on small products
    (``stripe_pitch_px`` took 23-80 ms instead of 2 ms while other work ran;
    ``impactlab demo`` used 77 CPU-s with OpenBLAS's default threads and 68
    with one). A variable already set (``environ``, default ``os.environ``)
    is kept. This process's own BLAS, already loaded, is not changed.
    """
    environ = os.environ if environ is None else environ
    for name in BLAS_THREAD_VARIABLES:
        environ.setdefault(name, "1")


def spawn_pool(n_workers: int, niceness: int = 0) -> ProcessPoolExecutor:
    """A pool of ``n_workers`` fresh ("spawn") processes, ``niceness`` below this one.

    Spawned, not forked: a worker never inherits the parent's threads, open
    SQLite connections or locks (forking a threaded server can deadlock), and
    it imports the pipeline itself, so the parent stays light. ``niceness``
    (0-19, POSIX ``nice``) lowers the workers' CPU priority: the server's
    job workers run at 10, so that requests are answered first and jobs take
    the CPU that is left (on 2 cores a busy worker otherwise halves the rate
    at which submissions are accepted: bench_api.py). The workers get one
    BLAS thread each (:func:`one_blas_thread`).
    """
    if not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"`n_workers` must be an integer >= 1, got {n_workers!r}")
    if isinstance(niceness, bool) or not isinstance(niceness, int) or not 0 <= niceness <= 19:
        raise ValueError(f"`niceness` must be an integer from 0 to 19, got {niceness!r}")
    one_blas_thread()  # the workers are spawned at the first submissions, from os.environ
    return ProcessPoolExecutor(max_workers=n_workers,
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=_lower_priority if niceness else None,
                               initargs=(niceness,) if niceness else ())


def _lower_priority(niceness: int) -> None:
    """Worker initializer: run ``niceness`` below the parent (where the OS has nice)."""
    if hasattr(os, "nice"):
        os.nice(niceness)
