"""Jobs: acquisition, processing and fit jobs end to end, failures, restarts."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

import fitting
from api.jobs import INTERRUPTED, JobRunner
from api.core import utc_now
from api.store import create_key
from tests.api.support import TRIAL_BODY, make_client, tiny_recording, wait_job

PREFIX = "/api/v1"


def acquired_trial(client, auth, **acquisition) -> str:
    trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    body = {"source": "synthetic", "frame_rate_hz": 20000.0, "seed": 1,
            "rows": 64, "cols": 16, **acquisition}
    response = client.post(f"{PREFIX}/trials/{trial_id}/acquisitions", json=body, headers=auth)
    assert response.status_code == 202
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job["error"]
    return trial_id


def test_acquisition_job_fills_the_recording(client, auth, store):
    trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    response = client.post(f"{PREFIX}/trials/{trial_id}/acquisitions", headers=auth, json={
        "n_frames": 50, "rows": 32, "cols": 8, "seed": 2})
    assert response.status_code == 202
    queued = response.json()
    assert response.headers["location"] == f"{PREFIX}/jobs/{queued['job_id']}"
    assert queued == {"job_id": queued["job_id"], "kind": "acquire", "trial_id": trial_id,
                      "status": "queued", "progress": 0.0, "created": queued["created"],
                      "started": None, "finished": None, "result_url": None, "error": None}
    job = wait_job(client, queued["job_id"])
    assert job == {**queued, "status": "succeeded", "progress": 1.0, "started": job["started"],
                   "finished": job["finished"],
                   "result_url": f"{PREFIX}/trials/{trial_id}/recording"}
    recording = store.read_recording(trial_id)
    assert recording.frames.shape == (50, 32, 8) and recording.meta["source"] == "synthetic"
    assert recording.meta["sample"]["mass_g"] == pytest.approx(
        fitting.PROJECTILES["steel_ball_2p54cm"].mass_g)
    again = client.post(f"{PREFIX}/trials/{trial_id}/acquisitions", headers=auth, json={})
    assert again.status_code == 409




def test_process_then_fit_recovers_the_drag(client, auth, store):
    trial_id = acquired_trial(client, auth)
    response = client.post(f"{PREFIX}/trials/{trial_id}/tracks", json={"preset": "fast"},
                           headers=auth)
    assert response.status_code == 202
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job["error"]
    assert job["result_url"] == f"{PREFIX}/trials/{trial_id}/tracks/1"
    track = client.get(job["result_url"]).json()
    n = store.read_trial(trial_id)["recording"]["n_frames"]
    assert track["version"] == 1 and track["every"] == 1 and len(track["t_s"]) == n
    assert track["settings"]["preset"] == "fast"
    decimated = client.get(job["result_url"], params={"max_points": 100}).json()
    every = -(-n // 100)
    assert decimated["every"] == every and decimated["t_s"] == track["t_s"][::every]
    csv = client.get(job["result_url"], params={"format": "csv", "every": 100})
    assert csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.strip().split("\n")
    assert lines[0] == "# z_origin: first_frame"  # no fit has located the contact yet
    lines = lines[1:]
    assert lines[0] == "t_s,z_cm,v_cm_s,a_cm_s2,z_err_cm,v_err_cm_s,a_err_cm_s2,valid"
    assert len(lines) == 1 + -(-n // 100) and float(lines[2].split(",")[0]) == pytest.approx(track["t_s"][100])

    response = client.post(f"{PREFIX}/trials/{trial_id}/fits", json={}, headers=auth)
    assert response.status_code == 202
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job["error"]
    fit = client.get(job["result_url"]).json()
    truth = store.read_recording(trial_id).meta["truth"]
    assert fit["version"] == 1 and fit["track_version"] == 1
    assert fit["v0_cm_s"] == pytest.approx(truth["v0_cm_s"], rel=0.05)
    assert fit["k_g_s2"] == pytest.approx(truth["k"], rel=0.3)
    assert set(fit["stderr"]) >= {"k_g_s2", "v0_cm_s"}
    listing = client.get(f"{PREFIX}/trials/{trial_id}/fits").json()["data"]
    assert [item["version"] for item in listing] == [1]
    table = client.get(job["result_url"], params={"format": "csv"}).text.splitlines()
    assert table[0] == "parameter,value,stderr,units" and table[1].startswith("k_g_s2,")
    assert client.get(f"{PREFIX}/trials/{trial_id}").json()["latest_fit"]["k_g_s2"] == \
        fit["k_g_s2"]


def test_preconditions_are_409_and_404(client, auth):
    trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    response = client.post(f"{PREFIX}/trials/{trial_id}/tracks", headers=auth)
    assert response.status_code == 409
    assert response.json() == {"detail": f"trial '{trial_id}' has no recording yet; "
                                         "upload or acquire one first"}
    response = client.post(f"{PREFIX}/trials/{trial_id}/fits", headers=auth)
    assert response.status_code == 409
    assert response.json() == {"detail": f"trial '{trial_id}' has no track yet; "
                                         "POST .../tracks first"}
    response = client.post(f"{PREFIX}/trials/{trial_id}/fits", json={"track_version": 4},
                           headers=auth)
    assert response.status_code == 404
    assert response.json() == {"detail": f"trial '{trial_id}' has no track version 4"}
    response = client.get(f"{PREFIX}/jobs/0123456789abcdef")
    assert response.status_code == 404
    assert response.json() == {"detail": "unknown job '0123456789abcdef'"}
    assert client.get(f"{PREFIX}/trials/{trial_id}/tracks/1").status_code == 404


def test_failing_job_reports_its_error(client, auth, store):
    trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    store.put_recording(trial_id, tiny_recording())  # noise: no stripes to track
    response = client.post(f"{PREFIX}/trials/{trial_id}/tracks",
                           json={"overrides": {"sg_window": 5, "sg_order": 5}}, headers=auth)
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "failed" and job["result_url"] is None
    assert job["error"].split(":")[0] in {"TypeError", "ValueError", "NoStripes"}
    assert store.list_tracks(trial_id) == []
    listed = client.get(f"{PREFIX}/jobs", params={"trial_id": trial_id}).json()["data"]
    assert listed == [job]


def test_restart_fails_running_jobs_and_runs_queued_ones(settings, store, auth):
    trial_id = store.create_trial({"projectile": {}, "medium": {}})
    with make_client(settings) as client:  # the previous server
        acquire_into = client.post(f"{PREFIX}/trials", json=TRIAL_BODY,
                                   headers=auth).json()["trial_id"]
    params = '{"source": "synthetic", "rows": 64, "cols": 16, "seed": 1, "n_frames": 40}'
    with store.transaction() as conn:
        for job_id, kind, trial, status, job_params in (
                ("00000000000000aa", "process", trial_id, "running", "{}"),
                ("00000000000000bb", "acquire", acquire_into, "queued", params),
                ("00000000000000cc", "process", trial_id, "succeeded", "{}")):
            conn.execute("INSERT INTO jobs (job_id, kind, trial_id, status, progress, params,"
                         " created) VALUES (?, ?, ?, ?, 0.5, ?, ?)",
                         (job_id, kind, trial, status, job_params, utc_now()))
    with make_client(settings) as client:
        running = client.get(f"{PREFIX}/jobs/00000000000000aa").json()
        queued = wait_job(client, "00000000000000bb")
        done = client.get(f"{PREFIX}/jobs/00000000000000cc").json()
        assert (running["status"], running["error"]) == ("failed", INTERRUPTED)
        assert running["finished"] is not None
        assert (queued["status"], queued["error"]) == ("succeeded", None), queued
        assert store.read_trial(acquire_into)["recording"]["n_frames"] == 40
        assert (done["status"], done["error"]) == ("succeeded", None)
        # the trial is no longer locked by the dead jobs
        assert client.delete(f"/api/v1/trials/{trial_id}", headers={}).status_code == 401


def test_delete_is_409_while_a_job_is_active(client, auth, store):
    trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    with store.transaction() as conn:
        conn.execute("INSERT INTO jobs (job_id, kind, trial_id, status, progress, params, created)"
                     " VALUES ('00000000000000dd', 'fit', ?, 'running', 0, '{}', ?)",
                     (trial_id, utc_now()))
    response = client.delete(f"{PREFIX}/trials/{trial_id}", headers=auth)
    assert response.status_code == 409
    assert response.json() == {
        "detail": f"trial '{trial_id}' has an active job '00000000000000dd'"}


@pytest.mark.slow  # spawns worker processes and kills one (like the killed-server tests)
def test_process_pool_runs_jobs_in_worker_processes(settings, store, caplog, monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "unset")  # restored after the test
    monkeypatch.delenv("OPENBLAS_NUM_THREADS")
    trial_id = store.create_trial({"projectile": {}, "medium": {}, "camera": {}})
    store.put_recording(trial_id, tiny_recording())
    runner = JobRunner(store, settings.model_copy(update={"job_executor": "process",
                                                          "job_workers": 1}))
    try:
        job = runner.submit("process", trial_id, {"settings": {"preset": "nonexistent"}})
        done = runner.wait(job["job_id"], timeout_s=120)
        assert done["status"] == "failed" and done["started"] is not None
        assert "preset" in done["error"]
        # a worker that dies is replaced; the next job runs in the new one
        pids = runner.worker_pids()
        assert len(pids) == 1
        # the worker imported numpy with one BLAS thread (track has its own pool)
        environ = Path(f"/proc/{next(iter(pids))}/environ").read_bytes().split(b"\0")
        assert b"OPENBLAS_NUM_THREADS=1" in environ
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        time.sleep(0.5)
        job = runner.submit("process", trial_id, {"settings": {"preset": "nonexistent"}})
        again = runner.wait(job["job_id"], timeout_s=120)
        replaced = runner.worker_pids()
    finally:
        runner.shutdown()
    assert again["status"] == "failed" and "preset" in again["error"]
    assert len(replaced) == 1 and replaced != pids
    assert any("died (exit code -9)" in record.getMessage() for record in caplog.records)


def test_joint_fit_over_two_trials(client, auth, store):
    ids = []
    for seed in (1, 2):
        trial_id = acquired_trial(client, auth, seed=seed)
        job = client.post(f"{PREFIX}/trials/{trial_id}/tracks", json={"preset": "fast"},
                          headers=auth).json()
        assert wait_job(client, job["job_id"])["status"] == "succeeded"
        ids.append(trial_id)
    response = client.post(f"{PREFIX}/joint-fits", json={"trial_ids": ids}, headers=auth)
    assert response.status_code == 202
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job["error"]
    assert job["result_url"] == f"{PREFIX}/joint-fits/{job['job_id']}"
    joint = client.get(job["result_url"]).json()
    truth = store.read_recording(ids[0]).meta["truth"]
    assert joint["trial_ids"] == ids and joint["track_versions"] == [1, 1]
    assert len(joint["v0_cm_s"]) == 2
    assert joint["v0_cm_s"][0] == pytest.approx(truth["v0_cm_s"], rel=0.05)
    assert joint["k_g_s2"] == pytest.approx(truth["k"], rel=0.3)
    response = client.post(f"{PREFIX}/joint-fits", json={"trial_ids": [ids[0], ids[0]]},
                           headers=auth)
    assert response.status_code == 422
    assert client.get(f"{PREFIX}/joint-fits/0123456789abcdef").status_code == 404


def test_missing_camera_is_503(client, auth):
    trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    response = client.post(f"{PREFIX}/trials/{trial_id}/acquisitions", headers=auth,
                           json={"source": "opencv:97", "n_frames": 10})
    assert response.status_code == 503
    assert response.json() == {"detail": "no camera answers at OpenCV index 97"}
    assert client.get(f"{PREFIX}/jobs", params={"trial_id": trial_id}).json() == {"data": []}


def test_auto_source_falls_back_to_synthetic_and_says_so(client, auth, store):
    trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    response = client.post(f"{PREFIX}/trials/{trial_id}/acquisitions", headers=auth,
                           json={"source": "auto", "n_frames": 20})
    assert response.status_code == 202
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job["error"]
    recording = store.read_recording(trial_id)
    assert recording.meta["source"] == "synthetic"
    assert recording.meta["fallback"]["requested"] == "auto"
    assert recording.frames.shape[0] == 20


# -- bounds, cancellation, queue limits, time budget ------------------------------
def recorded_trial(client, auth, store) -> str:
    trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    store.put_recording(trial_id, tiny_recording())
    return trial_id


@pytest.mark.parametrize(("overrides", "message"), [
    ({"passes": 200}, "`passes` must be an integer from 1 to 6, got 200"),
    ({"illumination_order": 300}, "`illumination_order` must be an integer from 0 to 6, got 300"),
    ({"passes": 2.5}, "`passes` must be an integer from 1 to 6, got 2.5"),
    ({"harmonic_cutoff": 1e9}, "`harmonic_cutoff` must be a number from 0.0 to 10.0, got "
                               "1000000000.0"),
    ({"no_such_setting": 1}, "unknown setting(s) ['no_such_setting']"),
])
def test_job_settings_are_bounded(client, auth, store, overrides, message):
    trial_id = recorded_trial(client, auth, store)
    response = client.post(f"{PREFIX}/trials/{trial_id}/tracks", json={"overrides": overrides},
                           headers=auth)
    assert response.status_code == 422
    [issue] = response.json()["detail"]
    assert issue["loc"] == ["body", "overrides"] and message in issue["msg"]
    assert client.get(f"{PREFIX}/jobs").json()["data"] == []


def test_presets_lie_within_the_bounds():
    import velocimetry
    from api.http._schemas import INTEGER_SETTING_BOUNDS, NUMBER_SETTING_BOUNDS

    for preset in velocimetry.PRESETS.values():
        for name, (low, high) in {**INTEGER_SETTING_BOUNDS, **NUMBER_SETTING_BOUNDS}.items():
            assert name in preset, name
            assert preset[name] is None or low <= preset[name] <= high, (name, preset[name])


@pytest.fixture
def paused_runner(monkeypatch):
    """Jobs queue but no worker starts (so none is ever claimed)."""
    monkeypatch.setattr(JobRunner, "_start_workers", lambda self: None)


def test_cancel_a_queued_job(client, auth, store, paused_runner):
    trial_id = recorded_trial(client, auth, store)
    job = client.post(f"{PREFIX}/trials/{trial_id}/tracks", json={}, headers=auth).json()
    assert client.delete(f"{PREFIX}/jobs/{job['job_id']}").status_code == 401
    response = client.delete(f"{PREFIX}/jobs/{job['job_id']}", headers=auth)
    assert response.status_code == 200
    body = response.json()
    assert (body["status"], body["error"]) == ("failed", "cancelled by request")
    again = client.delete(f"{PREFIX}/jobs/{job['job_id']}", headers=auth)
    assert (again.status_code, again.json()) == (
        409, {"detail": f"job '{job['job_id']}' already ended (failed)"})
    missing = client.delete(f"{PREFIX}/jobs/0123456789abcdef", headers=auth)
    assert missing.status_code == 404
    # a worker that picks it up later does nothing
    from api.jobs._runner import run_job
    run_job(str(store.data_dir), job["job_id"])
    assert client.get(f"{PREFIX}/jobs/{job['job_id']}").json() == body
    assert store.list_tracks(trial_id) == []


def test_queue_limit_is_429_with_retry_after(store_path, auth, store, paused_runner):
    from api import Settings
    settings = Settings(data_dir=store_path, job_executor="thread", max_queued_jobs=3,
                        max_queued_jobs_per_key=2)
    with make_client(settings) as client:
        trial_id = recorded_trial(client, auth, store)
        codes = [client.post(f"{PREFIX}/trials/{trial_id}/fits", json={}, headers=auth)
                 for _ in range(3)]
        assert [r.status_code for r in codes] == [409, 409, 409]  # no track yet
        store.add_track(trial_id, {"t_s": [0.0, 1.0], "z_cm": [0.0, 0.0], "v_cm_s": [0.0, 0.0]},
                        {})
        answers = [client.post(f"{PREFIX}/trials/{trial_id}/fits", json={}, headers=auth)
                   for _ in range(3)]
        assert [r.status_code for r in answers] == [202, 202, 429]
        assert answers[2].headers["retry-after"] == "2"
        assert answers[2].json() == {"detail": "this caller has 2 active jobs "
                                               "(max_queued_jobs_per_key = 2); retry when one "
                                               "ends"}
        other = create_key(store, "write", "other")[1]
        other_auth = {"Authorization": f"Bearer {other}"}
        assert client.post(f"{PREFIX}/trials/{trial_id}/fits", json={},
                           headers=other_auth).status_code == 202
        full = client.post(f"{PREFIX}/trials/{trial_id}/fits", json={}, headers=other_auth)
        assert full.status_code == 429
        assert full.json() == {"detail": "the job queue is full (3 queued, max_queued_jobs = 3); "
                                         "retry later"}
        assert full.headers["retry-after"] == "3"


def test_a_job_over_its_time_budget_fails(store, settings, monkeypatch):
    """Thread workers check the budget at each progress report."""
    from api.jobs import _kinds

    def slow(store, job_id, trial_id, params, progress):
        for step in range(1000):
            time.sleep(0.01)
            progress(step / 1000)
        return "/never"

    monkeypatch.setitem(_kinds.KINDS, "process", slow)
    trial_id = store.create_trial({"projectile": {}, "medium": {}})
    runner = JobRunner(store, settings.model_copy(update={"job_timeout_s": 0.05}))
    try:
        job = runner.wait(runner.submit("process", trial_id, {})["job_id"], timeout_s=60)
    finally:
        runner.shutdown()
    assert (job["status"], job["error"]) == ("failed", "timed out after 0.05 s (job_timeout_s)")


def test_cancel_stops_a_running_job(store, settings, monkeypatch):
    from api.jobs import _kinds

    started, steps = [], []

    def endless(store, job_id, trial_id, params, progress):
        started.append(job_id)
        while True:
            time.sleep(0.01)
            steps.append(1)
            progress(0.5)

    monkeypatch.setitem(_kinds.KINDS, "process", endless)
    trial_id = store.create_trial({"projectile": {}, "medium": {}})
    runner = JobRunner(store, settings)
    try:
        job_id = runner.submit("process", trial_id, {})["job_id"]
        while not started:
            time.sleep(0.01)
        cancelled = runner.cancel(job_id)
        assert (cancelled["status"], cancelled["error"]) == ("failed", "cancelled by request")
    finally:
        runner.shutdown()  # returns only once the job's thread stopped
    assert runner.wait(job_id)["status"] == "failed"


def test_a_final_state_is_written_once(store, settings):
    """A job that was failed meanwhile (restart, cancel) is never turned into succeeded."""
    from api.jobs._runner import _update, run_job

    trial_id = store.create_trial({"projectile": {}, "medium": {}})
    with store.transaction() as conn:
        conn.execute("INSERT INTO jobs (job_id, kind, trial_id, status, progress, params,"
                     " created) VALUES ('00000000000000ee', 'process', ?, 'failed', 0, '{}', ?)",
                     (trial_id, utc_now()))
    assert not _update(store, "00000000000000ee", "running", status="succeeded")
    run_job(str(store.data_dir), "00000000000000ee")
    with store.connect() as conn:
        assert conn.execute("SELECT status FROM jobs").fetchone()[0] == "failed"


def test_a_server_going_down_requeues_its_running_jobs(store, settings, monkeypatch):
    """shutdown(wait=False): the running job goes back to queued, its worker stops without
    ending it, and the next runner runs it to the end."""
    from api.jobs import _kinds

    started, release = [], []

    def slow(store, job_id, trial_id, params, progress):
        started.append(job_id)
        while not release:
            time.sleep(0.01)
            progress(0.5)
        return "/api/v1/done"

    monkeypatch.setitem(_kinds.KINDS, "process", slow)
    trial_id = store.create_trial({"projectile": {}, "medium": {}})
    runner = JobRunner(store, settings)
    job_id = runner.submit("process", trial_id, {})["job_id"]
    while not started:
        time.sleep(0.01)
    runner.shutdown(wait=False)
    assert runner.wait(job_id, timeout_s=0)["status"] == "queued"
    time.sleep(0.5)  # the old worker's next progress report stops it
    assert runner.wait(job_id, timeout_s=0)["status"] == "queued"
    release.append(True)
    again = JobRunner(store, settings)
    try:
        assert again.resume() == ([], [job_id])
        done = again.wait(job_id, timeout_s=60)
    finally:
        again.shutdown()
    assert (done["status"], done["result_url"]) == ("succeeded", "/api/v1/done")


@pytest.mark.slow  # spawns worker processes and kills one (like the killed-server tests)
def test_a_dying_worker_fails_only_its_own_job(settings, store, auth):
    """Killing one of two workers fails the job it was running; the other worker's job
    runs to its end, and the queued job behind them runs too."""
    with make_client(settings) as client:
        trial_a, trial_b = (client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth)
                            .json()["trial_id"] for _ in range(2))
    other = store.create_trial({"projectile": {}, "medium": {}, "camera": {}})
    store.put_recording(other, tiny_recording())
    runner = JobRunner(store, settings.model_copy(update={"job_executor": "process",
                                                          "job_workers": 2}))
    try:
        long = runner.submit("acquire", trial_a, {"source": "synthetic", "n_frames": 20000,
                                                  "rows": 256, "cols": 32})
        steady = runner.submit("acquire", trial_b, {"source": "synthetic", "n_frames": 1500,
                                                    "rows": 256, "cols": 32})
        queued = runner.submit("process", other, {"settings": {"preset": "nonexistent"}})
        deadline = time.monotonic() + 120
        while {runner.wait(job["job_id"], timeout_s=0)["status"]
               for job in (long, steady)} != {"running"}:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        with store.connect() as conn:
            name = conn.execute("SELECT worker FROM jobs WHERE job_id = ?",
                                (long["job_id"],)).fetchone()[0]
        os.kill(runner._workers.live[name].pid, signal.SIGKILL)
        died = runner.wait(long["job_id"], timeout_s=120)
        lived = runner.wait(steady["job_id"], timeout_s=120)
        behind = runner.wait(queued["job_id"], timeout_s=120)
        workers = runner.worker_pids()
    finally:
        runner.shutdown()
    assert died["status"] == "failed" and died["error"] == "worker died (exit code -9)"
    assert lived["status"] == "succeeded", lived
    assert behind["status"] == "failed" and "preset" in behind["error"], behind
    assert len(workers) == 2  # the dead one was replaced


def test_the_queue_serves_an_idle_caller_first(store):
    """A worker takes the oldest job of a caller with nothing running before another's burst;
    with every caller running, the oldest job; a cancelled job is never taken."""
    from api.jobs._runner import _claim

    def queue(job_id, owner, created, status="queued"):
        with store.transaction() as conn:
            conn.execute("INSERT INTO jobs (job_id, kind, trial_id, status, progress, params,"
                         " created, owner) VALUES (?, 'fit', NULL, ?, 0, '{}', ?, ?)",
                         (job_id, status, created, owner))

    for i in range(4):
        queue(f"a{i}", "a", f"2026-01-01T00:00:0{i}")
    queue("b0", "b", "2026-01-01T00:00:05")
    queue("c0", "c", "2026-01-01T00:00:04", status="failed")
    queue("z0", None, "2026-01-01T00:00:06")  # a job queued before owners were recorded
    taken = [_claim(store, f"w{i}")["job_id"] for i in range(3)]
    assert taken == ["a0", "b0", "z0"]  # a is running, so b's and the unowned job go first
    assert _claim(store, "w3")["job_id"] == "a1"  # every caller runs one: the oldest
    with store.connect() as conn:
        rows = dict(conn.execute("SELECT job_id, worker FROM jobs WHERE status = 'running'"))
    assert rows == {"a0": "w0", "b0": "w1", "z0": "w2", "a1": "w3"}
    assert _claim(store, "w4", "c0") is None and _claim(store, "w4", "a0") is None


def test_an_index_made_before_owners_and_workers_gains_them(tmp_path):
    """Opening an index whose jobs table lacks the owner and worker columns adds them; its
    jobs keep their rows and are claimable."""
    import sqlite3

    from api.jobs._runner import _claim
    from api.store import TrialStore

    (tmp_path / "trials").mkdir()
    with sqlite3.connect(tmp_path / "index.sqlite") as conn:
        conn.execute("CREATE TABLE jobs (job_id TEXT PRIMARY KEY, kind TEXT NOT NULL, trial_id"
                     " TEXT, status TEXT NOT NULL, progress REAL NOT NULL DEFAULT 0, params TEXT"
                     " NOT NULL, created TEXT NOT NULL, started TEXT, finished TEXT,"
                     " result_url TEXT, error TEXT)")
        conn.execute("INSERT INTO jobs (job_id, kind, status, params, created) VALUES"
                     " ('00000000000000aa', 'fit', 'queued', '{}', '2026-01-01T00:00:00')")
    store = TrialStore(tmp_path)
    with store.connect() as conn:
        columns = {row[1] for row in conn.execute("PRAGMA table_info(jobs)")}
    assert {"owner", "worker"} <= columns
    assert _claim(store, "w")["job_id"] == "00000000000000aa"


def test_concurrent_submissions_share_commits_and_keep_the_limits(store, paused_runner):
    """16 threads submit at once: the rows are committed in shared transactions, yet exactly
    max_queued_jobs_per_key per caller and max_queued_jobs in all are accepted."""
    import threading

    from api.core import Settings, TooManyJobs

    settings = Settings(data_dir=store.data_dir, job_executor="thread", max_queued_jobs=20,
                        max_queued_jobs_per_key=6)
    runner = JobRunner(store, settings)
    commits = []
    real_commit = JobRunner._commit_batch

    def counting_commit(self, batch):
        commits.append(len(batch))
        return real_commit(self, batch)

    outcomes: dict[str, list] = {"a": [], "b": [], "c": [], "d": []}
    start = threading.Barrier(16)

    def client(owner):
        start.wait()
        for _ in range(3):
            try:
                outcomes[owner].append(runner.submit("fit", None, {}, owner=owner)["job_id"])
            except TooManyJobs as refusal:
                outcomes[owner].append(refusal)

    JobRunner._commit_batch = counting_commit
    try:
        threads = [threading.Thread(target=client, args=("abcd"[i % 4],)) for i in range(16)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        JobRunner._commit_batch = real_commit
    accepted = {owner: [o for o in got if isinstance(o, str)] for owner, got in outcomes.items()}
    assert sum(map(len, accepted.values())) == 20  # the queue's limit
    assert all(len(ids) <= 6 for ids in accepted.values())  # each caller's limit
    assert sum(commits) == 48  # every submission went through a commit, once
    with store.connect() as conn:
        rows = {r[0] for r in conn.execute("SELECT job_id FROM jobs WHERE status = 'queued'")}
    assert rows == {job_id for ids in accepted.values() for job_id in ids}
    refusals = [o for got in outcomes.values() for o in got if not isinstance(o, str)]
    assert len(refusals) == 28 and all(r.retry_after_s >= 1 for r in refusals)


def test_loop_submissions_share_commits_refuse_one_by_one_and_wake_the_workers_once_per_batch(
        store, paused_runner, monkeypatch):
    """submit_async (the fit route): 24 requests of the event loop at once are committed in a
    few shared transactions; a refused check answers its own request only; the limits hold;
    each committed batch wakes the workers once, after its commit, even the batch of a request
    cancelled while it waits."""
    import asyncio

    from api.core import NotFound, Settings, TooManyJobs

    settings = Settings(data_dir=store.data_dir, job_executor="thread", max_queued_jobs=20,
                        max_queued_jobs_per_key=100)
    runner = JobRunner(store, settings)
    commits, wakes = [], []
    real_commit = JobRunner._commit_batch

    def queued_now():
        with store.connect() as conn:
            return {r[0] for r in conn.execute("SELECT job_id FROM jobs WHERE status = 'queued'")}

    monkeypatch.setattr(JobRunner, "_commit_batch",
                        lambda self, batch: (commits.append(len(batch)), real_commit(self, batch)))
    monkeypatch.setattr(JobRunner, "_wake", lambda self: wakes.append(queued_now()))

    def refuse():
        raise NotFound("unknown trial 'x'")

    async def scenario():
        calls = [runner.submit_async("fit", None, {"i": i}, owner="a",
                                     check=refuse if i % 4 == 3 else None) for i in range(24)]
        outcomes = await asyncio.gather(*calls, return_exceptions=True)
        late = asyncio.ensure_future(runner.submit_async("fit", None, {"late": 1}, owner="b"))
        await asyncio.sleep(0)  # queued in a batch, then the client goes away
        late.cancel()
        await asyncio.sleep(0.5)
        return outcomes

    outcomes = asyncio.run(scenario())
    refused = [o for o in outcomes if isinstance(o, NotFound)]
    accepted = [o["job_id"] for o in outcomes if isinstance(o, dict)]
    assert len(refused) == 6 and all(str(o) == "unknown trial 'x'" for o in refused)
    assert len(accepted) == 18  # 24 - 6 refused, all within the queue of 20
    assert not [o for o in outcomes if isinstance(o, TooManyJobs)]
    assert len(commits) < 18 and sum(commits) == 18 + 1  # shared transactions; the late one too
    assert len(wakes) == len(commits)  # one wake-up per committed batch
    assert all(a < b for a, b in zip(wakes, wakes[1:]))  # each after its batch's commit
    assert set(accepted) < wakes[-1] and len(wakes[-1]) == 19 and wakes[-1] == queued_now()
    with store.connect() as conn:
        owners = dict(conn.execute("SELECT job_id, owner FROM jobs").fetchall())
    assert {owners[job_id] for job_id in accepted} == {"a"} and set(owners.values()) == {"a", "b"}


def test_a_loop_batch_whose_workers_cannot_start_is_answered_so_and_the_next_goes_on(
        store, paused_runner, monkeypatch):
    """A wake-up that fails (no worker can start) answers its batch's requests with the error
    (their rows stay queued for the next server); none hangs and the next batch is accepted."""
    import asyncio

    from api.core import Settings

    runner = JobRunner(store, Settings(data_dir=store.data_dir, job_executor="thread"))
    failures = [RuntimeError("cannot start a worker process")]

    def wake(self):
        if failures:
            raise failures.pop()

    monkeypatch.setattr(JobRunner, "_wake", wake)

    async def scenario():
        first = await asyncio.wait_for(asyncio.gather(
            *(runner.submit_async("fit", None, {}, owner=owner) for owner in ("a", "b")),
            return_exceptions=True), timeout=60)
        return first, await asyncio.wait_for(runner.submit_async("fit", None, {}), timeout=60)

    (one, two), later = asyncio.run(scenario())
    assert all(isinstance(o, RuntimeError) and "cannot start" in str(o) for o in (one, two))
    with store.connect() as conn:
        statuses = conn.execute("SELECT status, COUNT(*) FROM jobs GROUP BY status").fetchall()
    assert [tuple(r) for r in statuses] == [("queued", 3)]
    assert later["status"] == "queued"


def test_a_worker_stopped_during_its_claim_puts_the_job_back(store, monkeypatch):
    """The runner going down while an idle worker claims (its requeue may come first): the
    worker returns the job to the queue unrun and stops."""
    import threading

    from api.jobs import _kinds, _runner

    ran = []
    monkeypatch.setitem(_kinds.KINDS, "fit", lambda *args: ran.append(args) or "/api/v1/x")
    with store.transaction() as conn:
        conn.execute("INSERT INTO jobs (job_id, kind, trial_id, status, progress, params,"
                     " created, owner) VALUES ('00000000000000cc', 'fit', NULL, 'queued', 0, '{}',"
                     " ?, 'a')", (utc_now(),))
    stop = _runner._Flag()
    real_claim = _runner._claim

    def claim_then_stop(store_, worker, job_id=None):
        row = real_claim(store_, worker, job_id)
        stop.value = 1  # the runner's shutdown lands between the claim and the work
        return row

    monkeypatch.setattr(_runner, "_claim", claim_then_stop)
    worker = threading.Thread(target=_runner.work_queue,
                              args=(str(store.data_dir), "w-1", threading.BoundedSemaphore(1),
                                    stop, 60.0))
    worker.start()
    worker.join(10)
    assert not worker.is_alive() and ran == []
    with store.connect() as conn:
        row = conn.execute("SELECT status, worker, started FROM jobs").fetchone()
    assert tuple(row) == ("queued", None, None)
