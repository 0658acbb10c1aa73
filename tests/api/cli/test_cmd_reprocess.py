"""``impactlab reprocess``: new versions with provenance, resumable, local or on Dask."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import settings as hypothesis_settings
from hypothesis import strategies as st

from api import cli as _cli
from api import software_version
from api.jobs import _reprocess
from api.jobs import journal_path, read_journal, run_reprocess, settings_hash
from api.cli._options import parse_overrides
from api.store import select_trials
from api.store import TrialStore

FAST = {"preset": "fast"}


def _recording_digests(store: TrialStore) -> dict[str, str]:
    return {
        tid: hashlib.sha256(store.recording_path(tid).read_bytes()).hexdigest()
        for tid in select_trials(store)
    }


def _reprocess_json(capsys, data_dir, *extra) -> tuple[int, dict]:
    code = _cli.main(["reprocess", "--data-dir", str(data_dir), "--workers", "1", "--no-progress",
                      "--json", *extra])
    return code, json.loads(capsys.readouterr().out)


def test_new_settings_add_one_track_and_fit_version_with_provenance(quick_campaign, capsys):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_ids = select_trials(store)
    raw_before = _recording_digests(store)
    code, report = _reprocess_json(capsys, data_dir, "--preset", "fast", "--set", "sg_window=11")
    assert code == 0
    assert (report["done"], report["skipped"], report["failed"]) == (len(trial_ids), 0, 0)
    assert report["settings"] == {"preset": "fast", "sg_window": 11}
    for tid in trial_ids:
        assert store.list_tracks(tid) == [1, 2]
        assert store.list_fits(tid) == [1, 2]
        track = store.read_track(tid, 2)
        assert track["provenance"]["requested_settings"] == {"preset": "fast", "sg_window": 11}
        assert track["provenance"]["software_version"] == software_version()
        assert track["created"] > store.read_track(tid, 1)["created"]
        assert track["settings"]["sg_window"] == 11
        fit = store.read_fit(tid, 2)
        assert fit["track_version"] == 2
    assert _recording_digests(store) == raw_before  # raw data untouched
    journal = read_journal(Path(report["journal"]))
    assert journal["settings_hash"] == report["settings_hash"]
    assert {tid: entry["track_version"] for tid, entry in journal["trials"].items()} == {
        tid: 2 for tid in trial_ids}


def test_same_settings_again_redo_nothing(quick_campaign, capsys):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    n = len(select_trials(store))
    # the demo's own run (default settings) is finished already: nothing to do
    code, again = _reprocess_json(capsys, data_dir)
    assert code == 0 and (again["done"], again["skipped"]) == (0, n)
    assert all(store.list_tracks(t) == [1] for t in select_trials(store))
    assert all(store.list_fits(t) == [1] for t in select_trials(store))


def test_new_fit_model_refits_without_retracking(quick_campaign, capsys):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_ids = select_trials(store, projectile="delrin_ball")
    code, report = _reprocess_json(capsys, data_dir, "--projectile", "delrin_ball",
                                   "--model", "inertial+friction")
    assert code == 0 and report["done"] == len(trial_ids)
    for tid in trial_ids:
        assert store.list_tracks(tid) == [1]  # same settings: the track is reused
        assert store.list_fits(tid) == [1, 2]
        fit = store.read_fit(tid, 2)
        assert fit["provenance"]["model"] == "inertial+friction" and fit["track_version"] == 1


def test_interrupted_run_resumes_without_redoing_finished_trials(quick_campaign, monkeypatch):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_ids = select_trials(store)[:4]
    calls = []
    real = _reprocess.process_trial

    def interrupted_after_two(store_, trial_id, settings=None, progress=None):
        if len(calls) == 2:
            raise KeyboardInterrupt  # as if the user pressed Ctrl-C here
        calls.append(trial_id)
        return real(store_, trial_id, settings=settings, progress=progress)

    monkeypatch.setattr(_reprocess, "process_trial", interrupted_after_two)
    with pytest.raises(KeyboardInterrupt):
        run_reprocess(store, trial_ids, FAST, n_workers=1, progress=False)
    finished = calls[:]
    assert finished == trial_ids[:2]
    journal = read_journal(journal_path(store.data_dir, settings_hash(FAST, "auto")))
    assert sorted(journal["trials"]) == sorted(finished)

    monkeypatch.setattr(_reprocess, "process_trial", real)
    resumed = run_reprocess(store, trial_ids, FAST, n_workers=1, progress=False)
    status = {o.trial_id: o.status for o in resumed.outcomes}
    assert status == {tid: ("skipped" if tid in finished else "done") for tid in trial_ids}
    for tid in trial_ids:
        assert store.list_tracks(tid) == [1, 2]  # exactly one new version each
        assert store.list_fits(tid) == [1, 2]


def test_killed_process_resumes_with_exactly_one_new_version(quick_campaign):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_ids = select_trials(store)
    settings = {"preset": "accurate"}
    journal = journal_path(store.data_dir, settings_hash(settings, "auto"))
    process = subprocess.Popen(
        [sys.executable, "-m", "api", "reprocess", "--data-dir", str(data_dir), "--preset",
         "accurate", "--workers", "1", "--no-progress"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and process.poll() is None:
            if journal.is_file() and read_journal(journal)["trials"]:
                break
            time.sleep(0.05)
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
    finally:
        process.wait(timeout=60)
    done_before = set(read_journal(journal)["trials"]) if journal.is_file() else set()
    assert done_before  # the kill came after at least one trial was finished
    store.recover()  # what a restarted service does; drops torn temporaries
    resumed = run_reprocess(store, trial_ids, settings, n_workers=1, progress=False)
    for outcome in resumed.outcomes:
        if outcome.trial_id in done_before:
            assert outcome.status == "skipped"
    for tid in trial_ids:
        assert store.list_tracks(tid) == [1, 2]
        assert store.read_track(tid, 2)["provenance"]["requested_settings"] == settings
        assert store.list_fits(tid)[-1] >= 2
        assert store.read_fit(tid)["track_version"] == 2


def test_failed_trial_is_reported_and_retried(quick_campaign, monkeypatch, capsys):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_ids = select_trials(store, projectile="delrin_ball")
    bad = trial_ids[1]
    real = _reprocess.process_trial

    def broken_for_one(store_, trial_id, settings=None, progress=None):
        if trial_id == bad:
            raise ValueError("simulated bad recording")
        return real(store_, trial_id, settings=settings, progress=progress)

    monkeypatch.setattr(_reprocess, "process_trial", broken_for_one)
    code, report = _reprocess_json(capsys, data_dir, "--preset", "fast", "--projectile", "delrin_ball")
    assert code == 1
    failed = [t for t in report["trials"] if t["status"] == "failed"]
    assert failed == [{"trial_id": bad, "status": "failed", "track_version": None,
                       "fit_version": None, "error": "ValueError: simulated bad recording"}]
    monkeypatch.setattr(_reprocess, "process_trial", real)
    code, again = _reprocess_json(capsys, data_dir, "--preset", "fast", "--projectile", "delrin_ball")
    assert code == 0
    assert (again["done"], again["skipped"]) == (1, len(trial_ids) - 1)
    assert store.list_tracks(bad) == [1, 2]


def test_filters_select_the_trials(quick_campaign, capsys):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    delrin = select_trials(store, projectile="delrin_ball")
    assert len(delrin) == 2
    code, report = _reprocess_json(capsys, data_dir, "--projectile", "delrin_ball", "--preset", "fast")
    assert code == 0 and [t["trial_id"] for t in report["trials"]] == delrin
    for tid in select_trials(store):
        assert store.list_tracks(tid) == ([1, 2] if tid in delrin else [1])
    one = select_trials(store)[-1]
    code, report = _reprocess_json(capsys, data_dir, "--trial", one, "--preset", "fast")
    assert [t["trial_id"] for t in report["trials"]] == [one]


def test_two_local_processes(quick_campaign):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_ids = select_trials(store)[:2]
    report = run_reprocess(store, trial_ids, FAST, n_workers=2, progress=False)
    assert [o.status for o in report.outcomes] == ["done", "done"]
    assert [o.trial_id for o in report.outcomes] == trial_ids
    assert all(store.list_tracks(t) == [1, 2] for t in trial_ids)


def test_dask_local_cluster(quick_campaign, capsys):
    distributed = pytest.importorskip("distributed")
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_ids = select_trials(store)[:2]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        code, report = _reprocess_json(
            capsys, data_dir, "--preset", "fast", "--scheduler", cluster.scheduler_address,
            "--trial", trial_ids[0], "--trial", trial_ids[1])
    assert code == 0
    assert [(t["trial_id"], t["status"]) for t in report["trials"]] == [
        (tid, "done") for tid in trial_ids]
    for tid in trial_ids:
        assert store.list_tracks(tid) == [1, 2]
        assert store.read_track(tid, 2)["provenance"]["requested_settings"] == FAST


def test_scheduler_without_dask_is_a_clear_error(quick_campaign, monkeypatch, capsys):
    data_dir, _ = quick_campaign
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    code = _cli.main(["reprocess", "--data-dir", str(data_dir), "--scheduler", "tcp://127.0.0.1:1",
                      "--no-progress"])
    assert code == 1
    assert "needs the optional dask extra: pip install 'impactlab[dask]'" in capsys.readouterr().err
    assert all(TrialStore(data_dir).list_tracks(t) == [1] for t in select_trials(TrialStore(data_dir)))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--set", "novalue"], "`--set` takes key=value, got 'novalue'"),
        (["--preset", "warp"], "unknown --preset 'warp'"),
        (["--workers", "0"], "`--workers` must be >= 1, got 0"),
        (["--trial", "0123456789abcdef"], "unknown trial '0123456789abcdef'"),
    ],
)
def test_bad_arguments(quick_campaign, capsys, argv, message):
    data_dir, _ = quick_campaign
    assert _cli.main(["reprocess", "--data-dir", str(data_dir), *argv]) == 2
    assert message in capsys.readouterr().err


def test_a_second_run_with_the_same_settings_waits_its_turn(quick_campaign):
    import fcntl

    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    lock = journal_path(store.data_dir, settings_hash(FAST, "auto")).with_suffix(".lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+") as handle:  # as if another process were running this run
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(RuntimeError, match="another `impactlab reprocess` with these settings"):
            run_reprocess(store, select_trials(store), FAST, n_workers=1, progress=False)
    assert all(store.list_tracks(t) == [1] for t in select_trials(store))


def test_missing_store_is_an_error(tmp_path, capsys):
    assert _cli.main(["reprocess", "--data-dir", str(tmp_path / "none")]) == 2
    assert "no trial store at" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()


def test_parse_overrides_reads_json_values():
    assert parse_overrides(["a=1", "b=2.5", "c=true", "d=null", "e=text", "f=[1, 2]", "g="]) == {
        "a": 1, "b": 2.5, "c": True, "d": None, "e": "text", "f": [1, 2], "g": ""}
    with pytest.raises(ValueError, match="takes key=value"):
        parse_overrides(["=3"])


def test_settings_hash_is_order_free_and_model_aware():
    assert settings_hash({"a": 1, "b": 2}) == settings_hash({"b": 2, "a": 1})
    assert settings_hash({"a": 1}) != settings_hash({"a": 2})
    assert settings_hash({"a": 1}, "auto") != settings_hash({"a": 1}, "inertial+friction")
    assert len(settings_hash(None)) == 16


def test_run_reprocess_checks_workers(tmp_path):
    with pytest.raises(ValueError, match="`n_workers` must be an integer >= 1, got 0"):
        run_reprocess(TrialStore(tmp_path), [], None, n_workers=0)


@hypothesis_settings(max_examples=30)
@given(st.dictionaries(st.text(min_size=1, max_size=8),
                       st.one_of(st.integers(), st.booleans(), st.text(max_size=5)),
                       max_size=6))
def test_settings_hash_ignores_key_order(settings_dict):
    reordered = dict(reversed(list(settings_dict.items())))
    assert settings_hash(settings_dict) == settings_hash(reordered)
    assert settings_hash(settings_dict, "auto") == settings_hash(reordered, "auto")
