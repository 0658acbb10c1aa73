"""Jobs on a Dask cluster (job_executor "dask"): an in-process LocalCluster whose worker
threads share this process, so the job kinds can be replaced here."""

from __future__ import annotations

import threading
import time

import pytest

from api.core import Settings
from api.jobs import JobRunner

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def scheduler():
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        yield cluster.scheduler_address


@pytest.fixture
def dask_settings(store, scheduler):
    return Settings(data_dir=store.data_dir, job_executor="dask", job_scheduler=scheduler,
                    job_workers=2, max_queued_jobs=100, max_queued_jobs_per_key=100)


def _statuses(store) -> dict[str, tuple]:
    with store.connect() as conn:
        return {r[0]: (r[1], r[2], r[3]) for r in conn.execute(
            "SELECT job_id, status, worker, error FROM jobs")}


def test_dask_needs_a_scheduler_address(store):
    with pytest.raises(ValueError, match="job_executor 'dask' needs job_scheduler"):
        Settings(data_dir=store.data_dir, job_executor="dask")
    settings = Settings.from_env({"IMPACTLAB_DATA_DIR": str(store.data_dir),
                                  "IMPACTLAB_JOB_EXECUTOR": "dask",
                                  "IMPACTLAB_JOB_SCHEDULER": "tcp://10.0.0.5:8786"})
    assert (settings.job_executor, settings.job_scheduler) == ("dask", "tcp://10.0.0.5:8786")


def test_jobs_run_as_tasks_on_the_cluster(store, dask_settings, monkeypatch):
    """Six jobs, two tasks at most: every job succeeds once, claimed by a task of this runner."""
    from api.jobs import _kinds

    ran, lock = [], threading.Lock()

    def quick(store, job_id, trial_id, params, progress):
        with lock:
            ran.append(job_id)
        return f"/api/v1/done/{params['i']}"

    monkeypatch.setitem(_kinds.KINDS, "fit", quick)
    runner = JobRunner(store, dask_settings)
    try:
        ids = [runner.submit("fit", None, {"i": i})["job_id"] for i in range(6)]
        done = [runner.wait(job_id, timeout_s=60) for job_id in ids]
    finally:
        runner.shutdown()
    assert [job["status"] for job in done] == ["succeeded"] * 6
    assert [job["result_url"] for job in done] == [f"/api/v1/done/{i}" for i in range(6)]
    assert sorted(ran) == sorted(ids)  # each once
    workers = {worker for _, worker, _ in _statuses(store).values()}
    assert all(worker.startswith("impactlab-jobs-") for worker in workers)
    assert len(workers) <= 6


def test_a_failing_task_fails_its_own_job_and_the_queue_goes_on(store, dask_settings,
                                                                monkeypatch):
    """A task that dies with a job claimed fails that job "worker died"; the others run."""
    from api.jobs import _dask, _kinds

    monkeypatch.setitem(_kinds.KINDS, "fit", lambda store, job_id, trial_id, params, progress:
                        "/api/v1/done")
    real_work = _dask._work

    def dying(store, row, timeout_s):
        if row["params"] == '{"unlucky": true}':
            raise RuntimeError("the Dask worker went away")
        real_work(store, row, timeout_s)

    monkeypatch.setattr(_dask, "_work", dying)
    runner = JobRunner(store, dask_settings.model_copy(update={"job_workers": 1}))
    try:
        unlucky = runner.submit("fit", None, {"unlucky": True})["job_id"]
        others = [runner.submit("fit", None, {"i": i})["job_id"] for i in range(3)]
        died = runner.wait(unlucky, timeout_s=60)
        rest = [runner.wait(job_id, timeout_s=60) for job_id in others]
    finally:
        runner.shutdown()
    assert died["status"] == "failed" and died["error"].startswith("worker died: RuntimeError")
    assert [job["status"] for job in rest] == ["succeeded"] * 3


def test_a_server_going_down_puts_the_tasks_jobs_back_in_the_queue(store, dask_settings,
                                                                    monkeypatch):
    """shutdown(wait=False): the running job is queued again, its task stops at the job's
    next progress report and claims nothing more."""
    from api.jobs import _kinds

    started, release = [], threading.Event()

    def slow(store, job_id, trial_id, params, progress):
        started.append(job_id)
        while not release.is_set():
            time.sleep(0.05)
            progress(0.5)
        return "/api/v1/done"

    monkeypatch.setitem(_kinds.KINDS, "fit", slow)
    runner = JobRunner(store, dask_settings.model_copy(update={"job_workers": 1}))
    first = runner.submit("fit", None, {})["job_id"]
    second = runner.submit("fit", None, {})["job_id"]
    deadline = time.monotonic() + 60
    while not started:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    runner.shutdown(wait=False)
    time.sleep(0.6)  # a few progress reports: the task sees its job queued and stops
    release.set()
    time.sleep(0.3)
    statuses = _statuses(store)
    assert statuses[first][0] == "queued" and statuses[first][1] is None
    assert statuses[second][0] == "queued"
    assert started == [first]
