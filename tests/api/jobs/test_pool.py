"""The process-pool recipe: spawned workers, optionally at a lower CPU priority."""

from __future__ import annotations

import os

import pytest

from api.jobs import spawn_pool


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
