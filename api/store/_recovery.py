"""Consistency check and crash recovery of a :class:`~api.store._store.TrialStore`."""

from __future__ import annotations

import json
import re
import shutil
import sqlite3
import time
from pathlib import Path

import acquisition
from api.core import fit_summary, json_safe, remove_stale_temporaries

from ._trackfile import read_track_file

VERSIONED_RE = re.compile(r"^(track|fit)-([1-9][0-9]{0,8})\.(h5|json)$")
# a trial directory is made just before its index row: one younger than this
# may belong to a live writer (a command-line run) and is kept
ORPHAN_GRACE_S = 600.0


def recording_summary(recording, size_bytes: int) -> dict:
    """The index summary of a recording (shape, dtype, calibration, size)."""
    frames = recording.frames
    meta = dict(getattr(recording, "meta", {}) or {})
    return json_safe({
        "n_frames": int(frames.shape[0]),
        "rows": int(frames.shape[1]),
        "cols": int(frames.shape[2]),
        "dtype": str(frames.dtype),
        "source": meta.get("source"),
        "frame_rate_hz": meta.get("frame_rate_hz"),
        "cm_per_px": meta.get("cm_per_px"),
        "stripe_pitch_cm": meta.get("stripe_pitch_cm"),
        "dropped_frames": meta.get("dropped_frames"),
        "size_bytes": int(size_bytes),
    })


def check_store(store) -> list[str]:
    """Every disagreement between the index and the files (empty when consistent)."""
    problems = []
    with store.connect() as conn:
        rows = {r["trial_id"]: r for r in conn.execute("SELECT * FROM trials")}
        versions = {
            table: {(r[0], r[1]) for r in conn.execute(f"SELECT trial_id, version FROM {table}")}
            for table in ("tracks", "fits")
        }
    for path in sorted(store.trials_dir.iterdir()):
        if path.name.startswith("."):
            problems.append(f"leftover {path.name}")
        elif path.name not in rows:
            problems.append(f"directory without index row: {path.name}")
    for trial_id, row in rows.items():
        directory = store.trials_dir / trial_id
        if not directory.is_dir():
            problems.append(f"trial {trial_id} has no directory")
            continue
        has_file = (directory / "recording.h5").is_file()
        if has_file != (row["recording"] is not None):
            problems.append(f"trial {trial_id}: recording file {has_file}, indexed {not has_file}")
        on_disk = {"tracks": set(), "fits": set()}
        for path in directory.iterdir():
            match = VERSIONED_RE.match(path.name)
            if path.name.startswith("."):
                problems.append(f"trial {trial_id}: leftover {path.name}")
            elif match:
                on_disk[match.group(1) + "s"].add((trial_id, int(match.group(2))))
        for table, found in on_disk.items():
            indexed = {item for item in versions[table] if item[0] == trial_id}
            for item in sorted(found ^ indexed):
                problems.append(f"trial {trial_id}: {table} version {item[1]} "
                                f"{'not indexed' if item in found else 'missing on disk'}")
    return problems

def recover_store(store, *, orphan_grace_s: float = 0.0) -> list[str]:
    """Bring the index in line with the files after a crash; return what was done.

    Removes stale temporaries (their writer's pid is gone) and orphan
    directories older than ``orphan_grace_s`` seconds, indexes published
    recordings, tracks and fits the index missed, and drops index rows
    whose file is missing. A server runs it holding the data directory's
    lock (no other server is writing) with ``ORPHAN_GRACE_S``, so that a
    trial a command-line writer has just begun is not taken for debris.
    """
    actions = [f"removed {p.name}" for p in remove_stale_temporaries(store.data_dir)]
    for path in store.trials_dir.iterdir():
        if path.name.startswith(".deleted-"):
            shutil.rmtree(path, ignore_errors=True)
            actions.append(f"removed {path.name}")
    with store.transaction() as conn:
        rows = {r["trial_id"]: r for r in conn.execute("SELECT * FROM trials")}
        now = time.time()
        for path in store.trials_dir.iterdir():
            if path.is_dir() and not path.name.startswith(".") and path.name not in rows:
                if now - path.stat().st_mtime < orphan_grace_s:
                    actions.append(f"kept young orphan directory {path.name}")
                    continue
                shutil.rmtree(path, ignore_errors=True)
                actions.append(f"removed orphan directory {path.name}")
        for trial_id, row in rows.items():
            directory = store.trials_dir / trial_id
            directory.mkdir(exist_ok=True)
            recording = directory / "recording.h5"
            if recording.is_file() and row["recording"] is None:
                summary = recording_summary(
                    acquisition.read_recording(recording), recording.stat().st_size)
                conn.execute("UPDATE trials SET recording = ? WHERE trial_id = ?",
                             (json.dumps(summary, allow_nan=False), trial_id))
                actions.append(f"indexed recording of {trial_id}")
            elif not recording.is_file() and row["recording"] is not None:
                conn.execute("UPDATE trials SET recording = NULL WHERE trial_id = ?",
                             (trial_id,))
                actions.append(f"dropped missing recording of {trial_id}")
            actions += _recover_versions(conn, trial_id, directory)
    return actions

def _recover_versions(conn: sqlite3.Connection, trial_id: str, directory: Path) -> list[str]:
    actions = []
    for table, kind in (("tracks", "track"), ("fits", "fit")):
        indexed = {r[0] for r in conn.execute(
            f"SELECT version FROM {table} WHERE trial_id = ?", (trial_id,))}
        found = {}
        for path in directory.iterdir():
            match = VERSIONED_RE.match(path.name)
            if match and match.group(1) == kind:
                found[int(match.group(2))] = path
        for version in sorted(indexed - set(found)):
            conn.execute(f"DELETE FROM {table} WHERE trial_id = ? AND version = ?",
                         (trial_id, version))
            actions.append(f"dropped missing {kind} {version} of {trial_id}")
        for version in sorted(set(found) - indexed):
            if kind == "track":
                data = read_track_file(found[version])
                summary = {"n_samples": int(data["valid"].size),
                           "n_valid": int(data["valid"].sum()),
                           "preset": data["settings"].get("preset")}
            else:
                data = json.loads(found[version].read_text(encoding="utf-8"))
                summary = fit_summary(data, version)
            conn.execute(
                f"INSERT INTO {table} (trial_id, version, created, summary) VALUES (?, ?, ?, ?)",
                (trial_id, version, data["created"], json.dumps(json_safe(summary), allow_nan=False)))
            actions.append(f"indexed {kind} {version} of {trial_id}")
    return actions
