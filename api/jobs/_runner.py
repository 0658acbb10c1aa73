"""Jobs: a table in the SQLite index and worker processes that work it off.

A job is inserted as ``queued``; ``job_workers`` worker processes (spawned
once, each opening the store itself) claim queued jobs from the table
(``queued`` -> ``running``, atomically, in queue order: :func:`_claim`),
write their progress (0-1) to the table and end them ``succeeded`` (with
the result's URL) or ``failed`` (with the error). The server's part of a
submission is its row in a shared commit and one wake-up event per batch:
no per-job message, future or pickling (bench_api.py's submission cell).
With ``job_executor = "dask"`` tasks on a Dask cluster claim from the same
table instead (api/jobs/_dask.py). Every end is written once: only a ``running`` job can
succeed and only an active one can fail, so a late worker never rewrites a
job that was cancelled, timed out or declared interrupted.

Bounds: at most ``max_queued_jobs`` queued (``max_queued_jobs_per_key`` per
caller), else :class:`TooManyJobs` (429 with Retry-After); each job runs at
most ``job_timeout_s``; ``DELETE /jobs/{id}`` cancels (:meth:`JobRunner.cancel`).
A worker that dies fails only the job it had claimed and is replaced. A
worker process stops a cancelled or timed-out job within a second
(SIGALRM ticks in its main thread) and exits when the server process is
gone (a parent-pid watchdog thread), so no orphan outlives a killed server.
On start (:meth:`JobRunner.resume`) jobs a previous server left ``queued``
run again; jobs it left ``running`` are failed "interrupted by server
restart".
"""

from __future__ import annotations

import asyncio
import json
import logging
import multiprocessing
import multiprocessing.connection
import os
import secrets
import signal
import threading
import time

import anyio.to_thread

from api.core import NotFound, json_safe, utc_now
from api.core import Conflict, TooManyJobs, public_message
from api.store import ACTIVE_JOB_STATES, TrialStore

from ._kinds import KINDS
from ._pool import one_blas_thread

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


def _update(store: TrialStore, job_id: str, only_if: str, *, durable: bool = True,
            **fields) -> bool:
    """Set ``fields`` of a job whose status is ``only_if``; whether it was."""
    names = ", ".join(f"{name} = ?" for name in fields)
    with store.transaction(durable=durable) as conn:
        cursor = conn.execute(f"UPDATE jobs SET {names} WHERE job_id = ? AND status = ?",
                              (*fields.values(), job_id, only_if))
        return cursor.rowcount == 1


def _fail(store: TrialStore, job_id: str, error: str, *, durable: bool = True) -> bool:
    """End an active job as failed (once: a job already ended keeps its state)."""
    error = public_message(error, str(store.data_dir))
    with store.transaction(durable=durable) as conn:
        cursor = conn.execute(
            "UPDATE jobs SET status = 'failed', error = ?, finished = ? "
            "WHERE job_id = ? AND status IN (?, ?)",
            (error[:2000], utc_now(), job_id, *ACTIVE_JOB_STATES),
        )
        return cursor.rowcount == 1


def _fail_claimed(store: TrialStore, worker: str, error: str) -> list[str]:
    """Fail the jobs ``worker`` had claimed and left running (it died); their ids."""
    with store.connect() as conn:
        ids = [r[0] for r in conn.execute(
            "SELECT job_id FROM jobs WHERE status = 'running' AND worker = ?", (worker,))]
    return [job_id for job_id in ids if _fail(store, job_id, error)]


def _status(store: TrialStore, job_id: str) -> str | None:
    with store.connect() as conn:
        row = conn.execute("SELECT status FROM jobs WHERE job_id = ?", (job_id,)).fetchone()
    return None if row is None else row[0]


class _Progress:
    """Progress callback: writes to the job table at most every 0.2 s, and stops a job
    that is no longer running (cancelled) or over its time budget."""

    def __init__(self, store: TrialStore, job_id: str, deadline: float) -> None:
        # the claim wrote progress 0: the first report waits 0.2 s like every other one,
        # so a job that ends sooner writes only its claim and its end
        self.store, self.job_id, self.deadline = store, job_id, deadline
        self.last = time.monotonic()

    def __call__(self, fraction: float) -> None:
        now = time.monotonic()
        if now > self.deadline:
            raise JobStopped("timed out")
        if now - self.last >= 0.2:
            self.last = now
            if not _update(self.store, self.job_id, "running", durable=False,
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


_CLAIM_TRIES = 8


def _next_queued(conn) -> str | None:
    """The job a free worker should take next (a read: no lock held while choosing).

    The oldest job of a caller with nothing running, else the oldest job:
    one caller's burst never keeps another's job waiting behind all of it
    while a worker is free. Each step is an index seek (``jobs_queue``), so
    the choice costs the same behind 10 or 100,000 queued jobs.
    """
    running = {r[0] for r in conn.execute(
        "SELECT DISTINCT owner FROM jobs WHERE status = 'running'")}
    idle = [r[0] for r in conn.execute("SELECT DISTINCT owner FROM jobs WHERE status = 'queued'")
            if r[0] not in running]
    heads = [conn.execute("SELECT created, rowid, job_id FROM jobs WHERE status = 'queued' AND "
                          "owner IS ? ORDER BY created, rowid LIMIT 1", (owner,)).fetchone()
             for owner in idle]
    heads = [tuple(head) for head in heads if head is not None]
    if heads:
        return min(heads)[2]
    head = conn.execute("SELECT job_id FROM jobs WHERE status = 'queued' "
                        "ORDER BY created, rowid LIMIT 1").fetchone()
    return None if head is None else head[0]


def _claim(store: TrialStore, worker: str, job_id: str | None = None):
    """Take one queued job (``job_id``, or :func:`_next_queued`) as ``worker``; its row, or None.

    The claim itself is a short write transaction by primary key (the choice
    is made before it, so the write lock is never held while a low-priority
    worker searches the queue): two workers never take the same job, and a
    worker that loses a race chooses again (at most :data:`_CLAIM_TRIES` times).
    """
    for _ in range(1 if job_id is not None else _CLAIM_TRIES):
        if job_id is None:
            with store.connect() as conn:
                chosen = _next_queued(conn)
            if chosen is None:
                return None
        else:
            chosen = job_id
        with store.transaction(durable=False) as conn:  # lost in a power cut: queued again
            taken = conn.execute("UPDATE jobs SET status = 'running', started = ?, progress = 0, "
                                 "worker = ? WHERE job_id = ? AND status = 'queued'",
                                 (utc_now(), worker, chosen)).rowcount == 1
            row = conn.execute("SELECT * FROM jobs WHERE job_id = ?",
                               (chosen,)).fetchone() if taken else None
        if row is not None:
            return row
    return None


def _unclaim(store: TrialStore, job_id: str, worker: str) -> None:
    """Put a job ``worker`` just claimed back in the queue (its runner is going down)."""
    with store.transaction(durable=False) as conn:
        conn.execute("UPDATE jobs SET status = 'queued', started = NULL, progress = 0, "
                     "worker = NULL WHERE job_id = ? AND worker = ? AND status = 'running'",
                     (job_id, worker))


def _work(store: TrialStore, row, timeout_s: float) -> None:
    """Run one claimed job to its end state (written once).

    A worker's writes to the job table (claim, progress, end) do not wait
    for the disk (``transaction(durable=False)``): they survive a crash of
    any process, and a power cut can only undo the last of them, after
    which the restarted server reports the job interrupted (or runs it
    again if its claim was undone). A job's results are stored durably by
    the job itself, and a submission is answered only once its row is
    durable. Each worker write so holds the index's write lock for
    microseconds instead of an fsync, which the server's commits of new
    submissions would otherwise queue behind (bench_api.py's submission
    cell, whose jobs end at once: 160 -> 560-660 req/s).
    """
    job_id = row["job_id"]
    deadline = time.monotonic() + timeout_s
    try:
        with _Ticks(store, job_id, deadline):
            result_url = KINDS[row["kind"]](store, job_id, row["trial_id"],
                                            json.loads(row["params"]),
                                            _Progress(store, job_id, deadline))
    except JobStopped as stop:
        if str(stop) == "timed out":
            _fail(store, job_id, f"timed out after {timeout_s:g} s (job_timeout_s)",
                  durable=False)
        log.info("job %s stopped: %s", job_id, stop)
        return
    except Exception as error:  # a worker reports every failure in the job table
        log.info("job %s failed: %r", job_id, error)
        _fail(store, job_id, f"{type(error).__name__}: {error}", durable=False)
        return
    _update(store, job_id, "running", durable=False, status="succeeded", progress=1.0,
            finished=utc_now(), result_url=result_url)


def run_job(data_dir: str, job_id: str, timeout_s: float = 3600.0) -> None:
    """Work off one job in this thread (tests, tools; opens the store itself).

    Parameters
    ----------
    data_dir, job_id : str
        The store and the job (claimed only if still ``queued``).
    timeout_s : float
        Time budget of the job [s]; past it the job fails "timed out".
    """
    store = TrialStore(data_dir)
    row = _claim(store, f"{os.getpid()}-run_job", job_id)
    if row is not None:  # else cancelled while queued, or taken by another worker
        _work(store, row, timeout_s)


IDLE_WAIT_S = 1.0  # an idle worker looks at the queue this often even unwoken


def _pass_on(wake) -> None:
    """Release the one wake-up token, unless it is out already (a bounded semaphore)."""
    try:
        wake.release()
    except ValueError:
        pass


def work_queue(data_dir: str, worker: str, wake, stop, timeout_s: float,
               parent_pid: int | None = None, niceness: int = 0) -> None:
    """A worker's life: claim queued jobs and run them until ``stop.value`` is set.

    Runs in a worker process (its main target) or a thread. ``wake`` is a
    bounded semaphore of one token (``multiprocessing``'s across processes)
    and ``stop`` a shared flag (``.value``). The server releases the token
    once per committed batch of jobs; an idle worker waits for it (at most
    :data:`IDLE_WAIT_S`, then looks anyway), and one that claims a job
    passes the token on, so as many idle workers wake as there are jobs.
    A submission thus costs the server its row and no per-job message.
    Neither needs a lock that a killed worker could leave held (a
    ``multiprocessing.Event`` can: its ``set`` then blocks forever). A
    worker process exits when the server (``parent_pid``) is gone and runs
    ``niceness`` below it.
    """
    if niceness and hasattr(os, "nice"):
        os.nice(niceness)
    if parent_pid is not None:
        _start_watchdog(parent_pid)
    store = TrialStore(data_dir)
    try:
        while not stop.value:
            row = _claim(store, worker)
            if row is None:
                wake.acquire(timeout=IDLE_WAIT_S)
                continue
            if stop.value:  # stopped during the claim: the runner's requeue may have come first
                _unclaim(store, row["job_id"], worker)
                break
            _pass_on(wake)  # another idle worker looks for the next job
            _work(store, row, timeout_s)
    finally:
        _pass_on(wake)  # stopping: the next idle worker wakes and sees it too


class _Flag:
    """A thread-mode ``stop`` (multiprocessing's ``RawValue`` has the same ``.value``)."""

    value = 0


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


class _Workers:
    """A runner's worker processes (or threads), their two events and a watcher.

    Each worker runs :func:`work_queue` under a name of its own (the jobs
    table's ``worker`` column). In process mode a watcher thread notices a
    worker that died (its sentinel), fails the job it had claimed, "worker
    died", and starts a replacement: the queued jobs are untouched, and a
    worker that keeps dying young is replaced ever more slowly (at most
    every :data:`_MAX_RESPAWN_S`).
    """

    def __init__(self, store: TrialStore, settings) -> None:
        self.store, self.settings = store, settings
        self.processes = settings.job_executor != "thread"
        self.context = multiprocessing.get_context("spawn") if self.processes else None
        self.wake = (self.context if self.processes else threading).BoundedSemaphore(1)
        self.wake.acquire()  # no token out until jobs are queued
        self.stop = self.context.RawValue("b", 0) if self.processes else _Flag()
        self.prefix = f"{os.getpid()}-{secrets.token_hex(3)}"
        self.count = 0
        self.lock = threading.Lock()
        self.live: dict[str, object] = {}  # worker name -> Process or Thread
        self.born: dict[str, float] = {}
        self.respawn_s = 0.0
        for _ in range(settings.job_workers):
            self._start()
        self.watcher = None
        if self.processes:
            self.watcher = threading.Thread(target=self._watch, name="impactlab-job-watch",
                                            daemon=True)
            self.watcher.start()

    def _start(self) -> None:
        self.count += 1
        name = f"{self.prefix}-{self.count}"
        args = (str(self.store.data_dir), name, self.wake, self.stop,
                float(self.settings.job_timeout_s))
        if self.processes:
            one_blas_thread()  # the worker imports numpy afresh from os.environ
            worker = self.context.Process(target=work_queue, name=f"impactlab-job-{self.count}",
                                          args=(*args, os.getpid(), self.settings.job_nice),
                                          daemon=True)
        else:
            worker = threading.Thread(target=work_queue, args=args, daemon=True,
                                      name=f"impactlab-job-{self.count}")
        worker.start()
        with self.lock:
            self.live[name], self.born[name] = worker, time.monotonic()

    def _watch(self) -> None:
        """Replace dead worker processes (failing their claimed jobs) until stopped."""
        while not self.stop.value:
            with self.lock:
                by_sentinel = {worker.sentinel: name for name, worker in self.live.items()}
            ready = multiprocessing.connection.wait(list(by_sentinel), timeout=0.5)
            for sentinel in ready:
                if self.stop.value:
                    return
                name = by_sentinel[sentinel]
                with self.lock:
                    worker = self.live.pop(name)
                    lived = time.monotonic() - self.born.pop(name)
                worker.join()
                ids = _fail_claimed(self.store, name,
                                    f"worker died (exit code {worker.exitcode})")
                log.warning("job worker %s died (exit code %s)%s; starting another", name,
                            worker.exitcode, f", failing job {ids[0]}" if ids else "")
                self.respawn_s = 0.0 if lived > 10.0 else min(_MAX_RESPAWN_S,
                                                              max(0.25, 2 * self.respawn_s))
                pause = time.monotonic() + (self.respawn_s if lived <= 10.0 else 0.0)
                while time.monotonic() < pause and not self.stop.value:
                    time.sleep(0.05)
                if self.stop.value:
                    return
                self._start()

    def notify(self) -> None:
        """Jobs were queued: release the wake-up token (once per committed batch)."""
        _pass_on(self.wake)

    def names(self) -> list[str]:
        with self.lock:
            return list(self.live)

    def pids(self) -> list[int]:
        with self.lock:
            return [worker.pid for worker in self.live.values() if self.processes]

    def stop_claiming(self) -> None:
        self.stop.value = 1

    def close(self, wait: bool) -> None:
        """Stop the workers: after their jobs (``wait``), or at once (processes terminated)."""
        self.stop.value = 1
        _pass_on(self.wake)
        with self.lock:
            workers = list(self.live.values())
        if self.processes and not wait:
            for worker in workers:
                worker.terminate()
        limit = time.monotonic() + (float(self.settings.job_timeout_s) + 5.0 if wait else 5.0)
        for worker in workers:
            worker.join(max(0.0, limit - time.monotonic()))
        if self.watcher is not None:
            self.watcher.join(2.0)


_MAX_RESPAWN_S = 30.0


class JobRunner:
    """Queues jobs of one store, within the queue limits, for workers that claim them."""

    def __init__(self, store: TrialStore, settings) -> None:
        self.store = store
        self.settings = settings
        self._workers = None  # _Workers, or DaskWorkers (api/jobs/_dask.py)
        self._lock = threading.Lock()
        self._closing = False
        self._batch_lock = threading.Lock()  # the submissions waiting for a commit
        self._pending: list[_Submission] = []
        self._leading = False
        # submit_async: submissions of the event loop waiting for their batch, and its task
        self._loop_pending: list[tuple[_Submission, asyncio.Future]] = []
        self._loop_flush: asyncio.Task | None = None

    def _start_workers(self):
        """The workers (:class:`_Workers`, or ``DaskWorkers``), started on first use (None
        once closing)."""
        with self._lock:
            if self._workers is None and not self._closing:
                if self.settings.job_executor == "dask":
                    from ._dask import DaskWorkers

                    self._workers = DaskWorkers(self.store, self.settings)
                else:
                    self._workers = _Workers(self.store, self.settings)
            return self._workers

    def _wake(self) -> None:
        """Tell the workers that jobs were queued (once per committed batch)."""
        workers = self._start_workers()
        if workers is not None:
            workers.notify()

    def worker_pids(self) -> list[int]:
        """The process ids of the live worker processes (none in thread mode, or before use)."""
        workers = self._workers
        return [] if workers is None else workers.pids()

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

    @staticmethod
    def _row(kind: str, trial_id: str | None, params: dict, owner: str) -> tuple:
        return (secrets.token_hex(8), kind, trial_id,
                json.dumps(json_safe(params), allow_nan=False), utc_now(), owner)

    @staticmethod
    def _queued(row: tuple) -> dict:
        return {"job_id": row[0], "kind": row[1], "trial_id": row[2], "status": "queued",
                "progress": 0.0, "created": row[4], "started": None, "finished": None,
                "result_url": None, "error": None}

    def submit(self, kind: str, trial_id: str | None, params: dict, *,
               owner: str = "anonymous") -> dict:
        """Queue a job; return its public fields (status ``queued``).

        Raises :class:`TooManyJobs` when the queue (or ``owner``'s share of
        it) is full. The check and the insert are one transaction; the
        submissions of concurrent callers share it (group commit: one fsync
        for all of them, each answered once its row is durable).
        """
        row = self._row(kind, trial_id, params, owner)
        self._insert(_Submission(row, owner))
        self._wake()
        return self._queued(row)

    async def submit_async(self, kind: str, trial_id: str | None, params: dict, *,
                           owner: str = "anonymous", check=None) -> dict:
        """:meth:`submit` for the event loop: no request holds a thread while it waits.

        The submissions of concurrent requests are committed together by one
        worker thread per batch (the group commit of :meth:`submit`, without
        a thread and a wake-up per request), each answered once its row is
        durable. ``check`` (no arguments) runs in that thread before the
        insert and may raise to refuse the submission (NotFound, Conflict).
        The same thread wakes the workers once per batch, so a request
        cancelled meanwhile (its client gone) leaves no job unannounced.
        """
        row = self._row(kind, trial_id, params, owner)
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
        return self._queued(row)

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
        """Each submission's check, then one commit of those that passed and one wake-up
        (a worker thread). A wake-up that fails answers the batch's committed requests
        with its error (their jobs stay queued: the next server runs them)."""
        for submission in submissions:
            if submission.check is not None:
                try:
                    submission.check()
                except Exception as refusal:  # noqa: BLE001 (it answers that request)
                    submission.error = refusal
        passed = [submission for submission in submissions if submission.error is None]
        if not passed:
            return
        try:
            self._commit_batch(passed)
        except Exception:  # noqa: BLE001 (recorded on each submission by _commit_batch)
            return
        committed = [submission for submission in passed if submission.error is None]
        if committed:
            try:
                self._wake()
            except Exception as error:  # noqa: BLE001 (queued; a restart runs them)
                log.exception("%d jobs queued but no worker could be started", len(committed))
                for submission in committed:
                    submission.error = error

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
        """One transaction: each submission checked against the limits in order (the queue's
        length and its caller's active jobs, both counted in the table), then inserted; a
        failed transaction fails them all."""
        try:
            with self.store.transaction() as conn:
                queued = int(conn.execute("SELECT COUNT(*) FROM jobs WHERE status = 'queued'")
                             .fetchone()[0])
                active: dict[str, int] = {}
                for submission in batch:
                    owner = submission.owner
                    if owner not in active:
                        active[owner] = int(conn.execute(
                            "SELECT COUNT(*) FROM jobs WHERE owner = ? AND status IN (?, ?)",
                            (owner, *ACTIVE_JOB_STATES)).fetchone()[0])
                    refusal = self._refusal(queued, active[owner])
                    if refusal is not None:
                        submission.error = refusal
                        continue
                    conn.execute(
                        "INSERT INTO jobs (job_id, kind, trial_id, status, progress, params,"
                        " created, owner) VALUES (?, ?, ?, 'queued', 0, ?, ?, ?)", submission.row)
                    queued += 1
                    active[owner] += 1
        except BaseException as error:
            for submission in batch:
                if submission.error is None:
                    submission.error = error
            raise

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
        """After a restart: fail jobs left running, start the workers for those left queued.

        Returns ``(failed ids, queued ids)``.
        """
        with self.store.transaction() as conn:
            running = [r[0] for r in conn.execute(
                "SELECT job_id FROM jobs WHERE status = 'running'")]
            conn.execute(
                "UPDATE jobs SET status = 'failed', error = ?, finished = ? "
                "WHERE status = 'running'", (INTERRUPTED, utc_now()))
            queued = [r[0] for r in conn.execute(
                "SELECT job_id FROM jobs WHERE status = 'queued' ORDER BY created")]
        if queued:
            self._wake()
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
        """Stop the workers; queued jobs stay queued (the next server runs them).

        With ``wait`` running jobs finish first. Without it (a server going
        down) the jobs this runner's workers have running go back to
        ``queued`` and worker processes are terminated at once, so the
        server exits promptly and the next one runs those jobs again (their
        partial files are temporaries that recovery removes).
        """
        with self._lock:
            self._closing = True
            workers, self._workers = self._workers, None
        if workers is None:
            return
        workers.stop_claiming()  # no worker claims another job from here on
        if not wait:
            names = workers.names()
            with self.store.transaction() as conn:
                conn.executemany(
                    "UPDATE jobs SET status = 'queued', started = NULL, progress = 0, "
                    "worker = NULL WHERE worker = ? AND status = 'running'",
                    [(name,) for name in names])
        workers.close(wait)
