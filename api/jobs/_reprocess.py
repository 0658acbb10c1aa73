"""Re-run velocimetry and the fits that depend on it over many stored trials.

Each trial gets a new track version (and a fit of it) made with the given
settings; raw recordings are never touched. Work runs serially, on local
processes, or on an existing Dask distributed cluster. A run is resumable:

- the run's identity is the hash of its settings and fit model
  (:func:`settings_hash`);
- a journal ``<data>/reprocess/<hash>.json`` (written atomically after every
  finished trial) records each finished trial's track and fit versions;
- a trial is finished when a track whose provenance (the settings
  ``process_trial`` recorded) hashes to the same settings exists, checked in
  the store itself, so a trial whose track was written just before a crash
  is not processed twice, and a fit of that track exists.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from tqdm.auto import tqdm

from api.core import json_safe, software_version, utc_now, write_json_atomic
from api.pipeline import fit_stored_trial, process_trial
from api.store import TrialStore

from ._pool import spawn_pool

JOURNAL_DIR = "reprocess"


def settings_hash(settings: dict | None, model: str | None = None) -> str:
    """A short stable hash of processing settings (and the fit model, if given)."""

    payload = {"settings": json_safe(settings or {})}
    if model is not None:
        payload["model"] = model
    canonical = json.dumps(
        payload,
        sort_keys=True, separators=(",", ":"), allow_nan=False,
    )
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:16]


@dataclass(frozen=True)
class TrialOutcome:
    """What happened to one trial in a reprocess run."""

    trial_id: str
    status: str  # "done" (processed now), "skipped" (already finished), "failed"
    track_version: int | None = None
    fit_version: int | None = None
    error: str | None = None


@dataclass
class ReprocessReport:
    """The outcome of :func:`run_reprocess`, one entry per selected trial."""

    settings: dict
    settings_hash: str
    journal_path: Path
    outcomes: list[TrialOutcome] = field(default_factory=list)

    def count(self, status: str) -> int:
        return sum(1 for outcome in self.outcomes if outcome.status == status)

    def to_dict(self) -> dict:
        return {
            "settings": self.settings,
            "settings_hash": self.settings_hash,
            "journal": str(self.journal_path),
            "done": self.count("done"),
            "skipped": self.count("skipped"),
            "failed": self.count("failed"),
            "trials": [outcome.__dict__ for outcome in self.outcomes],
        }


# -- store checks (run inside workers too) -----------------------------------
def _provenance_hash(provenance: dict | None) -> str | None:
    """Settings hash of a stored track (from the settings ``process_trial`` recorded)."""
    provenance = provenance or {}
    if "requested_settings" not in provenance:
        return None
    return settings_hash(provenance["requested_settings"])


def finished_track(store, trial_id: str, track_hash: str) -> int | None:
    """The newest track version of ``trial_id`` whose settings hash is ``track_hash``."""
    for version in reversed(store.list_tracks(trial_id)):
        if _provenance_hash(store.read_track(trial_id, version).get("provenance")) == track_hash:
            return version
    return None


def fit_of_track(store, trial_id: str, track_version: int, model: str = "auto") -> int | None:
    """The newest fit version of ``trial_id`` made from ``track_version`` with ``model``."""
    for version in reversed(store.list_fits(trial_id)):
        fit = store.read_fit(trial_id, version)
        provenance = fit.get("provenance") or {}
        made_from = fit.get("track_version", provenance.get("track_version"))
        if made_from == track_version and provenance.get("model", "auto") == model:
            return version
    return None


def reprocess_trial(data_dir: str, trial_id: str, settings: dict, model: str = "auto") -> dict:
    """Worker: make (or find) the trial's track with ``settings`` and its fit.

    Opens its own :class:`TrialStore`, so it runs in any process or thread.
    Returns ``{"trial_id", "track_version", "fit_version", "redone"}``;
    ``redone`` is False when both the track and its fit existed already.
    """

    store = TrialStore(data_dir)
    track_version = finished_track(store, trial_id, settings_hash(settings))
    redone = track_version is None
    if track_version is None:
        track_version = process_trial(store, trial_id, settings=settings)
    fit_version = fit_of_track(store, trial_id, track_version, model)
    refitted = fit_version is None
    if fit_version is None:
        fit_version = fit_stored_trial(store, trial_id, track_version=track_version, model=model)
    return {
        "trial_id": trial_id,
        "track_version": int(track_version),
        "fit_version": int(fit_version),
        "redone": redone or refitted,
    }


# -- journal -----------------------------------------------------------------
def journal_path(data_dir: Path, run_hash: str) -> Path:
    return Path(data_dir) / JOURNAL_DIR / f"{run_hash}.json"


def read_journal(path: Path) -> dict:
    """The journal at ``path`` (an empty one if it does not exist yet)."""
    if not path.is_file():
        return {"trials": {}}
    return json.loads(path.read_text(encoding="utf-8"))


def _write_journal(path: Path, journal: dict) -> None:

    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, json_safe(journal), exclusive=False)


@contextmanager
def _run_lock(path: Path):
    """Hold ``<journal>.lock`` for the run: one run per settings and store at a time.

    An advisory ``flock`` (released by the OS if the process dies); where
    ``fcntl`` does not exist the run goes ahead unlocked.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_suffix(".lock"), "a+") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RuntimeError(
                "another `impactlab reprocess` with these settings is running on this store"
                f" (lock {path.with_suffix('.lock')})"
            ) from None
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


# -- executors -----------------------------------------------------------------
class _SerialExecutor:
    """Runs each call at submit time (no pool): deterministic, for n_workers=1."""

    def submit(self, fn, *args):
        future = Future()
        try:
            future.set_result(fn(*args))
        except Exception as error:  # the trial's failure is its outcome
            future.set_exception(error)
        return future

    def shutdown(self, cancel_futures=True):
        pass


def _dask_client(address: str, needed_by: str = "`--scheduler`"):
    try:
        from distributed import Client
    except ImportError as error:
        raise RuntimeError(
            f"{needed_by} needs the optional dask extra: pip install 'impactlab[dask]'"
        ) from error
    try:
        return Client(address, set_as_default=False, timeout="10s")
    except (OSError, TimeoutError) as error:
        raise RuntimeError(f"cannot reach the Dask scheduler at {address!r}: {error}") from error


def _run_local(tasks, n_workers, on_result):
    """Run ``tasks`` (callable, args) on ``n_workers`` processes, yielding as done."""
    if n_workers <= 1:
        executor = _SerialExecutor()
        for task in tasks:
            future = executor.submit(*task)
            on_result(task, future)
        return
    executor = spawn_pool(n_workers)
    try:
        pending = {executor.submit(*task): task for task in tasks}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                on_result(pending.pop(future), future)
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


def _run_dask(tasks, address, on_result):
    client = _dask_client(address)  # a clear error first if dask is missing
    from distributed import as_completed

    try:
        futures = {}
        for task in tasks:
            future = client.submit(*task, pure=False)
            futures[future.key] = (future, task)
        with client.as_current():  # as_completed looks the client up
            for future in as_completed([f for f, _ in futures.values()]):
                on_result(futures[future.key][1], future)
    finally:
        client.close()


# -- the run ---------------------------------------------------------------------
def run_reprocess(
    store,
    trial_ids: Sequence[str],
    settings: dict | None = None,
    *,
    model: str = "auto",
    n_workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
    on_outcome: Callable[[TrialOutcome], None] | None = None,
) -> ReprocessReport:
    """Reprocess ``trial_ids`` of ``store`` with ``settings``; resumable.

    Parameters
    ----------
    store : TrialStore
    trial_ids : sequence of str
        The trials (see :func:`select_trials`).
    settings : dict or None
        ``velocimetry.track`` settings: ``{"preset": ..., <field>: value}``.
    model : str
        Fit model passed to ``fit_stored_trial``.
    n_workers : int
        Local processes (1: serially in this process). Ignored with ``scheduler``.
    scheduler : str or None
        Address of a running Dask distributed scheduler (``tcp://host:8786``).
    progress : bool
        Show a tqdm progress bar (on stderr).
    on_outcome : callable or None
        Called with each :class:`TrialOutcome` after the journal is updated.

    Returns
    -------
    ReprocessReport
        One outcome per trial: ``done``, ``skipped`` (finished by an earlier,
        interrupted run) or ``failed`` (with the error; retried next time).
    """

    if not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"`n_workers` must be an integer >= 1, got {n_workers!r}")
    settings = dict(settings or {})
    run_hash = settings_hash(settings, model)
    path = journal_path(store.data_dir, run_hash)
    journal = read_journal(path)
    journal.update({
        "settings": settings, "model": model, "settings_hash": run_hash,
        "software_version": software_version(),
    })
    journal.setdefault("started", utc_now())
    journal.setdefault("trials", {})
    report = ReprocessReport(settings=settings, settings_hash=run_hash, journal_path=path)

    todo = []
    for trial_id in trial_ids:
        entry = journal["trials"].get(trial_id)
        if entry and entry.get("status") == "done" and entry.get("track_version") in store.list_tracks(trial_id):
            report.outcomes.append(TrialOutcome(
                trial_id, "skipped", entry["track_version"], entry.get("fit_version")))
        else:
            todo.append(trial_id)

    bar = tqdm(total=len(trial_ids), initial=len(trial_ids) - len(todo), desc="reprocess",
               unit="trial", disable=not progress, leave=progress)

    def _record(task, future):
        trial_id = task[2]
        try:
            result = future.result()
        except Exception as error:  # a failed trial is reported, the run goes on
            outcome = TrialOutcome(trial_id, "failed", error=f"{type(error).__name__}: {error}")
            journal["trials"][trial_id] = {"status": "failed", "error": outcome.error,
                                           "finished": utc_now()}
        else:
            status = "done" if result["redone"] else "skipped"
            outcome = TrialOutcome(trial_id, status, result["track_version"], result["fit_version"])
            journal["trials"][trial_id] = {
                "status": "done", "track_version": result["track_version"],
                "fit_version": result["fit_version"], "finished": utc_now(),
            }
        journal["updated"] = utc_now()
        _write_journal(path, journal)
        report.outcomes.append(outcome)
        bar.update(1)
        if on_outcome is not None:
            on_outcome(outcome)

    tasks = [(reprocess_trial, str(store.data_dir), tid, settings, model) for tid in todo]
    try:
        with _run_lock(path):
            _write_journal(path, journal)
            if scheduler:
                _run_dask(tasks, scheduler, _record)
            else:
                _run_local(tasks, min(n_workers, max(len(tasks), 1)), _record)
    finally:
        bar.close()
    order = {tid: i for i, tid in enumerate(trial_ids)}
    report.outcomes.sort(key=lambda o: order.get(o.trial_id, len(order)))
    return report


def default_workers() -> int:
    """Local worker processes by default: 2 (or fewer on a one-core machine)."""
    return max(1, min(2, os.cpu_count() or 1))
