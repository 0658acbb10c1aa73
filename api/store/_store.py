"""The trial store: one directory per trial plus an SQLite index.

    <data>/index.sqlite                      metadata, summaries, jobs, keys (WAL)
    <data>/trials/<trial_id>/recording.h5    raw frames, immutable once written
    <data>/trials/<trial_id>/track-<n>.h5    each processing run, versioned
    <data>/trials/<trial_id>/fit-<n>.json    each fit, versioned

Files are written to a hidden temporary name in the same directory, fsynced and
published with a no-clobber link (see ``_atomic``), then the index is updated.
Files are the truth for what exists on disk; :meth:`TrialStore.recover` brings
the index back in line after a crash and :meth:`TrialStore.check` lists any
disagreement. Trial ids are server-generated tokens matching ``TRIAL_ID_RE``;
every path is built from a validated id, so nothing reaches outside the data
directory.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path

import h5py

import acquisition
from api.core import (
    Conflict,
    InvalidInput,
    NotFound,
    atomic_path,
    fsync_path,
    json_safe,
    read_fit_json,
    software_version,
    utc_now,
)

from ._recovery import check_store, recording_summary, recover_store
from ._versions import VersionedResults

TRIAL_ID_RE = re.compile(r"^[0-9a-f]{16}$")
TRIAL_ID_PATTERN = TRIAL_ID_RE.pattern

_SCHEMA = """
CREATE TABLE IF NOT EXISTS trials (
    trial_id TEXT PRIMARY KEY,
    created TEXT NOT NULL,
    projectile TEXT,
    medium TEXT,
    free_fall_cm REAL,
    mass_g REAL,
    meta TEXT NOT NULL,
    recording TEXT,
    meta_version INTEGER NOT NULL DEFAULT 1
);
CREATE TABLE IF NOT EXISTS trial_meta_history (
    trial_id TEXT NOT NULL REFERENCES trials (trial_id) ON DELETE CASCADE,
    meta_version INTEGER NOT NULL,
    replaced TEXT NOT NULL,
    meta TEXT NOT NULL,
    PRIMARY KEY (trial_id, meta_version)
);
CREATE INDEX IF NOT EXISTS trials_created ON trials (created);
CREATE TABLE IF NOT EXISTS tracks (
    trial_id TEXT NOT NULL REFERENCES trials (trial_id) ON DELETE CASCADE,
    version INTEGER NOT NULL,
    created TEXT NOT NULL,
    summary TEXT NOT NULL,
    PRIMARY KEY (trial_id, version)
);
CREATE TABLE IF NOT EXISTS fits (
    trial_id TEXT NOT NULL REFERENCES trials (trial_id) ON DELETE CASCADE,
    version INTEGER NOT NULL,
    created TEXT NOT NULL,
    summary TEXT NOT NULL,
    PRIMARY KEY (trial_id, version)
);
CREATE TABLE IF NOT EXISTS jobs (
    job_id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    trial_id TEXT,
    status TEXT NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    params TEXT NOT NULL,
    created TEXT NOT NULL,
    started TEXT,
    finished TEXT,
    result_url TEXT,
    error TEXT,
    owner TEXT,
    worker TEXT
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status);
CREATE TABLE IF NOT EXISTS api_keys (
    key_id TEXT PRIMARY KEY,
    key_hash TEXT NOT NULL UNIQUE,
    scope TEXT NOT NULL,
    label TEXT,
    created TEXT NOT NULL
);
"""

ACTIVE_JOB_STATES = ("queued", "running")

# A trial row with its versions and latest fit summary in one statement (the
# versions as "1,2,3"; their order is restored in Python, group_concat keeps none).
_TRIAL_COLUMNS = """
    trials.trial_id, trials.created, trials.meta, trials.recording, trials.meta_version,
    (SELECT group_concat(version) FROM tracks WHERE tracks.trial_id = trials.trial_id)
        AS track_versions,
    (SELECT group_concat(version) FROM fits WHERE fits.trial_id = trials.trial_id)
        AS fit_versions,
    (SELECT summary FROM fits WHERE fits.trial_id = trials.trial_id
        ORDER BY version DESC LIMIT 1) AS latest_fit
"""


class CorruptTrial(Conflict):
    """A trial whose index row cannot be read (its stored JSON does not parse or is not an
    object); 409, the detail says which part. Listings mark the trial instead."""


def _is_synthetic(meta: dict, recording: dict | None) -> bool:
    """Whether a trial's recording (or, before one, its metadata) comes from the synthetic camera."""
    if recording is not None:
        source = recording.get("source")
    else:
        camera = meta.get("camera")
        source = meta.get("source") or (camera.get("source") if isinstance(camera, dict) else None)
    return str(source or "").startswith("synthetic")


def _stored_object(text, what: str, problems: list[str], *, required: bool) -> dict | None:
    """A JSON object stored in the index, or None with the reason appended to ``problems``."""
    if text is None:
        if required:
            problems.append(f"{what} is missing")
        return None
    try:
        value = json.loads(text)
    except (TypeError, ValueError, RecursionError) as error:
        problems.append(f"{what} is not valid JSON ({type(error).__name__}: {str(error)[:120]})")
        return None
    if not isinstance(value, dict):
        problems.append(f"{what} is not a JSON object (got {type(value).__name__})")
        return None
    return value


def _versions(text, what: str, problems: list[str]) -> list[int]:
    if not text:
        return []
    try:
        return sorted(int(part) for part in str(text).split(","))
    except ValueError:
        problems.append(f"{what} are not integers")
        return []


_LOCK_POLL_S = (0.0002, 0.005)  # first and longest pause between tries of the write lock
_LOCK_TIMEOUT_S = 30.0


def _begin_immediate(conn: sqlite3.Connection) -> None:
    """BEGIN IMMEDIATE, polling the write lock (see :meth:`TrialStore.transaction`)."""
    conn.execute("PRAGMA busy_timeout=0")
    try:
        pause, deadline = _LOCK_POLL_S[0], time.monotonic() + _LOCK_TIMEOUT_S
        while True:
            try:
                conn.execute("BEGIN IMMEDIATE")
                return
            except sqlite3.OperationalError as error:
                if "locked" not in str(error) or time.monotonic() > deadline:
                    raise
            time.sleep(pause)
            pause = min(2.0 * pause, _LOCK_POLL_S[1])
    finally:
        conn.execute("PRAGMA busy_timeout=30000")


def check_trial_id(trial_id: object) -> str:
    """Return ``trial_id`` if it is a well-formed id, else raise :class:`NotFound`."""
    if not isinstance(trial_id, str) or TRIAL_ID_RE.fullmatch(trial_id) is None:
        raise NotFound(f"unknown trial {trial_id!r}")
    return trial_id


class TrialStore(VersionedResults):
    """Trials, recordings, versioned tracks and fits under one data directory.

    Safe to use from several threads and processes at once: each call opens
    its own SQLite connection (WAL mode, 30 s busy timeout).
    """

    def __init__(self, data_dir: str | os.PathLike) -> None:
        self.data_dir = Path(data_dir).resolve()
        self.trials_dir = self.data_dir / "trials"
        self.trials_dir.mkdir(parents=True, exist_ok=True)
        self.index_path = self.data_dir / "index.sqlite"
        self._local = threading.local()
        with self.connect() as conn:
            conn.execute("PRAGMA journal_mode=WAL")
            conn.executescript(_SCHEMA)
            columns = {row[1] for row in conn.execute("PRAGMA table_info(trials)")}
            if "meta_version" not in columns:  # an index made before metadata versions
                conn.execute("ALTER TABLE trials ADD COLUMN meta_version INTEGER NOT NULL"
                             " DEFAULT 1")
            columns = {row[1] for row in conn.execute("PRAGMA table_info(jobs)")}
            for column in ("owner", "worker"):  # an index made before workers claimed jobs
                if column not in columns:
                    conn.execute(f"ALTER TABLE jobs ADD COLUMN {column} TEXT")
            # the queue by caller in claim order, and each caller's active jobs (api.jobs)
            conn.execute("CREATE INDEX IF NOT EXISTS jobs_queue ON jobs (status, owner, created)")

    # -- index plumbing -------------------------------------------------------
    def _open_connection(self) -> sqlite3.Connection:
        conn = sqlite3.connect(self.index_path, timeout=30.0, isolation_level=None)
        try:
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA busy_timeout=30000")
            conn.execute("PRAGMA foreign_keys=ON")
            conn.execute("PRAGMA synchronous=FULL")
        except BaseException:
            conn.close()
            raise
        return conn

    @contextmanager
    def connect(self) -> Iterator[sqlite3.Connection]:
        """An autocommit connection to the index.

        Each thread keeps one connection and reuses it (opening one and
        setting its pragmas costs ~0.15 ms, as much as a trial's read); a
        nested call gets a fresh one, closed afterwards. A connection is
        handed back outside any transaction: one left open is rolled back,
        and one that cannot be is closed.
        """
        local = self._local
        if getattr(local, "pid", None) != os.getpid():  # new thread, or a forked child
            local.conn, local.busy, local.pid = None, False, os.getpid()
        if local.busy:  # nested: a connection of its own, closed afterwards
            conn = self._open_connection()
            try:
                yield conn
            finally:
                conn.close()
            return
        conn = local.conn
        if conn is None:
            conn = local.conn = self._open_connection()
        local.busy = True
        try:
            yield conn
        finally:
            local.busy = False
            if conn.in_transaction:
                try:
                    conn.execute("ROLLBACK")
                except sqlite3.Error:
                    local.conn = None
                    conn.close()

    @contextmanager
    def transaction(self, *, durable: bool = True) -> Iterator[sqlite3.Connection]:
        """A write transaction (BEGIN IMMEDIATE), committed on success.

        The write lock is polled every 0.2-5 ms (up to 30 s, then "database
        is locked"): SQLite's own busy handler sleeps up to 100 ms between
        tries, so a writer waiting behind a short transaction of another
        process (a job worker's) would idle long after the lock is free.

        ``durable=False`` commits without waiting for the disk (WAL with
        ``synchronous=NORMAL``: atomic and consistent, but a power cut may
        undo it; the next durable commit makes it durable too). It is for
        writes whose loss is harmless, a job's claim and progress, so that
        a worker holds the write lock for microseconds, not an fsync.
        """
        with self.connect() as conn:
            if not durable:
                conn.execute("PRAGMA synchronous=NORMAL")
            try:
                _begin_immediate(conn)
                try:
                    yield conn
                except BaseException:
                    conn.execute("ROLLBACK")
                    raise
                conn.execute("COMMIT")
            finally:
                if not durable:
                    conn.execute("PRAGMA synchronous=FULL")

    def trial_dir(self, trial_id: str) -> Path:
        """The directory of a trial (the id is validated first)."""
        return self.trials_dir / check_trial_id(trial_id)

    def _require_trial(self, conn: sqlite3.Connection, trial_id: str) -> sqlite3.Row:
        row = conn.execute(
            "SELECT * FROM trials WHERE trial_id = ?", (check_trial_id(trial_id),)
        ).fetchone()
        if row is None:
            raise NotFound(f"unknown trial {trial_id!r}")
        return row

    # -- trials -----------------------------------------------------------
    def create_trial(self, meta: dict) -> str:
        """Store a new trial's metadata; return its server-generated id."""
        meta = json_safe(meta)
        projectile = meta.get("projectile") or {}
        medium = meta.get("medium") or {}
        trial_id = secrets.token_hex(8)
        directory = self.trials_dir / trial_id
        directory.mkdir()
        fsync_path(self.trials_dir)
        with self.transaction() as conn:
            conn.execute(
                "INSERT INTO trials (trial_id, created, projectile, medium, free_fall_cm,"
                " mass_g, meta) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (
                    trial_id,
                    utc_now(),
                    projectile.get("slug") if isinstance(projectile, dict) else None,
                    medium.get("slug") if isinstance(medium, dict) else None,
                    meta.get("free_fall_cm"),
                    projectile.get("mass_g") if isinstance(projectile, dict) else None,
                    json.dumps(meta, allow_nan=False),
                ),
            )
        return trial_id

    @staticmethod
    def trial_from_row(row: sqlite3.Row) -> dict:
        """A trial from one of :meth:`trial_rows`; ``error`` says what in it cannot be read
        (None when nothing): such parts are given as empty (meta {}, recording None...).

        A function of the row alone: equal rows give equal trials (the HTTP
        listing keeps each row's JSON by the row's values).
        """
        problems: list[str] = []
        meta = _stored_object(row["meta"], "the stored metadata (meta)", problems, required=True)
        recording = _stored_object(row["recording"], "the stored recording summary", problems,
                                   required=False)
        latest_fit = _stored_object(row["latest_fit"], "the latest fit's stored summary",
                                    problems, required=False)
        try:
            meta_version = int(row["meta_version"])
        except (TypeError, ValueError):
            problems.append(f"meta_version is not an integer ({row['meta_version']!r})")
            meta_version = 1
        if latest_fit is not None:  # summaries indexed before the fit vocabulary said k, d1, ...
            latest_fit = read_fit_json(latest_fit)
            latest_fit["stale"] = latest_fit.get("meta_version", 1) != meta_version
        meta = {} if meta is None else meta
        return {
            "trial_id": row["trial_id"],
            "created": row["created"],
            "meta": meta,
            "meta_version": meta_version,
            "synthetic": _is_synthetic(meta, recording),
            "recording": recording,
            "tracks": _versions(row["track_versions"], "the track versions", problems),
            "fits": _versions(row["fit_versions"], "the fit versions", problems),
            "latest_fit": latest_fit,
            "error": "; ".join(problems) or None,
        }

    def update_trial_meta(self, trial_id: str, meta: dict) -> int:
        """Replace a trial's metadata, keeping the previous version; return the new version.

        The previous metadata go to the history (:meth:`meta_history`);
        tracks and fits made under them are then ``stale`` (409 while a job
        works on the trial).
        """
        meta = json_safe(meta)
        projectile = meta.get("projectile") or {}
        medium = meta.get("medium") or {}
        with self.transaction() as conn:
            row = self._require_trial(conn, trial_id)
            self._refuse_busy(conn, trial_id)
            version = int(row["meta_version"])
            conn.execute(
                "INSERT INTO trial_meta_history (trial_id, meta_version, replaced, meta)"
                " VALUES (?, ?, ?, ?)", (trial_id, version, utc_now(), row["meta"]))
            conn.execute(
                "UPDATE trials SET meta = ?, meta_version = ?, projectile = ?, medium = ?,"
                " free_fall_cm = ?, mass_g = ? WHERE trial_id = ?",
                (json.dumps(meta, allow_nan=False), version + 1,
                 projectile.get("slug") if isinstance(projectile, dict) else None,
                 medium.get("slug") if isinstance(medium, dict) else None,
                 meta.get("free_fall_cm"),
                 projectile.get("mass_g") if isinstance(projectile, dict) else None, trial_id))
        return version + 1

    def meta_history(self, trial_id: str) -> list[dict]:
        """Every metadata version of a trial, oldest first: meta_version, meta, replaced
        (when it was superseded; None for the current one)."""
        with self.connect() as conn:
            row = self._require_trial(conn, trial_id)
            old = conn.execute(
                "SELECT meta_version, replaced, meta FROM trial_meta_history WHERE trial_id = ?"
                " ORDER BY meta_version", (trial_id,)).fetchall()
        history = [{"meta_version": r["meta_version"], "replaced": r["replaced"],
                    "meta": json.loads(r["meta"])} for r in old]
        history.append({"meta_version": int(row["meta_version"]), "replaced": None,
                        "meta": json.loads(row["meta"])})
        return history

    @staticmethod
    def _refuse_busy(conn: sqlite3.Connection, trial_id: str) -> None:
        busy = conn.execute(
            "SELECT job_id FROM jobs WHERE trial_id = ? AND status IN (?, ?)",
            (trial_id, *ACTIVE_JOB_STATES),
        ).fetchone()
        if busy is not None:
            raise Conflict(f"trial {trial_id!r} has an active job {busy[0]!r}")

    def read_trial(self, trial_id: str) -> dict:
        """A trial's id, creation time, metadata, recording summary and versions.

        Raises :class:`NotFound` for an unknown id and :class:`CorruptTrial`
        (409) when the trial's index row cannot be read, saying what is wrong.
        """
        with self.connect() as conn:
            row = conn.execute(f"SELECT {_TRIAL_COLUMNS} FROM trials WHERE trial_id = ?",
                               (check_trial_id(trial_id),)).fetchone()
        if row is None:
            raise NotFound(f"unknown trial {trial_id!r}")
        trial = self.trial_from_row(row)
        if trial["error"] is not None:
            raise CorruptTrial(f"trial {trial_id!r} cannot be read from the index: "
                               f"{trial['error']}; correct or delete it")
        del trial["error"]
        return trial

    @staticmethod
    def _filters(filters: dict) -> tuple[str, list]:
        clauses, values = [], []
        columns = {
            "projectile": "projectile = ?",
            "medium": "medium = ?",
            "created_after": "created >= ?",
            "created_before": "created < ?",
            "free_fall_min_cm": "free_fall_cm >= ?",
            "free_fall_max_cm": "free_fall_cm <= ?",
        }
        for name, value in filters.items():
            if value is None:
                continue
            if name == "fit_status":  # the latest fit's verdict
                clauses.append(
                    "(SELECT json_extract(f.summary, '$.status') FROM fits f WHERE f.trial_id"
                    " = trials.trial_id ORDER BY f.version DESC LIMIT 1) IS ?")
                values.append(value)
            elif name == "synthetic":
                clauses.append("COALESCE(json_extract(recording, '$.source'), json_extract(meta,"
                               " '$.source'), '') " + ("" if value else "NOT ") + "LIKE 'synthetic%'")
            elif name == "has_recording":
                clauses.append("recording IS NOT NULL" if value else "recording IS NULL")
            elif name in columns:
                clauses.append(columns[name])
                values.append(value.isoformat() if isinstance(value, datetime) else value)
            else:
                raise TypeError(f"unknown trial filter {name!r}")
        where = (" WHERE " + " AND ".join(clauses)) if clauses else ""
        return where, values

    def list_trials(self, *, limit: int = 100, offset: int = 0, **filters) -> list[dict]:
        """Trials matching ``filters`` (projectile, medium, created_after,
        created_before, free_fall_min_cm, free_fall_max_cm, has_recording,
        fit_status: the latest fit's verdict, synthetic), oldest first.

        One statement for the page. A trial whose index row cannot be read
        is listed all the same, with ``error`` saying what is wrong (None
        for every other trial) and the unreadable parts empty.
        """
        return [self.trial_from_row(row)
                for row in self.trial_rows(limit=limit, offset=offset, **filters)]

    def trial_rows(self, *, limit: int = 100, offset: int = 0, **filters) -> list[sqlite3.Row]:
        """The index rows of :meth:`list_trials` (one statement), each made a trial by
        :meth:`trial_from_row`; a row's values are the whole of what its trial says."""
        where, values = self._filters(filters)
        with self.connect() as conn:
            return conn.execute(
                f"SELECT {_TRIAL_COLUMNS} FROM trials{where} ORDER BY created, trial_id"
                " LIMIT ? OFFSET ?",
                (*values, int(limit), int(offset)),
            ).fetchall()

    def count_trials(self, **filters) -> int:
        """How many trials match ``filters`` (as in :meth:`list_trials`)."""
        where, values = self._filters(filters)
        with self.connect() as conn:
            return int(conn.execute(f"SELECT COUNT(*) FROM trials{where}", values).fetchone()[0])

    def delete_trial(self, trial_id: str) -> None:
        """Delete a trial, its files and index rows (409 while a job works on it)."""
        with self.transaction() as conn:
            self._require_trial(conn, trial_id)
            self._refuse_busy(conn, trial_id)
            conn.execute("DELETE FROM trials WHERE trial_id = ?", (trial_id,))
        directory = self.trial_dir(trial_id)
        if directory.exists():
            trash = self.trials_dir / f".deleted-{trial_id}-{secrets.token_hex(4)}"
            os.replace(directory, trash)
            fsync_path(self.trials_dir)
            shutil.rmtree(trash, ignore_errors=True)

    # -- recordings ---------------------------------------------------------
    def recording_path(self, trial_id: str) -> Path:
        """Path of a trial's recording file (raises :class:`NotFound` if none)."""
        with self.connect() as conn:
            self._require_trial(conn, trial_id)
        path = self.trial_dir(trial_id) / "recording.h5"
        if not path.is_file():
            raise NotFound(f"trial {trial_id!r} has no recording")
        return path

    def put_recording(self, trial_id: str, recording, *, replace: bool = False) -> dict:
        """Store a trial's raw recording once (``Conflict`` if it has one), or replace it.

        ``replace=True`` is the explicit, versioned correction: the current
        ``recording.h5`` is kept, unchanged, as ``recording-<n>.h5`` (n = 1,
        2, ... per replacement), the new one takes its place, and the trial's
        metadata get a new version (``recording_version``), so tracks and
        fits of the old recording are stale. Raw data are never rewritten.
        Returns the recording summary kept in the index (with
        ``recording_version``).
        """
        trial = self.read_trial(trial_id)
        if trial["recording"] is not None and not replace:
            raise Conflict(f"trial {trial_id!r} already has a recording; replace it explicitly"
                           " (replace=True keeps the old one as recording-<n>.h5)")
        frames = getattr(recording, "frames", None)
        if frames is None or getattr(frames, "ndim", 0) != 3:
            raise InvalidInput("`recording.frames` must be an (n, rows, cols) array")
        if trial["recording"] is not None:  # no replacement under a running job
            with self.connect() as conn:
                self._refuse_busy(conn, trial_id)
        directory = self.trial_dir(trial_id)
        final = directory / "recording.h5"
        previous = int((trial["recording"] or {}).get("recording_version", 1))
        version = previous + 1 if trial["recording"] is not None else 1
        try:
            with atomic_path(final, exclusive=trial["recording"] is None) as tmp:
                recording.save(tmp)
                with h5py.File(tmp, "a") as handle:
                    entry = handle.require_group("entry")
                    entry.attrs["NX_class"] = "NXentry"
                    entry.attrs["trial_id"] = trial_id
                    entry.attrs["created"] = utc_now()
                    entry.attrs["software_version"] = software_version()
                    entry.attrs["recording_version"] = version
                summary = recording_summary(recording, tmp.stat().st_size)
                summary["recording_version"] = version
                if trial["recording"] is not None:  # keep the old file before publishing
                    os.link(final, directory / f"recording-{previous}.h5")
                    fsync_path(directory)
        except FileNotFoundError:
            self.read_trial(trial_id)  # deleted while we wrote: NotFound
            raise
        # The file is published first (no-clobber link), then indexed: a crash
        # in between leaves a complete file that recover() indexes again.
        with self.transaction() as conn:
            self._require_trial(conn, trial_id)
            conn.execute(
                "UPDATE trials SET recording = ? WHERE trial_id = ?",
                (json.dumps(summary, allow_nan=False), trial_id),
            )
        if trial["recording"] is not None:
            self.update_trial_meta(trial_id, {**self.read_trial(trial_id)["meta"],
                                              "recording_version": version})
        return summary

    def recording_versions(self, trial_id: str) -> list[str]:
        """File names of a trial's replaced recordings (``recording-<n>.h5``), oldest first."""
        directory = self.trial_dir(trial_id)
        self.read_trial(trial_id)
        names = [p.name for p in directory.glob("recording-*.h5")]
        return sorted(names, key=lambda name: int(name.split("-")[1].split(".")[0]))

    def read_recording(self, trial_id: str):
        """A trial's ``acquisition.Recording``."""
        return acquisition.read_recording(self.recording_path(trial_id))

    # -- crash recovery -------------------------------------------------------
    def check(self) -> list[str]:
        """Every disagreement between the index and the files (empty when consistent)."""
        return check_store(self)

    def recover(self) -> list[str]:
        """Bring the index in line with the files after a crash; return what was done."""
        return recover_store(self)
