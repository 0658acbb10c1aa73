"""Jobs as tasks on an existing Dask distributed cluster (``job_executor = "dask"``).

The queue stays the jobs table: a task on the cluster, :func:`drain_queue`,
claims queued jobs and runs them (the same :func:`_claim` and :func:`_work`
as a local worker process) until none is left or the server asks it to
stop, then ends. The server keeps at most ``job_workers`` such tasks in
flight (:class:`DaskWorkers`): a committed batch starts one if fewer run,
and a task that ends starts another while jobs are queued. The cluster's
workers must see ``data_dir`` at the same path (a shared file system), and
need the dask extra (``pip install 'impactlab[dask]'``).

What differs from local worker processes:

- A task that fails (its Dask worker died, or the claim itself raised)
  fails the job it had claimed, "worker died: ...", once; the next task
  goes on with the queue. Dask may run a task again after its worker died:
  the new attempt first fails what the old one left running.
- Cancellation and the time budget are checked at each progress report
  (tasks run in Dask's worker threads, where no SIGALRM ticks), so a job
  stops at its next report.
- The server going down (``shutdown(wait=False)``) puts its tasks' running
  jobs back in the queue and sets a Dask ``Event`` that the tasks read
  between jobs; the next server runs those jobs again.
"""

from __future__ import annotations

import logging
import os
import secrets
import threading

from api.store import TrialStore

from ._reprocess import _dask_client
from ._runner import _claim, _fail_claimed, _unclaim, _work

log = logging.getLogger("impactlab.jobs")


def _stop_requested(name: str | None) -> bool:
    if name is None:
        return False
    from distributed import Event

    return Event(name).is_set()


def drain_queue(data_dir: str, worker: str, timeout_s: float, stop_event: str | None = None,
                max_jobs: int = 10_000) -> int:
    """A Dask task: claim and run queued jobs as ``worker`` until none is left; how many ran.

    Stops early when the Dask ``Event`` named ``stop_event`` is set (the
    server going down) and after ``max_jobs`` (the server starts another
    task while jobs remain).
    """
    store = TrialStore(data_dir)
    # an earlier attempt of this task died with a job
    _fail_claimed(store, worker, "worker died (the Dask task ran again)")
    done = 0
    while done < max_jobs and not _stop_requested(stop_event):
        row = _claim(store, worker)
        if row is None:
            break
        if _stop_requested(stop_event):  # stopped during the claim (after the requeue, maybe)
            _unclaim(store, row["job_id"], worker)
            break
        _work(store, row, timeout_s)
        done += 1
    return done


class DaskWorkers:
    """At most ``job_workers`` :func:`drain_queue` tasks in flight on the cluster."""

    def __init__(self, store: TrialStore, settings) -> None:
        self.store, self.settings = store, settings
        self.client = _dask_client(settings.job_scheduler, "job_executor 'dask'")
        self.prefix = f"impactlab-jobs-{os.getpid()}-{secrets.token_hex(3)}"
        self.stop_event = f"{self.prefix}-stop"
        self.count = 0
        self.lock = threading.Lock()
        self.futures: dict[str, object] = {}  # task (worker) name -> future
        self.closing = False

    def notify(self) -> None:
        """Jobs were queued: start a task if fewer than ``job_workers`` run."""
        with self.lock:
            if self.closing or len(self.futures) >= self.settings.job_workers:
                return
            self.count += 1
            name = f"{self.prefix}-{self.count}"
            future = self.client.submit(drain_queue, str(self.store.data_dir), name,
                                        float(self.settings.job_timeout_s), self.stop_event,
                                        key=name, pure=False)
            self.futures[name] = future
        future.add_done_callback(lambda done, name=name: self._ended(name, done))

    def _ended(self, name: str, future) -> None:
        """A task ended: fail its job if it failed; go on while jobs are queued."""
        with self.lock:
            self.futures.pop(name, None)
            closing = self.closing
        if closing:
            return
        if future.status != "finished":
            try:
                error = repr(future.exception(timeout=5))
            except BaseException as why:  # noqa: BLE001 (cancelled, or the client is gone)
                error = repr(why)
            ids = _fail_claimed(self.store, name, f"worker died: {error}")
            log.warning("Dask job task %s failed (%s)%s", name, error,
                        f"; job {ids[0]} failed" if ids else "")
        with self.store.connect() as conn:
            queued = conn.execute("SELECT 1 FROM jobs WHERE status = 'queued' LIMIT 1").fetchone()
        if queued is not None:
            self.notify()

    def names(self) -> list[str]:
        with self.lock:
            return list(self.futures)

    def pids(self) -> list[int]:
        return []  # on the cluster's machines

    def stop_claiming(self) -> None:
        with self.lock:
            self.closing = True
        try:
            from distributed import Event

            Event(self.stop_event, client=self.client).set()
        except Exception as error:  # noqa: BLE001 (the cluster is gone: nothing claims)
            log.warning("could not tell the Dask job tasks to stop: %r", error)

    def close(self, wait: bool) -> None:
        """Stop: after the tasks' current jobs (``wait``), or at once (tasks cancelled)."""
        self.stop_claiming()
        with self.lock:
            futures = list(self.futures.values())
        try:
            if wait:
                from distributed import wait as wait_for

                wait_for(futures, timeout=float(self.settings.job_timeout_s) + 5.0)
            else:
                self.client.cancel(futures)
        except Exception as error:  # noqa: BLE001 (shutting down either way)
            log.warning("Dask job tasks did not end cleanly: %r", error)
        finally:
            self.client.close()
