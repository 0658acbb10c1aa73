"""The process-pool recipe: spawned workers, optionally at a lower CPU priority."""

from __future__ import annotations

import os

import pytest

from api.jobs import BLAS_THREAD_VARIABLES, one_blas_thread, spawn_pool


def test_workers_run_niceness_below_the_parent():
    with spawn_pool(1, niceness=7) as pool:
        worker_nice = pool.submit(os.nice, 0).result(timeout=120)
    assert worker_nice == min(19, os.nice(0) + 7)


def test_without_niceness_workers_run_as_the_parent():
    with spawn_pool(1) as pool:
        assert pool.submit(os.nice, 0).result(timeout=120) == os.nice(0)


@pytest.mark.parametrize("workers, niceness, message", [
    (0, 0, "`n_workers` must be an integer >= 1, got 0"),
    (1, 20, "`niceness` must be an integer from 0 to 19, got 20"),
    (1, -1, "`niceness` must be an integer from 0 to 19, got -1"),
    (1, True, "`niceness` must be an integer from 0 to 19, got True"),
])
def test_bad_pool_arguments_are_named(workers, niceness, message):
    with pytest.raises(ValueError, match=message):
        spawn_pool(workers, niceness)


def test_one_blas_thread_keeps_a_value_the_user_set():
    environ = {"OMP_NUM_THREADS": "4", "PATH": "/bin"}
    one_blas_thread(environ)
    assert environ == {"PATH": "/bin", "OMP_NUM_THREADS": "4",
                       **{name: "1" for name in BLAS_THREAD_VARIABLES if name != "OMP_NUM_THREADS"}}


def test_pool_workers_get_one_blas_thread_unless_the_user_chose(monkeypatch):
    """The demo's, the joint fits' and reprocess's workers (and the server's job workers,
    the runner calls it before each spawn: test_runner) import numpy with one BLAS thread: track has its own thread pool."""
    for name in BLAS_THREAD_VARIABLES:
        monkeypatch.setenv(name, "unset")  # so that the test's end restores the environment
        monkeypatch.delenv(name)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    with spawn_pool(1) as pool:
        seen = list(pool.map(os.getenv, ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"),
                             timeout=120))
    assert seen == ["1", "1", "3"]
