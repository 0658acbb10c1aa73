"""Correcting a trial (PATCH, history, stale results) and filtering by verdict and source."""

from __future__ import annotations

import shutil

import pytest

from api import Settings, TrialStore
from api.pipeline import fit_stored_trial, process_trial
from api.store import create_key
from tests.api.support import TRIAL_BODY, drop_recording, make_client


@pytest.fixture(scope="module")
def fitted_source(tmp_path_factory):
    """A store holding one trial with a synthetic drop, one track and one fit, built once."""
    data_dir = tmp_path_factory.mktemp("fitted") / "data"
    store = TrialStore(data_dir)
    auth = {"Authorization": f"Bearer {create_key(store, 'write', 'builder')[1]}"}
    with make_client(Settings(data_dir=data_dir, job_executor="thread")) as client:
        trial_id = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    store.put_recording(trial_id, drop_recording(free_fall_cm=5.0, seed=1))
    process_trial(store, trial_id)
    fit_stored_trial(store, trial_id)
    return data_dir, trial_id


@pytest.fixture
def store_path(tmp_path, fitted_source):
    """Each test's own copy of the fitted store (the api conftest's fixtures build on it)."""
    shutil.copytree(fitted_source[0], tmp_path / "data")
    return tmp_path / "data"


@pytest.fixture
def fitted(fitted_source, store_path):
    """The id of the trial with a synthetic drop, one track and one fit (in this test's store)."""
    return fitted_source[1]


def test_patch_changes_only_the_given_fields_and_keeps_history(client, auth, fitted):
    before = client.get(f"/api/v1/trials/{fitted}").json()
    response = client.patch(f"/api/v1/trials/{fitted}", headers=auth,
                            json={"notes": "wrong ball", "projectile": "delrin_ball",
                                  "camera": {"cm_per_px": 0.004}})
    assert response.status_code == 200
    after = response.json()
    assert after["meta_version"] == 2
    assert after["meta"]["notes"] == "wrong ball"
    assert after["meta"]["projectile"]["slug"] == "delrin_ball"
    assert after["meta"]["camera"] == {**before["meta"]["camera"], "cm_per_px": 0.004}
    assert after["meta"]["medium"] == before["meta"]["medium"]
    assert after["meta"]["free_fall_cm"] == before["meta"]["free_fall_cm"]
    assert after["latest_fit"]["stale"] is True
    history = client.get(f"/api/v1/trials/{fitted}/history").json()["data"]
    assert [(h["meta_version"], h["meta"]) for h in history] == [
        (1, before["meta"]), (2, after["meta"])]
    assert history[0]["replaced"] is not None and history[1]["replaced"] is None
    fit = client.get(f"/api/v1/trials/{fitted}/fits/1").json()
    track = client.get(f"/api/v1/trials/{fitted}/tracks/1").json()
    assert (fit["stale"], fit["meta_version"]) == (True, 1)
    assert (track["stale"], track["meta_version"]) == (True, 1)


def test_patch_refuses_bad_values_and_needs_a_key(client, auth, fitted):
    response = client.patch(f"/api/v1/trials/{fitted}", json={"notes": "x"})
    assert response.status_code == 401
    response = client.patch(f"/api/v1/trials/{fitted}", headers=auth,
                            json={"projectile": "no_such_ball"})
    assert response.status_code == 422
    assert "unknown projectile 'no_such_ball'" in response.json()["detail"][0]["msg"]
    response = client.patch("/api/v1/trials/ffffffffffffffff", headers=auth, json={"notes": "x"})
    assert (response.status_code, response.json()) == (
        404, {"detail": "unknown trial 'ffffffffffffffff'"})


def test_fit_and_track_json_carry_the_verdict(client, fitted):
    reason = {"code": "synthetic_source", "severity": "warning",
              "message": "the recording comes from the synthetic camera, not a measurement"}
    fit = client.get(f"/api/v1/trials/{fitted}/fits/1").json()
    assert (fit["status"], fit["reasons"], fit["stale"]) == ("warning", [reason], False)
    track = client.get(f"/api/v1/trials/{fitted}/tracks/1").json()
    assert (track["status"], track["reasons"]) == ("warning", [reason])
    summary = client.get(f"/api/v1/trials/{fitted}/fits").json()["data"][0]
    assert (summary["status"], summary["track_version"], summary["stale"]) == ("warning", 1, False)


def test_trials_filter_by_latest_fit_status_and_synthetic(client, auth, fitted):
    other = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]

    def ids(**params):
        return [t["trial_id"] for t in client.get("/api/v1/trials", params=params).json()["data"]]

    assert ids(fit_status="warning") == [fitted]
    assert ids(fit_status="ok") == [] and ids(fit_status="failed") == []
    assert ids(synthetic=True) == [fitted]
    assert ids(synthetic=False) == [other]
    assert client.get(f"/api/v1/trials/{fitted}").json()["synthetic"] is True
    response = client.get("/api/v1/trials", params={"fit_status": "bad"})
    assert response.status_code == 422
