"""Parallel uploads, processing jobs and reads: nothing lost, nothing corrupted."""

from __future__ import annotations

import io
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from tests.api.support import TRIAL_BODY, tiny_recording

N_TRIALS = 8


def npy(frames) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, frames)
    return buffer.getvalue()


def test_parallel_uploads_jobs_and_reads(client, auth, store):
    ids = [client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
           for _ in range(N_TRIALS)]
    frames = {trial_id: tiny_recording(n_frames=5, seed=i).frames for i, trial_id in enumerate(ids)}
    stop = threading.Event()
    read_statuses = []

    def reader():
        while not stop.is_set():
            for trial_id in ids:
                response = client.get(f"/api/v1/trials/{trial_id}")
                read_statuses.append(response.status_code)
                assert response.json()["trial_id"] == trial_id
            read_statuses.append(client.get("/api/v1/trials").status_code)

    def upload(trial_id):
        # twice each: exactly one of the two may win, the other is a 409
        codes = []
        for _ in range(2):
            response = client.put(f"/api/v1/trials/{trial_id}/recording",
                                  content=npy(frames[trial_id]), params={"frame_interval_s": 1e-3},
                                  headers={**auth, "Content-Type": "application/x-npy"})
            codes.append(response.status_code)
        return sorted(codes)

    def process(trial_id):
        # store-level writes of versioned results, concurrently with the HTTP jobs
        return [store.add_fit(trial_id, {"k": float(i), "model": "test"}, {"i": i})
                for i in range(3)]

    readers = [threading.Thread(target=reader) for _ in range(2)]
    for thread in readers:
        thread.start()
    try:
        with ThreadPoolExecutor(8) as pool:
            upload_codes = list(pool.map(upload, ids + ids))
            versions = list(pool.map(process, ids))
            jobs = list(pool.map(lambda t: client.post(
                f"/api/v1/trials/{t}/tracks", json={"preset": "fast"}, headers=auth).json(), ids))
        finished = []
        for job in jobs:
            deadline = time.monotonic() + 120
            while True:
                state = client.get(f"/api/v1/jobs/{job['job_id']}").json()
                if state["status"] in ("succeeded", "failed") or time.monotonic() > deadline:
                    finished.append(state)
                    break
                time.sleep(0.05)
    finally:
        stop.set()
        for thread in readers:
            thread.join()

    # four uploads per trial (two threads x two tries): exactly one 201
    per_trial = {trial_id: [] for trial_id in ids}
    for trial_id, codes in zip(ids + ids, upload_codes):
        per_trial[trial_id] += codes
    assert all(sorted(codes) == [201, 409, 409, 409] for codes in per_trial.values()), per_trial
    assert set(read_statuses) == {200}
    for trial_id, fit_versions in zip(ids, versions):
        np.testing.assert_array_equal(store.read_recording(trial_id).frames, frames[trial_id])
        assert sorted(fit_versions) == [1, 2, 3]
        assert [store.read_fit(trial_id, v)["provenance"]["i"] for v in (1, 2, 3)] == [0, 1, 2]
    # noise frames: the jobs end (failed or succeeded) and none is lost
    assert len(finished) == N_TRIALS
    assert all(state["status"] in ("succeeded", "failed") for state in finished)
    assert store.check() == []
