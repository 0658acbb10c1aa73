"""Faults of the storage: a full disk answers 507 for writes while reads go on; error
details never name server paths or process ids; overflowing inputs are 422, not 500."""

from __future__ import annotations

import errno
import sqlite3

import pytest

from api.core import public_message
from api.store import TrialStore
from tests.api.support import TRIAL_BODY

DISK_FULL = {"detail": "insufficient storage: the data directory's disk is full (or over "
                       "quota); nothing was written, reads still work"}


def test_full_disk_on_upload_is_507_and_reads_go_on(client, auth, monkeypatch, store):
    trial_id = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]

    def no_space(self, trial_id, recording, *, replace=False):
        raise OSError(errno.ENOSPC, "No space left on device", str(self.data_dir / "x.h5"))

    monkeypatch.setattr(TrialStore, "put_recording", no_space)
    import numpy as np
    import io
    buffer = io.BytesIO()
    np.save(buffer, np.zeros((4, 8, 8), np.uint16))
    response = client.put(f"/api/v1/trials/{trial_id}/recording", content=buffer.getvalue(),
                          headers={**auth, "Content-Type": "application/x-npy"},
                          params={"frame_interval_s": 1e-3})
    assert (response.status_code, response.json()) == (507, DISK_FULL)
    assert list((store.data_dir / "uploads").iterdir()) == []
    assert client.get(f"/api/v1/trials/{trial_id}").status_code == 200
    assert client.get("/api/v1/trials").json()["count"] == 1


def test_full_index_is_507(client, auth, monkeypatch):
    def full(self, meta):
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(TrialStore, "create_trial", full)
    response = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth)
    assert (response.status_code, response.json()) == (507, DISK_FULL)
    assert client.get("/api/v1/trials").status_code == 200


def test_locked_index_is_503_with_retry_after(client, auth, monkeypatch):
    def locked(self, meta):
        raise sqlite3.OperationalError("database is locked")

    monkeypatch.setattr(TrialStore, "create_trial", locked)
    response = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth)
    assert response.status_code == 503
    assert response.headers["retry-after"] == "1"
    assert response.json() == {"detail": "the trial index is busy; retry shortly"}


def test_error_details_never_name_server_paths(client, auth, monkeypatch, store):
    trial_id = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    from api.core import InvalidInput
    from api.http.routes import recording

    def leaky(path, *args, **kwargs):
        raise InvalidInput(f"cannot read {path} (opened by pid 4242) nor /etc/impactlab/x.conf")

    monkeypatch.setattr(recording, "parse_upload", leaky)
    response = client.put(f"/api/v1/trials/{trial_id}/recording", content=b"x",
                          headers={**auth, "Content-Type": "application/x-npy"},
                          params={"frame_interval_s": 1e-3})
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert str(store.data_dir) not in detail and "4242" not in detail and "/etc" not in detail
    assert detail.startswith("cannot read <data>/uploads/.tmp-")
    assert detail.endswith("-upload.bin (opened by pid <n>) nor <path>/x.conf")


def test_unexpected_os_error_is_a_json_500_without_paths(store_path, auth, monkeypatch):
    from fastapi.testclient import TestClient

    from api import Settings, create_app

    def broken(self, meta):
        raise PermissionError(errno.EACCES, "Permission denied", "/srv/secret/index.sqlite")

    monkeypatch.setattr(TrialStore, "create_trial", broken)
    app = create_app(Settings(data_dir=store_path, job_executor="thread"))
    with TestClient(app, raise_server_exceptions=False) as client:
        response = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth)
    assert (response.status_code, response.json()) == (
        500, {"detail": "internal error (logged by the server)"})


def test_dates_at_the_end_of_the_calendar_are_not_500(client):
    response = client.get("/api/v1/trials",
                          params={"created_after": "0001-01-01T00:00:00+14:00"})
    assert response.status_code in (200, 422)
    if response.status_code == 200:
        assert response.json()["count"] == 0


@pytest.mark.parametrize(("text", "roots", "expected"), [
    ("[Errno 2] No such file: '/data/trials/ab/.tmp-1234-abc-recording.h5'", (),
     "[Errno 2] No such file: '<path>/.tmp-abc-recording.h5'"),
    ("see /api/v1/jobs/abc and POST .../tracks", (), "see /api/v1/jobs/abc and POST .../tracks"),
    ("lock held by pid 77 in /srv/d/server.lock", ("/srv/d",),
     "lock held by pid <n> in <data>/server.lock"),
    ("http://x.example/a/b", (), "http://x.example/a/b"),
])
def test_public_message(text, roots, expected):
    assert public_message(text, *roots) == expected


@pytest.mark.parametrize("body", [
    {"projectile": {"shape": "sphere", "diameter_cm": 1e-320, "density_g_cm3": 7.8},
     "medium": "glass_beads", "free_fall_cm": 5.0},
    {"projectile": "steel_ball_2p54cm", "medium": {"density_g_cm3": 1.5, "mu": 1e-300},
     "free_fall_cm": 5.0},
])
def test_extreme_materials_are_answered_not_500(client, auth, body):
    """The issue's OverflowError/ZeroDivisionError inputs: an answer or a named 422."""
    created = client.post("/api/v1/trials", json=body, headers=auth)
    predicted = client.post("/api/v1/predictions/materials", json=body)
    for response in (created, predicted):
        assert response.status_code in (200, 201, 422), response.text
        if response.status_code == 422:
            assert isinstance(response.json()["detail"], str) and response.json()["detail"]


def test_arithmetic_errors_of_validated_inputs_are_422(client, monkeypatch, auth):
    def overflow(self, meta):
        raise OverflowError("math range error")

    monkeypatch.setattr(TrialStore, "create_trial", overflow)
    response = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth)
    assert (response.status_code, response.json()) == (422, {"detail": "math range error"})
