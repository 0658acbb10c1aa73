"""Jobs: a table in the SQLite index and a process pool that works it off.

A job is inserted as ``queued``; a worker process opens the store itself,
claims it (``queued`` -> ``running``, atomically), writes its progress (0-1)
to the table and ends it ``succeeded`` (with the result's URL) or ``failed``
(with the error). Every end is written once: only a ``running`` job can
succeed and only an active one can fail, so a late worker never rewrites a
job that was cancelled, timed out or declared interrupted.

Bounds: at most ``max_queued_jobs`` queued (``max_queued_jobs_per_key`` per
caller), else :class:`TooManyJobs` (429 with Retry-After); each job runs at
most ``job_timeout_s``; ``DELETE /jobs/{id}`` cancels (:meth:`JobRunner.cancel`).
A worker process stops a cancelled or timed-out job within a second
(SIGALRM ticks in its main thread) and exits when the server process is
gone (a parent-pid watchdog thread), so no orphan outlives a killed server.
On start (:meth:`JobRunner.resume`) jobs a previous server left ``queued``
run again; jobs it left ``running`` are failed "interrupted by server
restart".
"""

from __future__ import annotations

import asyncio
import collections
import json
import logging
import os
import secrets
import signal
import threading
import time
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool as BrokenExecutor

import anyio.to_thread

from api.core import NotFound, json_safe, utc_now
from api.core import Conflict, TooManyJobs, public_message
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


CANCELLED = "cancelled by request"


class JobStopped(Exception):
    """A running job that was cancelled or timed out: stop working on it."""


def _update(store: TrialStore, job_id: str, only_if: str, **fields) -> bool:
    """Set ``fields`` of a job whose status is ``only_if``; whether it was."""
    names = ", ".join(f"{name} = ?" for name in fields)
    with store.transaction() as conn:
        cursor = conn.execute(f"UPDATE jobs SET {names} WHERE job_id = ? AND status = ?",
                              (*fields.values(), job_id, only_if))
        return cursor.rowcount == 1


def _fail(store: TrialStore, job_id: str, error: str) -> bool:
    """End an active job as failed (once: a job already ended keeps its state)."""
    error = public_message(error, str(store.data_dir))
    with store.transaction() as conn:
        cursor = conn.execute(
            "UPDATE jobs SET status = 'failed', error = ?, finished = ? "
            "WHERE job_id = ? AND status IN (?, ?)",
            (error[:2000], utc_now(), job_id, *ACTIVE_JOB_STATES),
        )
        return cursor.rowcount == 1


def _status(store: TrialStore, job_id: str) -> str | None:
    with store.connect() as conn:
        row = conn.execute("SELECT status FROM jobs WHERE job_id = ?", (job_id,)).fetchone()
    return None if row is None else row[0]


class _Progress:
    """Progress callback: writes to the job table at most every 0.2 s, and stops a job
    that is no longer running (cancelled) or over its time budget."""

    def __init__(self, store: TrialStore, job_id: str, deadline: float) -> None:
        self.store, self.job_id, self.deadline, self.last = store, job_id, deadline, 0.0

    def __call__(self, fraction: float) -> None:
        now = time.monotonic()
        if now > self.deadline:
            raise JobStopped("timed out")
        if fraction >= 1.0 or now - self.last >= 0.2:
            self.last = now
            if not _update(self.store, self.job_id, "running",
                           progress=min(max(float(fraction), 0.0), 1.0)):
                raise JobStopped("cancelled")


# -- worker-process side ---------------------------------------------------------
_watchdog_started = False


def _watch_parent(parent_pid: int, period_s: float = 0.5) -> None:
    """Exit this worker process as soon as the server (its parent) is gone."""
    while True:
        if os.getppid() != parent_pid:
            os._exit(70)
        time.sleep(period_s)


def _start_watchdog(parent_pid: int) -> None:
    global _watchdog_started
    if _watchdog_started or os.getpid() == parent_pid:
        return
    if os.getppid() != parent_pid:  # the server died before this worker started
        os._exit(70)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="impactlab-parent-watch",
                     daemon=True).start()
    _watchdog_started = True


class _Ticks:
    """In a worker's main thread: SIGALRM every second, raising :class:`JobStopped` when
    the job was cancelled or is over its deadline. A no-op in other threads."""

    def __init__(self, store: TrialStore, job_id: str, deadline: float) -> None:
        self.store, self.job_id, self.deadline = store, job_id, deadline
        self.active = threading.current_thread() is threading.main_thread() and hasattr(
            signal, "setitimer")

    def _tick(self, signum, frame) -> None:
        if time.monotonic() > self.deadline:
            raise JobStopped("timed out")
        if _status(self.store, self.job_id) != "running":
            raise JobStopped("cancelled")

    def __enter__(self) -> "_Ticks":
        if self.active:
            self.previous = signal.signal(signal.SIGALRM, self._tick)
            signal.setitimer(signal.ITIMER_REAL, 1.0, 1.0)
        return self

    def __exit__(self, *exc) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, self.previous)


def run_job(data_dir: str, job_id: str, parent_pid: int | None = None,
            timeout_s: float = 3600.0) -> None:
    """Work off one job (in a worker process, or a thread in tests; opens the store itself).

    Parameters
    ----------
    data_dir, job_id : str
        The store and the job (claimed only if still ``queued``).
    parent_pid : int, optional
        The server's pid: a worker process exits when it is gone.
    timeout_s : float
        Time budget of the job [s]; past it the job fails "timed out".
    """
    if parent_pid is not None:
        _start_watchdog(parent_pid)
    store = TrialStore(data_dir)
    with store.connect() as conn:
        row = conn.execute("SELECT * FROM jobs WHERE job_id = ?", (job_id,)).fetchone()
    if row is None or not _update(store, job_id, "queued", status="running",
                                  started=utc_now(), progress=0.0):
        return  # cancelled while queued, or taken by another worker
    deadline = time.monotonic() + timeout_s
    try:
        with _Ticks(store, job_id, deadline):
            result_url = KINDS[row["kind"]](store, job_id, row["trial_id"],
                                            json.loads(row["params"]),
                                            _Progress(store, job_id, deadline))
    except JobStopped as stop:
        if str(stop) == "timed out":
            _fail(store, job_id, f"timed out after {timeout_s:g} s (job_timeout_s)")
        log.info("job %s stopped: %s", job_id, stop)
        return
    except Exception as error:  # a worker reports every failure in the job table
        log.info("job %s failed: %r", job_id, error)
        _fail(store, job_id, f"{type(error).__name__}: {error}")
        return
    _update(store, job_id, "running", status="succeeded", progress=1.0, finished=utc_now(),
            result_url=result_url)


# -- server side -------------------------------------------------------------------
class _Submission:
    """A job row waiting for its commit (see :meth:`JobRunner._insert`)."""

    __slots__ = ("row", "owner", "done", "error", "lead", "check")

    def __init__(self, row: tuple, owner: str, check=None) -> None:
        self.row, self.owner = row, owner
        self.done = threading.Event()
        self.error: BaseException | None = None
        self.lead = False
        self.check = check  # called before the insert (submit_async); may raise to refuse


class JobRunner:
    """Submits jobs of one store to a process (or thread) pool, within the queue limits."""

    def __init__(self, store: TrialStore, settings) -> None:
        self.store = store
        self.settings = settings
        self._executor: Executor | None = None
        self._lock = threading.Lock()
        self._closing = False
        self._owners: dict[str, str] = {}  # active job id -> who submitted it
        self._owned: collections.Counter[str] = collections.Counter()  # who -> active jobs
        self._batch_lock = threading.Lock()  # the submissions waiting for a commit
        self._pending: list[_Submission] = []
        self._leading = False
        # submit_async: submissions of the event loop waiting for their batch, and its task
        self._loop_pending: list[tuple[_Submission, asyncio.Future]] = []
        self._loop_flush: asyncio.Task | None = None

    def _pool(self) -> Executor:
        with self._lock:
            if self._executor is None:
                if self.settings.job_executor == "thread":
                    self._executor = ThreadPoolExecutor(self.settings.job_workers,
                                                        thread_name_prefix="impactlab-job")
                else:
                    self._executor = spawn_pool(self.settings.job_workers, self.settings.job_nice)
            return self._executor

    def _own(self, job_id: str, owner: str) -> None:
        """Count an active job for its owner (once; under ``self._lock``)."""
        if job_id not in self._owners:
            self._owners[job_id] = owner
            self._owned[owner] += 1

    def _disown(self, job_id: str) -> str:
        """Forget an ended job; its owner (under ``self._lock``)."""
        owner = self._owners.pop(job_id, None)
        if owner is None:
            return "anonymous"
        self._owned[owner] -= 1
        if self._owned[owner] <= 0:
            del self._owned[owner]
        return owner

    def _refusal(self, queued: int, mine: int) -> TooManyJobs | None:
        """Why a job cannot be queued now (``queued`` in the table, ``mine`` of its caller's
        active), or None."""
        retry = max(1, min(60, queued // self.settings.job_workers))
        if queued >= self.settings.max_queued_jobs:
            return TooManyJobs(f"the job queue is full ({queued} queued, max_queued_jobs = "
                               f"{self.settings.max_queued_jobs}); retry later", retry)
        if mine >= self.settings.max_queued_jobs_per_key:
            return TooManyJobs(f"this caller has {mine} active jobs (max_queued_jobs_per_key = "
                               f"{self.settings.max_queued_jobs_per_key}); retry when one ends",
                               retry)
        return None

    def submit(self, kind: str, trial_id: str | None, params: dict, *,
               owner: str = "anonymous") -> dict:
        """Queue a job; return its public fields (status ``queued``).

        Raises :class:`TooManyJobs` when the queue (or ``owner``'s share of
        it) is full. The check and the insert are one transaction; the
        submissions of concurrent callers share it (group commit: one fsync
        for all of them, each answered once its row is durable).
        """
        job_id = secrets.token_hex(8)
        created = utc_now()
        row = (job_id, kind, trial_id, json.dumps(json_safe(params), allow_nan=False), created)
        self._insert(_Submission(row, owner))
        job = {"job_id": job_id, "kind": kind, "trial_id": trial_id, "status": "queued",
               "progress": 0.0, "created": created, "started": None, "finished": None,
               "result_url": None, "error": None}
        self._dispatch(job_id, owner)
        return job

    async def submit_async(self, kind: str, trial_id: str | None, params: dict, *,
                           owner: str = "anonymous", check=None) -> dict:
        """:meth:`submit` for the event loop: no request holds a thread while it waits.

        The submissions of concurrent requests are committed together by one
        worker thread per batch (the group commit of :meth:`submit`, without
        a thread and a wake-up per request), each answered once its row is
        durable. ``check`` (no arguments) runs in that thread before the
        insert and may raise to refuse the submission (NotFound, Conflict).
        A committed job is dispatched by the batch, so a request cancelled
        meanwhile (its client gone) leaves no queued job behind unrun.
        """
        job_id = secrets.token_hex(8)
        created = utc_now()
        row = (job_id, kind, trial_id, json.dumps(json_safe(params), allow_nan=False), created)
        loop = asyncio.get_running_loop()
        if self._loop_flush is not None and self._loop_flush.get_loop() is not loop:
            # another event loop's batch is open (tests run several): the thread path
            return await anyio.to_thread.run_sync(self._checked_submit, kind, trial_id, params,
                                                  owner, check)
        answered = loop.create_future()
        self._loop_pending.append((_Submission(row, owner, check), answered))
        if self._loop_flush is None:
            self._loop_flush = loop.create_task(self._flush_loop_batches())
        await answered
        return {"job_id": job_id, "kind": kind, "trial_id": trial_id, "status": "queued",
                "progress": 0.0, "created": created, "started": None, "finished": None,
                "result_url": None, "error": None}

    async def _flush_loop_batches(self) -> None:
        """Commit the waiting loop submissions, batch after batch, until none wait."""
        try:
            while self._loop_pending:
                batch, self._loop_pending = self._loop_pending, []
                submissions = [submission for submission, _ in batch]
                try:
                    await anyio.to_thread.run_sync(self._checked_commit, submissions)
                except Exception as error:  # noqa: BLE001 (each waiting request gets it)
                    for submission in submissions:
                        submission.error = submission.error or error
                except BaseException:  # cancelled (the loop is going down): none is answered
                    for _, answered in batch + self._loop_pending:
                        answered.cancel()
                    self._loop_pending = []
                    raise
                for submission, answered in batch:
                    if submission.error is None:
                        try:
                            self._dispatch(submission.row[0], submission.owner)
                        except Exception as error:  # noqa: BLE001 (queued; a restart runs it)
                            log.exception("job %s queued but not dispatched", submission.row[0])
                            submission.error = error
                    if answered.done():
                        continue  # the request was cancelled; its job (if any) still runs
                    if submission.error is None:
                        answered.set_result(None)
                    else:
                        answered.set_exception(submission.error)
        finally:
            self._loop_flush = None

    def _checked_submit(self, kind, trial_id, params, owner, check) -> dict:
        if check is not None:
            check()
        return self.submit(kind, trial_id, params, owner=owner)

    def _checked_commit(self, submissions: list["_Submission"]) -> None:
        """Each submission's check, then one commit of those that passed (a worker thread)."""
        for submission in submissions:
            if submission.check is not None:
                try:
                    submission.check()
                except Exception as refusal:  # noqa: BLE001 (it answers that request)
                    submission.error = refusal
        passed = [submission for submission in submissions if submission.error is None]
        if passed:
            try:
                self._commit_batch(passed)
            except Exception:  # noqa: BLE001 (recorded on each submission by _commit_batch)
                pass

    def _insert(self, submission: "_Submission") -> None:
        """Insert a job row with the others waiting (one leader commits them all)."""
        with self._batch_lock:
            self._pending.append(submission)
            if not self._leading:
                self._leading = submission.lead = True
        if not submission.lead:
            submission.done.wait()  # committed by a leader, or made the next leader
        if submission.lead:
            with self._batch_lock:
                batch, self._pending = self._pending, []
            try:
                self._commit_batch(batch)
            finally:
                with self._batch_lock:
                    if self._pending:  # those who came meanwhile: the first one leads next
                        self._pending[0].lead = True
                        self._pending[0].done.set()
                    else:
                        self._leading = False
                for other in batch:
                    if other is not submission:
                        other.done.set()
        if submission.error is not None:
            raise submission.error

    def _commit_batch(self, batch: list["_Submission"]) -> None:
        """One transaction: each submission checked against the limits in order, then inserted
        (its owner counted at once); a failed transaction fails them all."""
        inserted: list[str] = []
        try:
            with self.store.transaction() as conn:
                queued = int(conn.execute("SELECT COUNT(*) FROM jobs WHERE status = 'queued'")
                             .fetchone()[0])
                for submission in batch:
                    with self._lock:
                        mine = self._owned[submission.owner]
                    refusal = self._refusal(queued, mine)
                    if refusal is not None:
                        submission.error = refusal
                        continue
                    conn.execute(
                        "INSERT INTO jobs (job_id, kind, trial_id, status, progress, params,"
                        " created) VALUES (?, ?, ?, 'queued', 0, ?, ?)", submission.row)
                    queued += 1
                    with self._lock:
                        self._own(submission.row[0], submission.owner)
                    inserted.append(submission.row[0])
        except BaseException as error:
            with self._lock:
                for job_id in inserted:
                    self._disown(job_id)
            for submission in batch:
                if submission.error is None:
                    submission.error = error
            raise

    def _dispatch(self, job_id: str, owner: str) -> None:
        with self._lock:
            self._own(job_id, owner)
        args = (run_job, str(self.store.data_dir), job_id, os.getpid(),
                float(self.settings.job_timeout_s))
        try:
            future = self._pool().submit(*args)
        except BrokenExecutor:  # a worker died earlier: start a fresh pool, once
            log.warning("job pool broken (a worker died); starting a new one")
            with self._lock:
                self._executor = None
            future = self._pool().submit(*args)
        future.add_done_callback(lambda done, job_id=job_id: self._finished(done, job_id))

    def _finished(self, future: Future, job_id: str) -> None:
        with self._lock:
            owner = self._disown(job_id)
        if future.cancelled():
            if not self._closing:
                _fail(self.store, job_id, "cancelled")
            return  # a clean shutdown leaves it queued: the next server runs it
        error = future.exception()
        if error is None:
            return
        if isinstance(error, BrokenExecutor) and not self._closing and \
                _status(self.store, job_id) == "queued":
            # a worker died under another job: this one never started, so it runs
            # anew (_dispatch replaces the broken pool)
            log.warning("job %s requeued after a worker died", job_id)
            self._dispatch(job_id, owner)
            return
        _fail(self.store, job_id, f"worker died: {error!r}")

    def cancel(self, job_id: str) -> dict:
        """Cancel a queued or running job (a running one stops within about a second).

        Raises :class:`NotFound` for an unknown id and :class:`Conflict` for a
        job that already ended.
        """
        job = read_job(self.store, job_id)
        if not _fail(self.store, job_id, CANCELLED):
            job = read_job(self.store, job_id)
            raise Conflict(f"job {job_id!r} already ended ({job['status']})")
        return read_job(self.store, job_id)

    def resume(self) -> tuple[list[str], list[str]]:
        """After a restart: fail jobs left running, queue again those left queued.

        Returns ``(failed ids, re-queued ids)``.
        """
        with self.store.transaction() as conn:
            running = [r[0] for r in conn.execute(
                "SELECT job_id FROM jobs WHERE status = 'running'")]
            conn.execute(
                "UPDATE jobs SET status = 'failed', error = ?, finished = ? "
                "WHERE status = 'running'", (INTERRUPTED, utc_now()))
            queued = [r[0] for r in conn.execute(
                "SELECT job_id FROM jobs WHERE status = 'queued' ORDER BY created")]
        for job_id in queued:
            self._dispatch(job_id, "resumed")
        return running, queued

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

    def shutdown(self, wait: bool = True) -> None:
        """Stop the pool; queued jobs stay queued (the next server runs them).

        With ``wait`` running jobs finish first. Without it (a server going
        down) the jobs this runner has running go back to ``queued`` and a
        process pool's workers are terminated at once, so the server exits
        promptly and the next one runs those jobs again (their partial
        files are temporaries that recovery removes).
        """
        with self._lock:
            self._closing = True
            executor, self._executor = self._executor, None
            owned = list(self._owners)
        if executor is None:
            return
        if not wait and owned:
            with self.store.transaction() as conn:
                conn.executemany(
                    "UPDATE jobs SET status = 'queued', started = NULL, progress = 0 "
                    "WHERE job_id = ? AND status = 'running'", [(job_id,) for job_id in owned])
        executor.shutdown(wait=wait, cancel_futures=True)
        if not wait and isinstance(executor, ProcessPoolExecutor):
            # no public way before Python 3.14 (terminate_workers)
            for process in list((executor._processes or {}).values()):
                process.terminate()
