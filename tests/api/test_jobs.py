"""Jobs: acquisition, processing and fit jobs end to end, failures, restarts."""

from __future__ import annotations

import os
import signal
import time

import pytest

import fitting
from api.jobs import INTERRUPTED, JobRunner
from api.core import utc_now
from tests.api.conftest import TRIAL_BODY, make_client, tiny_recording

PREFIX = "/api/v1"


def wait_job(client, job_id: str, timeout_s: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        job = client.get(f"{PREFIX}/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed") or time.monotonic() > deadline:
            return job
        time.sleep(0.05)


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
    assert lines[0] == "t_s,z_cm,v_cm_s,a_cm_s2,z_err_cm,v_err_cm_s,a_err_cm_s2,valid"
    assert len(lines) == 1 + -(-n // 100) and float(lines[2].split(",")[0]) == pytest.approx(track["t_s"][100])

    response = client.post(f"{PREFIX}/trials/{trial_id}/fits", json={}, headers=auth)
    assert response.status_code == 202
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job["error"]
    fit = client.get(job["result_url"]).json()
    truth = store.read_recording(trial_id).meta["truth"]
    assert fit["version"] == 1 and fit["track_version"] == 1
    assert fit["v0"] == pytest.approx(truth["v0_cm_s"], rel=0.05)
    assert fit["k"] == pytest.approx(truth["k"], rel=0.3)
    assert set(fit["stderr"]) >= {"k", "v0"}
    listing = client.get(f"{PREFIX}/trials/{trial_id}/fits").json()["data"]
    assert [item["version"] for item in listing] == [1]
    table = client.get(job["result_url"], params={"format": "csv"}).text.splitlines()
    assert table[0] == "parameter,value,stderr,units" and table[1].startswith("k,")
    assert client.get(f"{PREFIX}/trials/{trial_id}").json()["latest_fit"]["k"] == fit["k"]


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
                           json={"overrides": {"no_such_setting": 1}}, headers=auth)
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "failed" and job["result_url"] is None
    assert job["error"].split(":")[0] in {"TypeError", "ValueError", "NoStripes"}
    assert store.list_tracks(trial_id) == []
    listed = client.get(f"{PREFIX}/jobs", params={"trial_id": trial_id}).json()["data"]
    assert listed == [job]


def test_restart_marks_unfinished_jobs_failed(settings, store):
    trial_id = store.create_trial({"projectile": {}, "medium": {}})
    with store.transaction() as conn:
        for job_id, status in (("00000000000000aa", "running"), ("00000000000000bb", "queued"),
                               ("00000000000000cc", "succeeded")):
            conn.execute("INSERT INTO jobs (job_id, kind, trial_id, status, progress, params,"
                         " created) VALUES (?, 'process', ?, ?, 0.5, '{}', ?)",
                         (job_id, trial_id, status, utc_now()))
    with make_client(settings) as client:
        running = client.get(f"{PREFIX}/jobs/00000000000000aa").json()
        queued = client.get(f"{PREFIX}/jobs/00000000000000bb").json()
        done = client.get(f"{PREFIX}/jobs/00000000000000cc").json()
        assert (running["status"], running["error"]) == ("failed", INTERRUPTED)
        assert (queued["status"], queued["error"]) == ("failed", INTERRUPTED)
        assert running["finished"] is not None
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


def test_process_pool_runs_jobs_in_worker_processes(settings, store, caplog):
    trial_id = store.create_trial({"projectile": {}, "medium": {}, "camera": {}})
    store.put_recording(trial_id, tiny_recording())
    runner = JobRunner(store, settings.model_copy(update={"job_executor": "process",
                                                          "job_workers": 1}))
    try:
        job = runner.submit("process", trial_id, {"settings": {"preset": "nonexistent"}})
        done = runner.wait(job["job_id"], timeout_s=120)
        assert done["status"] == "failed" and done["started"] is not None
        assert "preset" in done["error"]
        # a worker that dies breaks the pool; the next job gets a fresh one
        for pid in list(runner._executor._processes):
            os.kill(pid, signal.SIGKILL)
        time.sleep(0.5)
        job = runner.submit("process", trial_id, {"settings": {"preset": "nonexistent"}})
        again = runner.wait(job["job_id"], timeout_s=120)
    finally:
        runner.shutdown()
    assert again["status"] == "failed" and "preset" in again["error"]
    assert any("job pool broken" in record.getMessage() for record in caplog.records)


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
    assert len(joint["v0"]) == 2
    assert joint["v0"][0] == pytest.approx(truth["v0_cm_s"], rel=0.05)
    assert joint["k"] == pytest.approx(truth["k"], rel=0.3)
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
