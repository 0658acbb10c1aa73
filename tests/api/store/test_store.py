"""The trial store: versions, atomic writes, crash recovery (killed writers)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from api import Conflict, NotFound, TrialStore
from api.store import TRIAL_ID_RE, CorruptTrial
from tests.api.support import tiny_recording

ROOT = Path(__file__).resolve().parents[3]
META = {"projectile": {"slug": "steel_ball_2p54cm", "mass_g": 66.0}, "medium": {"slug": "rice"},
        "free_fall_cm": 10.0}


def a_track(n=5, shift=0.0):
    return {"t_s": np.arange(n) * 1e-3, "z_cm": -np.arange(n) * 0.1 + shift,
            "v_cm_s": np.full(n, -100.0), "a_cm_s2": np.zeros(n), "z_err_cm": np.full(n, 1e-3),
            "v_err_cm_s": np.full(n, 0.5), "a_err_cm_s2": np.full(n, np.nan),
            "valid": np.ones(n, bool), "settings": {"preset": "fast"}, "quality": {"snr": 9.0},
            "cm_per_px": 0.01}


def test_trial_ids_are_safe_tokens(store):
    ids = {store.create_trial(META) for _ in range(20)}
    assert len(ids) == 20 and all(TRIAL_ID_RE.fullmatch(i) for i in ids)
    for bad in ("../x", "..", "/etc/passwd", "0123456789ABCDEF", "", None, 5):
        with pytest.raises(NotFound):
            store.read_trial(bad)
        with pytest.raises(NotFound):
            store.trial_dir(bad)


def test_tracks_and_fits_are_versioned(store):
    trial_id = store.create_trial(META)
    assert store.add_track(trial_id, a_track(), {"run": 1}) == 1
    assert store.add_track(trial_id, a_track(shift=1.0), {"run": 2}) == 2
    assert store.list_tracks(trial_id) == [1, 2]
    latest, first = store.read_track(trial_id), store.read_track(trial_id, 1)
    assert (latest["version"], first["version"]) == (2, 1)
    np.testing.assert_array_equal(first["z_cm"], a_track()["z_cm"])
    np.testing.assert_array_equal(latest["z_cm"], a_track(shift=1.0)["z_cm"])
    assert first["settings"] == {"preset": "fast"} and first["provenance"] == {"run": 1}
    assert np.isnan(first["a_err_cm_s2"]).all() and first["cm_per_px"] == 0.01
    assert store.add_fit(trial_id, {"k": 1.0, "d1": np.inf, "v0": 2.0, "f0": 0.0,
                                    "model": "inertial+friction"}, {"p": 1}) == 1
    fit = store.read_fit(trial_id)
    assert fit == {"k_g_s2": 1.0, "d1_cm": None, "v0_cm_s": 2.0, "f0_dyn": 0.0,
                   "nonfinite": {"d1_cm": "inf"}, "model": "inertial+friction",
                   "version": 1, "created": fit["created"], "trial_id": trial_id,
                   "software_version": fit["software_version"], "provenance": {"p": 1},
                   "stale": False}
    with pytest.raises(NotFound, match="no track version 3"):
        store.read_track(trial_id, 3)
    other = store.create_trial(META)
    with pytest.raises(NotFound, match="has no fits"):
        store.read_fit(other)
    assert store.check() == []


def test_metadata_edits_are_versioned_and_make_results_stale(store):
    trial_id = store.create_trial(META)
    store.add_track(trial_id, a_track(), {"run": 1, "meta_version": 1},
                    verdict={"status": "ok", "reasons": []})
    store.add_fit(trial_id, {"k": 1.0, "model": "friction", "status": "ok", "meta_version": 1},
                  {})
    assert store.read_trial(trial_id)["meta_version"] == 1
    assert store.read_track(trial_id)["verdict"] == {"status": "ok", "reasons": []}
    assert store.track_summaries(trial_id)[0]["status"] == "ok"
    edited = {**META, "notes": "corrected"}
    assert store.update_trial_meta(trial_id, edited) == 2
    trial = store.read_trial(trial_id)
    assert (trial["meta_version"], trial["meta"]["notes"]) == (2, "corrected")
    assert trial["latest_fit"]["stale"] is True
    assert store.read_track(trial_id)["stale"] is True and store.read_fit(trial_id)["stale"] is True
    assert [(h["meta_version"], h["meta"].get("notes")) for h in store.meta_history(trial_id)] == [
        (1, META.get("notes")), (2, "corrected")]
    assert store.list_trials(fit_status="ok")[0]["trial_id"] == trial_id
    assert store.list_trials(fit_status="failed") == []
    with pytest.raises(NotFound):
        store.update_trial_meta("ffffffffffffffff", META)
    assert store.check() == []


def test_a_track_read_again_is_the_file_s_own_copy_until_the_file_changes(store, monkeypatch):
    """Track reads are served from the parsed-file cache: each caller gets its own copy (a
    caller's change never reaches the next), a file replaced on disk is read anew, and the
    cache keeps at most its bound."""
    import shutil

    from api.store import _versions

    monkeypatch.setattr(_versions, "TRACK_FILES", _versions._TrackFiles(max_entries=2))
    reads = []
    real = _versions.read_track_file
    monkeypatch.setattr(_versions, "read_track_file", lambda path: (reads.append(path), real(path))[1])
    trial_id = store.create_trial(META)
    store.add_track(trial_id, a_track(), {"run": 1})
    store.add_track(trial_id, a_track(shift=1.0), {"run": 2})
    first = store.read_track(trial_id, 1)
    first["z_cm"][:] = 99.0
    first["settings"]["preset"] = "changed"
    again = store.read_track(trial_id, 1)
    assert len(reads) == 1  # the second read parsed nothing
    np.testing.assert_array_equal(again["z_cm"], a_track()["z_cm"])
    assert again["settings"] == store.read_track(trial_id, 1)["settings"] != first["settings"]
    path = store.trial_dir(trial_id) / "track-1.h5"
    replaced = path.with_suffix(".tmp")
    shutil.copyfile(store.trial_dir(trial_id) / "track-2.h5", replaced)
    os.replace(replaced, path)  # another file (inode) under the same name
    np.testing.assert_array_equal(store.read_track(trial_id, 1)["z_cm"],
                                  a_track(shift=1.0)["z_cm"])
    assert len(reads) == 2
    store.read_track(trial_id, 2)
    assert len(_versions.TRACK_FILES._entries) == 2  # the bound


def test_track_file_is_nexus_with_units(store):
    import h5py

    trial_id = store.create_trial(META)
    store.add_track(trial_id, a_track(), {})
    with h5py.File(store.trial_dir(trial_id) / "track-1.h5") as handle:
        assert handle["entry"].attrs["NX_class"] == "NXentry"
        process = handle["entry/process"]
        assert process.attrs["NX_class"] == "NXprocess"
        assert {name: process[name].attrs["units"] for name in "tzva"} == {
            "t": "s", "z": "cm", "v": "cm/s", "a": "cm/s^2"}
        assert process["errors/v"].attrs["units"] == "cm/s"


def test_recording_is_immutable(store):
    trial_id = store.create_trial(META)
    store.put_recording(trial_id, tiny_recording(seed=3))
    with pytest.raises(Conflict, match="already has a recording"):
        store.put_recording(trial_id, tiny_recording(seed=4))
    np.testing.assert_array_equal(store.read_recording(trial_id).frames,
                                  tiny_recording(seed=3).frames)


def test_bad_track_shape_is_rejected_and_leaves_nothing(store):
    trial_id = store.create_trial(META)
    bad = a_track()
    bad["z_cm"] = np.zeros(3)
    with pytest.raises(ValueError, match=r"`track.z_cm` must have shape \(5,\)"):
        store.add_track(trial_id, bad, {})
    assert store.list_tracks(trial_id) == [] and store.check() == []
    assert store.add_track(trial_id, a_track(), {}) == 1


def test_delete_removes_files_and_rows(store):
    trial_id = store.create_trial(META)
    store.add_track(trial_id, a_track(), {})
    store.delete_trial(trial_id)
    assert not store.trial_dir(trial_id).exists()
    assert store.list_trials() == [] and store.check() == []
    with pytest.raises(NotFound):
        store.delete_trial(trial_id)


def test_recover_indexes_published_files_and_drops_orphans(store):
    trial_id = store.create_trial(META)
    store.add_track(trial_id, a_track(), {})
    with store.transaction() as conn:  # as if the writer died after the rename
        conn.execute("DELETE FROM tracks")
    (store.trials_dir / "fedcba9876543210").mkdir()
    assert store.check() == ["directory without index row: fedcba9876543210",
                             f"trial {trial_id}: tracks version 1 not indexed"]
    actions = store.recover()
    assert actions == ["removed orphan directory fedcba9876543210",
                       f"indexed track 1 of {trial_id}"]
    assert store.check() == [] and store.list_tracks(trial_id) == [1]
    assert store.add_track(trial_id, a_track(), {}) == 2


WRITER = textwrap.dedent("""
    import sys, numpy as np, acquisition
    from api import TrialStore
    store = TrialStore(sys.argv[1])
    frames = np.random.default_rng(0).integers(0, 65535, (300, 192, 192), dtype=np.uint16)
    recording = acquisition.Recording(frames, np.arange(300) * 1e-4, np.arange(300),
                                      {"source": "test", "cm_per_px": 0.01})
    print("writing", flush=True)
    if sys.argv[3] == "recording":
        store.put_recording(sys.argv[2], recording)
    else:
        track = {"t_s": np.arange(50000) * 1e-4, "z_cm": np.zeros(50000), "v_cm_s": np.zeros(50000)}
        while True:
            store.add_track(sys.argv[2], track, {})
            store.add_fit(sys.argv[2], {"k": 1.0}, {})
""")


def _kill_writer(store: TrialStore, trial_id: str, what: str, wait_for) -> None:
    process = subprocess.Popen([sys.executable, "-c", WRITER, str(store.data_dir), trial_id, what],
                               cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().strip() == "writing"
        deadline = time.monotonic() + 60
        while not wait_for() and time.monotonic() < deadline:
            time.sleep(0.002)
        assert wait_for(), "the writer never got to the write"
    finally:
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
    assert process.returncode == -signal.SIGKILL


def test_killed_recording_writer_leaves_no_torn_file(store):
    trial_id = store.create_trial(META)
    directory = store.trial_dir(trial_id)
    _kill_writer(store, trial_id, "recording",
                 lambda: any(".tmp-" in p.name for p in directory.iterdir()))
    visible = [p.name for p in directory.iterdir() if not p.name.startswith(".")]
    assert visible == []
    assert store.read_trial(trial_id)["recording"] is None
    assert all("leftover" in problem for problem in store.check())
    store.recover()
    assert store.check() == [] and list(directory.iterdir()) == []
    store.put_recording(trial_id, tiny_recording())  # the trial is usable again
    assert store.check() == []


def test_killed_version_writer_leaves_a_consistent_index(store):
    trial_id = store.create_trial(META)
    _kill_writer(store, trial_id, "versions", lambda: len(store.list_fits(trial_id)) >= 3)
    store.recover()
    assert store.check() == []
    tracks, fits = store.list_tracks(trial_id), store.list_fits(trial_id)
    assert tracks == list(range(1, len(tracks) + 1)) and fits == list(range(1, len(fits) + 1))
    for version in tracks:
        assert store.read_track(trial_id, version)["t_s"].shape == (50000,)
    for version in fits:
        assert store.read_fit(trial_id, version)["k_g_s2"] == 1.0


def test_recording_of_a_trial_deleted_meanwhile_is_not_found(store, monkeypatch):
    trial_id = store.create_trial(META)
    recording = tiny_recording()
    original_save = type(recording).save

    def save_then_delete(self, path, **kwargs):
        original_save(self, path, **kwargs)
        store.delete_trial(trial_id)

    monkeypatch.setattr(type(recording), "save", save_then_delete)
    with pytest.raises(NotFound, match="unknown trial"):
        store.put_recording(trial_id, recording)
    assert store.check() == []


def test_replacing_a_recording_is_explicit_and_versioned(store):
    from tests.api.support import tiny_recording

    trial_id = store.create_trial(META)
    first, second = tiny_recording(seed=1), tiny_recording(seed=2, n_frames=8)
    assert store.put_recording(trial_id, first)["recording_version"] == 1
    with pytest.raises(Conflict, match="already has a recording; replace it explicitly"):
        store.put_recording(trial_id, second)
    store.add_track(trial_id, a_track(), {"meta_version": 1})
    summary = store.put_recording(trial_id, second, replace=True)
    assert (summary["recording_version"], summary["n_frames"]) == (2, 8)
    np.testing.assert_array_equal(store.read_recording(trial_id).frames, second.frames)
    assert store.recording_versions(trial_id) == ["recording-1.h5"]
    import acquisition

    kept = acquisition.read_recording(store.trial_dir(trial_id) / "recording-1.h5")
    np.testing.assert_array_equal(kept.frames, first.frames)
    trial = store.read_trial(trial_id)
    assert (trial["meta_version"], trial["meta"]["recording_version"]) == (2, 2)
    assert store.read_track(trial_id)["stale"] is True
    assert store.check() == []


def test_a_corrupt_row_is_marked_in_listings_and_refused_by_name(store):
    first, bad = store.create_trial(META), store.create_trial(META)
    with store.connect() as conn:
        conn.execute("UPDATE trials SET meta = '{', recording = '[1]' WHERE trial_id = ?", (bad,))
    listed = {t["trial_id"]: t for t in store.list_trials()}
    assert listed[first]["error"] is None and listed[first]["meta"] == store.read_trial(first)["meta"]
    assert (listed[bad]["meta"], listed[bad]["recording"], listed[bad]["error"]) == (
        {}, None, "the stored metadata (meta) is not valid JSON (JSONDecodeError: Expecting "
                  "property name enclosed in double quotes: line 1 column 2 (char 1)); the stored "
                  "recording summary is not a JSON object (got list)")
    with pytest.raises(CorruptTrial, match=f"trial '{bad}' cannot be read from the index: the "
                                           "stored metadata"):
        store.read_trial(bad)
    assert isinstance(CorruptTrial("x"), Conflict)


def test_connections_are_reused_per_thread_and_handed_back_clean(store):
    import threading

    with store.connect() as outer:
        with store.connect() as nested:  # a nested use gets a connection of its own
            assert nested is not outer
    with store.connect() as again:
        assert again is outer
        again.execute("BEGIN IMMEDIATE")  # left open by mistake: rolled back on the way out
        again.execute("INSERT INTO api_keys VALUES ('k', 'h', 'read', NULL, 'now')")
    with store.connect() as conn:
        assert not conn.in_transaction
        assert conn.execute("SELECT COUNT(*) FROM api_keys").fetchone()[0] == 0
    seen = []

    def other_thread():
        with store.connect() as conn:
            seen.append(conn)

    worker = threading.Thread(target=other_thread)
    worker.start()
    worker.join()
    assert seen[0] is not outer  # each thread its own (sqlite3 objects are per thread)


def test_a_writer_waits_for_the_write_lock_and_gives_up_by_name(store, monkeypatch):
    import sqlite3
    import threading

    from api.store import _store

    holder = sqlite3.connect(store.index_path, isolation_level=None, check_same_thread=False)
    holder.execute("BEGIN IMMEDIATE")
    released = threading.Timer(0.2, lambda: holder.execute("ROLLBACK"))
    released.start()
    trial_id = store.create_trial(META)  # polls the lock until the holder lets go
    released.join()
    assert store.read_trial(trial_id)["meta"] == META
    holder.execute("BEGIN IMMEDIATE")
    monkeypatch.setattr(_store, "_LOCK_TIMEOUT_S", 0.05)
    with pytest.raises(sqlite3.OperationalError, match="database is locked"):
        store.create_trial(META)
    holder.execute("ROLLBACK")
    holder.close()
    with store.connect() as conn:  # the busy timeout is back for every other statement
        assert conn.execute("PRAGMA busy_timeout").fetchone()[0] == 30000


def test_a_non_durable_transaction_commits_and_leaves_the_connection_durable(store):
    """transaction(durable=False) (a job's claim, its progress) commits like any other, rolls
    back on error, and the connection is back to synchronous=FULL after either."""
    with store.transaction(durable=False) as conn:
        assert conn.execute("PRAGMA synchronous").fetchone()[0] == 1  # NORMAL
        conn.execute("INSERT INTO jobs (job_id, kind, status, params, created) VALUES"
                     " ('00000000000000ab', 'fit', 'queued', '{}', '2026-01-01')")
    with pytest.raises(RuntimeError, match="refused"):
        with store.transaction(durable=False) as conn:
            conn.execute("DELETE FROM jobs")
            raise RuntimeError("refused")
    with store.connect() as conn:
        assert [tuple(r) for r in conn.execute("SELECT job_id FROM jobs")] == [("00000000000000ab",)]
        assert conn.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL


def test_a_frame_spool_left_by_a_dead_process_is_removed_by_recovery(store):
    """An acquisition killed mid-recording leaves its spool; recovery removes it (not a live one)."""
    from api.store import FrameSpool

    with FrameSpool(store.data_dir) as live:
        live.append(np.zeros((2, 4, 3), dtype=np.uint16))
        # the same file as a process that no longer runs would have left it
        dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True).stdout.strip()
        left = live.path.with_name(live.path.name.replace(f"-{os.getpid()}-", f"-{dead}-", 1))
        left.write_bytes(live.path.read_bytes())
        assert left != live.path
        actions = store.recover()
        assert f"removed {left.name}" in actions and not left.exists()
        assert live.path.exists() and live.n_frames == 2
    assert not live.path.exists()
