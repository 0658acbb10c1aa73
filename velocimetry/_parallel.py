"""Independent chunks of work on a small pool of threads (numpy and cv2 release the GIL)."""

from __future__ import annotations

import contextlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor

from threadpoolctl import ThreadpoolController

_LOCK = threading.Lock()
_POOL: list = []
_CONTROLLER: list = []


def workers() -> int:
    """Threads used: the CPUs this process may run on, at most 4."""
    try:
        count = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        count = os.cpu_count() or 1
    return max(1, min(4, count))


def _pool():
    with _LOCK:
        if not _POOL:
            _POOL.append(ThreadPoolExecutor(max_workers=workers(), thread_name_prefix="velocimetry"))
        return _POOL[0]


def parallel_map(function, items) -> list:
    """``[function(item) for item in items]``, the items run on the pool when there are several.

    The calls must be independent (each writes its own slice of the outputs).
    Called from a pool thread, or with one worker, it runs in the calling thread.
    """
    items = list(items)
    if len(items) < 2 or workers() < 2 or threading.current_thread().name.startswith("velocimetry"):
        return [function(item) for item in items]
    return list(_pool().map(function, items))


class _Done:
    """A result computed at once (the ``concurrent.futures.Future`` interface that ``background`` uses)."""

    def __init__(self, function, *args):
        self._value = function(*args)

    def result(self):
        return self._value


def background(function, *args, here: bool = False):
    """Start ``function(*args)`` on the pool and return its future (``.result()`` waits for it).

    For independent work that would otherwise wait its turn on the calling thread: it runs on the
    second core meanwhile. With one worker, from a pool thread, or ``here``, it runs at once.
    """
    if here or workers() < 2 or threading.current_thread().name.startswith("velocimetry"):
        return _Done(function, *args)
    return _pool().submit(function, *args)


@contextlib.contextmanager
def one_blas_thread():
    """Run the block with BLAS (OpenBLAS, MKL, ...) on one thread, then restore its threads.

    ``track`` parallelises its own chunks on the pool above; a threaded BLAS
    under it oversubscribes the cores on small products (steel-40cm, 2,000
    frames, 2 cores at a load of 3: fast 123-177 ms wall and 128-140 ms
    CPU with OpenBLAS's default threads, 80-84 ms and 79-83 ms with one;
    accurate 283-287 ms against 171-204 ms). The limit is process-wide
    while the block runs. The libraries are found once per process (a
    ``ThreadpoolController``: finding them reads the process's loaded
    libraries, ~1.5 ms, 3 % of a 1,000-frame fast track); a BLAS first
    loaded after the first call is not limited.
    """
    with _LOCK:
        if not _CONTROLLER:
            _CONTROLLER.append(ThreadpoolController())
        controller = _CONTROLLER[0]
    with controller.limit(limits=1, user_api="blas"):
        yield
