"""Versioned results of a trial: track-<n>.h5 and fit-<n>.json (a TrialStore mixin).

A version number is chosen inside the index's write transaction, above both
the indexed versions and any file already on disk (a writer that died after
publishing its file), so no version is ever written twice.
"""

from __future__ import annotations

import collections
import copy
import json
import os
import sqlite3
import threading

import numpy as np

from api.core import (
    InvalidInput,
    NotFound,
    atomic_path,
    fit_json,
    fit_summary,
    json_flagged,
    json_safe,
    read_fit_json,
    software_version,
    utc_now,
    write_json_atomic,
)

from ._recovery import VERSIONED_RE
from ._trackfile import read_track_file, write_track_file


class _TrackFiles:
    """The last parsed track files, by path and file identity (inode, mtime, size).

    A track file is written once (atomically, under a new version) and never
    changed, so a new read of one that was parsed recently (a new decimation
    or format of the same track) costs a ``stat`` instead of an HDF5 read; a
    replaced or re-created file has another identity and is read anew.
    Bounded by entries and bytes; each caller gets its own copy.
    """

    def __init__(self, max_entries: int = 16, max_bytes: int = 64 * 2**20) -> None:
        self.max_entries, self.max_bytes = max_entries, max_bytes
        self._entries: collections.OrderedDict = collections.OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    @staticmethod
    def _size(track: dict) -> int:
        return sum(v.nbytes for v in track.values() if isinstance(v, np.ndarray)) + 4096

    def read(self, path) -> dict:
        info = os.stat(path)  # FileNotFoundError as before for a missing file
        key = (str(path), info.st_ino, info.st_mtime_ns, info.st_size)
        with self._lock:
            track = self._entries.get(key)
            if track is not None:
                self._entries.move_to_end(key)
        if track is None:
            track = read_track_file(path)
            size = self._size(track)
            with self._lock:
                if size <= self.max_bytes and key not in self._entries:
                    self._entries[key] = track
                    self._bytes += size
                    while len(self._entries) > self.max_entries or self._bytes > self.max_bytes:
                        _, old = self._entries.popitem(last=False)
                        self._bytes -= self._size(old)
        return {key: value.copy() if isinstance(value, np.ndarray) else
                copy.deepcopy(value) if isinstance(value, (dict, list)) else value
                for key, value in track.items()}


TRACK_FILES = _TrackFiles()


class VersionedResults:
    """add/list/read of tracks and fits; needs TrialStore's index and paths."""

    def _next_version(self, conn: sqlite3.Connection, table: str, trial_id: str) -> int:
        indexed = conn.execute(
            f"SELECT COALESCE(MAX(version), 0) FROM {table} WHERE trial_id = ?", (trial_id,)
        ).fetchone()[0]
        kind = "track" if table == "tracks" else "fit"
        on_disk = [0]
        for path in self.trial_dir(trial_id).iterdir():
            match = VERSIONED_RE.match(path.name)
            if match and match.group(1) == kind:
                on_disk.append(int(match.group(2)))
        return max(int(indexed), max(on_disk)) + 1

    def _header(self, trial_id: str, version_key: str, version: int) -> dict:
        return {
            "trial_id": trial_id,
            "created": utc_now(),
            "software_version": software_version(),
            version_key: version,
        }

    def add_track(self, trial_id: str, track, provenance: dict, verdict: dict | None = None) -> int:
        """Store a new processing run of a trial; return its version (1, 2, ...).

        ``verdict`` (``{"status", "reasons"}``) is kept in the file and its
        status in the index summary.
        """
        with self.transaction() as conn:
            self._require_trial(conn, trial_id)
            version = self._next_version(conn, "tracks", trial_id)
            header = self._header(trial_id, "track_version", version)
            final = self.trial_dir(trial_id) / f"track-{version}.h5"
            with atomic_path(final) as tmp:
                summary = write_track_file(tmp, track, header=header, provenance=provenance,
                                           verdict=verdict)
            summary["meta_version"] = provenance.get("meta_version", 1)
            conn.execute(
                "INSERT INTO tracks (trial_id, version, created, summary) VALUES (?, ?, ?, ?)",
                (trial_id, version, header["created"], json.dumps(summary, allow_nan=False)),
            )
        return version

    def _resolve_version(self, table: str, trial_id: str, version: int | None) -> int:
        with self.connect() as conn:
            self._require_trial(conn, trial_id)
            if version is None:
                row = conn.execute(
                    f"SELECT MAX(version) FROM {table} WHERE trial_id = ?", (trial_id,)
                ).fetchone()
            else:
                row = conn.execute(
                    f"SELECT version FROM {table} WHERE trial_id = ? AND version = ?",
                    (trial_id, int(version)),
                ).fetchone()
        kind = "track" if table == "tracks" else "fit"
        if row is None or row[0] is None:
            which = "any" if version is None else f"{kind} version {version}"
            raise NotFound(f"trial {trial_id!r} has no {which if version else kind + 's'}")
        return int(row[0])

    def list_tracks(self, trial_id: str) -> list[int]:
        """Versions of a trial's tracks, ascending."""
        return self.read_trial(trial_id)["tracks"]

    def track_summaries(self, trial_id: str, table: str = "tracks") -> list[dict]:
        """Index summaries of a trial's tracks (or fits), each with version and created."""
        with self.connect() as conn:
            self._require_trial(conn, trial_id)
            rows = conn.execute(
                f"SELECT version, created, summary FROM {table} WHERE trial_id = ?"
                " ORDER BY version",
                (trial_id,),
            ).fetchall()
            current = int(self._require_trial(conn, trial_id)["meta_version"])
        out = []
        for r in rows:
            summary = {"version": r["version"], "created": r["created"], **json.loads(r["summary"])}
            if table == "fits":  # summaries indexed before the fit vocabulary said k, d1, ...
                summary = read_fit_json(summary)
            summary["stale"] = summary.get("meta_version", 1) != current
            out.append(summary)
        return out

    def _current_meta_version(self, trial_id: str) -> int:
        with self.connect() as conn:
            return int(self._require_trial(conn, trial_id)["meta_version"])

    def read_track(self, trial_id: str, version: int | None = None) -> dict:
        """A track (latest if ``version`` is None): arrays t_s, z_cm, v_cm_s,
        a_cm_s2, z_err_cm, v_err_cm_s, a_err_cm_s2, valid, plus settings,
        quality, provenance, verdict, cm_per_px, version, created, trial_id,
        meta_version (of the trial metadata it used) and stale (they changed since)."""
        version = self._resolve_version("tracks", trial_id, version)
        track = TRACK_FILES.read(self.trial_dir(trial_id) / f"track-{version}.h5")
        track["meta_version"] = (track.get("provenance") or {}).get("meta_version", 1)
        track["stale"] = track["meta_version"] != self._current_meta_version(trial_id)
        return track

    def add_fit(self, trial_id: str, fit: dict, provenance: dict) -> int:
        """Store a new fit of a trial; return its version.

        ``fit`` is ``DragFit.to_dict()`` and more (Python names ``k``, ``d1``,
        ``v0``, ``f0``) or already in the JSON vocabulary; the file
        ``fit-<n>.json`` says ``k_g_s2``, ``d1_cm``, ``v0_cm_s``, ``f0_dyn``
        (:func:`api.core.fit_json`) with non-finite numbers flagged
        (:func:`api.core.json_flagged`). The index summary keeps those four,
        model, success, status (the verdict, ``ok``/``warning``/``failed``) and
        the track and metadata versions (:func:`api.core.fit_summary`).
        """
        if hasattr(fit, "to_dict"):
            fit = fit.to_dict()
        if not isinstance(fit, dict):
            raise InvalidInput("`fit` must be a dict")
        fit = fit_json(fit)
        with self.transaction() as conn:
            self._require_trial(conn, trial_id)
            version = self._next_version(conn, "fits", trial_id)
            header = self._header(trial_id, "fit_version", version)
            document = json_flagged({**fit, "version": version, "created": header["created"],
                                     "trial_id": trial_id,
                                     "software_version": header["software_version"],
                                     "provenance": provenance})
            write_json_atomic(self.trial_dir(trial_id) / f"fit-{version}.json", document)
            summary = json_safe(fit_summary(fit, version))
            conn.execute(
                "INSERT INTO fits (trial_id, version, created, summary) VALUES (?, ?, ?, ?)",
                (trial_id, version, header["created"], json.dumps(summary, allow_nan=False)),
            )
        return version

    def list_fits(self, trial_id: str) -> list[int]:
        """Versions of a trial's fits, ascending."""
        return self.read_trial(trial_id)["fits"]

    def read_fit(self, trial_id: str, version: int | None = None) -> dict:
        """A fit (latest if ``version`` is None): the fit's own keys (k_g_s2,
        d1_cm, v0_cm_s, f0_dyn, stderr, model, status, ..., ``nonfinite`` where
        a null stands for inf or NaN) plus version, created, trial_id,
        provenance and stale. Files written before the units-in-names
        vocabulary (``k``, ``d1``, ...) are read in the current one."""
        version = self._resolve_version("fits", trial_id, version)
        path = self.trial_dir(trial_id) / f"fit-{version}.json"
        fit = read_fit_json(json.loads(path.read_text(encoding="utf-8")))
        fit["stale"] = fit.get("meta_version", 1) != self._current_meta_version(trial_id)
        return fit

    def usable_fit(self, trial_id: str) -> tuple[int | None, str | None]:
        """The fit the campaign analysis, its joint fits and the figures take, or why none.

        The newest fit that (1) was made from the trial's latest track
        version, (2) whose metadata version is the trial's current one (not
        ``stale``) and (3) whose verdict is not ``failed``. Returns
        ``(version, None)``, ``(None, None)`` for a trial with no fit, or
        ``(None, reason)`` with ``reason`` one of ``"failed"``, ``"stale"``,
        ``"older track"`` (the first rule the trial's newest fit of its latest
        track breaks, or ``"older track"`` when it has none).
        """
        summaries = self.track_summaries(trial_id, "fits")
        if not summaries:
            return None, None
        tracks = self.list_tracks(trial_id)
        latest_track = max(tracks) if tracks else None
        # a fit stored without its track version is of the only track, if there is one
        assumed = latest_track if len(tracks) == 1 else None
        on_track = [s for s in summaries if s.get("track_version", assumed) == latest_track]
        if not on_track:
            return None, "older track"
        for summary in reversed(on_track):
            if not summary["stale"] and summary.get("status") != "failed":
                return int(summary["version"]), None
        newest = on_track[-1]
        return None, "stale" if newest["stale"] else "failed"


