"""Jobs: a table in the SQLite index and a process pool that works it off.

A job is inserted as ``queued``; a worker process opens the store itself,
marks it ``running``, writes its progress (0-1) to the table and ends it
``succeeded`` (with the result's URL) or ``failed`` (with the error). Jobs a
previous server left ``queued`` or ``running`` are marked failed with the
reason "interrupted by server restart" (:meth:`JobRunner.fail_interrupted`).
"""

from __future__ import annotations

import json
import logging
import secrets
import threading
import time
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool as BrokenExecutor

from api.core import NotFound, json_safe, utc_now
from api.core._errors import public_message
from api.store import ACTIVE_JOB_STATES, TrialStore

from ._kinds import KINDS
from ._pool import spawn_pool

log = logging.getLogger("impactlab.jobs")

JOB_ID_PATTERN = r"^[0-9a-f]{16}$"
INTERRUPTED = "interrupted by server restart"
_COLUMNS = ("job_id", "kind", "trial_id", "status", "progress", "created", "started",
            "finished", "result_url", "error")


def _job_dict(row) -> dict:
    return {name: row[name] for name in _COLUMNS}


def read_job(store: TrialStore, job_id: str) -> dict:
    """A job's public fields (:class:`NotFound` for an unknown id)."""
    with store.connect() as conn:
        row = conn.execute("SELECT * FROM jobs WHERE job_id = ?", (str(job_id),)).fetchone()
    if row is None:
        raise NotFound(f"unknown job {job_id!r}")
    return _job_dict(row)


def list_jobs(store: TrialStore, *, trial_id: str | None = None, status: str | None = None,
              limit: int = 100) -> list[dict]:
    """Jobs, newest first, optionally of one trial or status."""
    clauses, values = [], []
    if trial_id is not None:
        clauses.append("trial_id = ?")
        values.append(trial_id)
    if status is not None:
        clauses.append("status = ?")
        values.append(status)
    where = (" WHERE " + " AND ".join(clauses)) if clauses else ""
    with store.connect() as conn:
        rows = conn.execute(f"SELECT * FROM jobs{where} ORDER BY created DESC LIMIT ?",
                            (*values, int(limit))).fetchall()
    return [_job_dict(row) for row in rows]


def _update(store: TrialStore, job_id: str, **fields) -> None:
    names = ", ".join(f"{name} = ?" for name in fields)
    with store.transaction() as conn:
        conn.execute(f"UPDATE jobs SET {names} WHERE job_id = ?", (*fields.values(), job_id))


def _fail(store: TrialStore, job_id: str, error: str) -> None:
    """End an active job as failed (once: a job already ended keeps its state)."""
    error = public_message(error, str(store.data_dir))
    with store.transaction() as conn:
        conn.execute(
            "UPDATE jobs SET status = 'failed', error = ?, finished = ? "
            "WHERE job_id = ? AND status IN (?, ?)",
            (error[:2000], utc_now(), job_id, *ACTIVE_JOB_STATES),
        )


class _Progress:
    """Progress callback writing to the job table at most every 0.2 s."""

    def __init__(self, store: TrialStore, job_id: str) -> None:
        self.store, self.job_id, self.last = store, job_id, 0.0

    def __call__(self, fraction: float) -> None:
        now = time.monotonic()
        if fraction >= 1.0 or now - self.last >= 0.2:
            self.last = now
            _update(self.store, self.job_id, progress=min(max(float(fraction), 0.0), 1.0))


def run_job(data_dir: str, job_id: str) -> None:
    """Work off one job (runs in a worker process; opens the store itself)."""

    store = TrialStore(data_dir)
    with store.connect() as conn:
        row = conn.execute("SELECT * FROM jobs WHERE job_id = ?", (job_id,)).fetchone()
    if row is None or row["status"] != "queued":
        return
    _update(store, job_id, status="running", started=utc_now(), progress=0.0)
    try:
        result_url = KINDS[row["kind"]](store, job_id, row["trial_id"], json.loads(row["params"]),
                                        _Progress(store, job_id))
    except Exception as error:  # a worker reports every failure in the job table
        log.info("job %s failed: %r", job_id, error)
        _fail(store, job_id, f"{type(error).__name__}: {error}")
        return
    _update(store, job_id, status="succeeded", progress=1.0, finished=utc_now(),
            result_url=result_url)


class JobRunner:
    """Submits jobs of one store to a process (or thread) pool."""

    def __init__(self, store: TrialStore, settings) -> None:
        self.store = store
        self.settings = settings
        self._executor: Executor | None = None
        self._lock = threading.Lock()

    def _pool(self) -> Executor:
        with self._lock:
            if self._executor is None:
                if self.settings.job_executor == "thread":
                    self._executor = ThreadPoolExecutor(self.settings.job_workers,
                                                        thread_name_prefix="impactlab-job")
                else:
                    self._executor = spawn_pool(self.settings.job_workers)
            return self._executor

    def submit(self, kind: str, trial_id: str | None, params: dict) -> dict:
        """Queue a job; return its public fields (status ``queued``)."""
        job_id = secrets.token_hex(8)
        with self.store.transaction() as conn:
            conn.execute(
                "INSERT INTO jobs (job_id, kind, trial_id, status, progress, params, created)"
                " VALUES (?, ?, ?, 'queued', 0, ?, ?)",
                (job_id, kind, trial_id, json.dumps(json_safe(params), allow_nan=False), utc_now()),
            )
        job = read_job(self.store, job_id)
        try:
            future = self._pool().submit(run_job, str(self.store.data_dir), job_id)
        except BrokenExecutor:  # a worker died earlier: start a fresh pool, once
            log.warning("job pool broken (a worker died); starting a new one")
            with self._lock:
                self._executor = None
            future = self._pool().submit(run_job, str(self.store.data_dir), job_id)
        future.add_done_callback(lambda done, job_id=job_id: self._finished(done, job_id))
        return job

    def _finished(self, future: Future, job_id: str) -> None:
        error = future.exception() if not future.cancelled() else None
        if future.cancelled() or error is not None:
            reason = "cancelled" if future.cancelled() else f"worker died: {error!r}"
            _fail(self.store, job_id, reason)

    def fail_interrupted(self) -> list[str]:
        """Mark jobs left queued/running by an earlier server as failed; return their ids."""
        with self.store.transaction() as conn:
            ids = [r[0] for r in conn.execute(
                "SELECT job_id FROM jobs WHERE status IN (?, ?)", ACTIVE_JOB_STATES)]
            conn.execute(
                "UPDATE jobs SET status = 'failed', error = ?, finished = ? WHERE status IN (?, ?)",
                (INTERRUPTED, utc_now(), *ACTIVE_JOB_STATES))
        return ids

    def wait(self, job_id: str, timeout_s: float = 60.0) -> dict:
        """Poll until a job ends (tests, CLI); return its fields."""
        deadline = time.monotonic() + timeout_s
        while True:
            job = read_job(self.store, job_id)
            if job["status"] not in ACTIVE_JOB_STATES or time.monotonic() > deadline:
                return job
            time.sleep(0.02)

    def shutdown(self) -> None:
        """Stop the pool (running jobs finish first)."""
        with self._lock:
            if self._executor is not None:
                self._executor.shutdown(wait=True, cancel_futures=True)
                self._executor = None
