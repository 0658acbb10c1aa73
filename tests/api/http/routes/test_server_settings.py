"""Server settings that reach the routes: the lab's materials catalogue and require_camera."""

from __future__ import annotations

import json

import pytest

from api import Settings
from api.store import create_key
from tests.api.support import TRIAL_BODY, make_client, wait_job

PREFIX = "/api/v1"
LAB = {
    "projectiles": {"glass_marble_1cm": {"name": "Glass marble", "shape": "sphere",
                                         "diameter_cm": 1.0, "mass_g": 1.31}},
    "media": {"lab_sand": {"name": "Our sand", "density_g_cm3": 1.6, "repose_angle_deg": 33.0}},
}


@pytest.fixture
def lab_client(tmp_path, monkeypatch):
    """A server configured with a lab catalogue (through the process settings)."""
    path = tmp_path / "lab.json"
    path.write_text(json.dumps(LAB), encoding="utf-8")
    settings = Settings(data_dir=tmp_path / "data", job_executor="thread", catalogue=path)
    monkeypatch.setattr("api.core._settings._configured", [settings])
    from api.core import get_settings
    get_settings.cache_clear()
    key = create_key(__import__("api").TrialStore(settings.data_dir), "write", "tests")[1]
    with make_client(settings) as client:
        yield client, {"Authorization": f"Bearer {key}"}
    get_settings.cache_clear()


def test_lab_materials_are_listed_and_usable(lab_client):
    client, auth = lab_client
    materials = client.get(f"{PREFIX}/materials").json()
    marble = next(p for p in materials["projectiles"] if p["slug"] == "glass_marble_1cm")
    assert (marble["source"], marble["mass_g"], marble["shape"]) == ("lab", 1.31, "sphere")
    assert {m["source"] for m in materials["media"]} == {"paper", "lab"}
    body = {**TRIAL_BODY, "projectile": "glass_marble_1cm", "medium": "lab_sand"}
    created = client.post(f"{PREFIX}/trials", json=body, headers=auth)
    assert created.status_code == 201, created.text
    meta = created.json()["meta"]
    assert meta["projectile"]["mass_g"] == 1.31 and meta["medium"]["name"] == "Our sand"
    assert meta["medium"]["mu"] == pytest.approx(0.6494075931975106)
    prediction = client.post(f"{PREFIX}/predictions/materials", json={
        "projectile": "glass_marble_1cm", "medium": "lab_sand", "free_fall_cm": 10.0,
        "n_points": 2})
    assert prediction.status_code == 200 and prediction.json()["mass_g"] == 1.31


def test_an_unknown_slug_names_both_catalogues(lab_client):
    client, auth = lab_client
    response = client.post(f"{PREFIX}/trials", json={**TRIAL_BODY, "projectile": "nope"},
                           headers=auth)
    assert response.status_code == 422
    (issue,) = response.json()["detail"]
    assert issue["loc"] == ["body", "projectile"]
    assert "unknown projectile 'nope'" in issue["msg"] and "glass_marble_1cm" in issue["msg"]


def test_require_camera_fails_the_fallback(tmp_path):
    settings = Settings(data_dir=tmp_path / "data", job_executor="thread", require_camera=True)
    key = create_key(__import__("api").TrialStore(settings.data_dir), "write", "tests")[1]
    auth = {"Authorization": f"Bearer {key}"}
    with make_client(settings) as client:
        trial_id = client.post(f"{PREFIX}/trials", json=TRIAL_BODY, headers=auth).json()[
            "trial_id"]
        response = client.post(f"{PREFIX}/trials/{trial_id}/acquisitions", headers=auth,
                               json={"source": "auto", "n_frames": 20})
        assert response.status_code == 202
        job = wait_job(client, response.json()["job_id"])
        assert job["status"] == "failed"
        assert "require_camera" in job["error"]
        assert client.get(f"{PREFIX}/trials/{trial_id}").json()["recording"] is None
