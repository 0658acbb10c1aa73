"""The JSON and PNG endpoints of the web interface (/web/api), without a browser."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

import acquisition
import fitting
from api.web import install_web
from api.web._bridge import Settings, TrialStore, create_app, create_key

from .conftest import SAMPLES, wait_job

SAMPLE = SAMPLES / "steel_beads_h20.h5"
TRIAL = {"projectile": "steel_ball_2p54cm", "medium": "glass_beads", "free_fall_cm": 20.0,
         "camera": {"cm_per_px": 0.0035}}


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A client of a store with one processed and fitted trial (sample steel_beads_h20) and
    one trial without a recording; read-only for the tests."""
    data_dir = tmp_path_factory.mktemp("web-data") / "data"
    key = create_key(TrialStore(data_dir), "write", "web tests")[1]
    app = create_app(Settings(data_dir=data_dir, job_executor="thread"))
    install_web(app)
    with TestClient(app, headers={"Authorization": f"Bearer {key}"}) as client:
        trial_id = client.post("/api/v1/trials", json=TRIAL).json()["trial_id"]
        response = client.put(f"/api/v1/trials/{trial_id}/recording", content=SAMPLE.read_bytes(),
                              headers={"Content-Type": "application/x-hdf5"})
        assert response.status_code == 201, response.text
        wait_job(client, client.post(f"/api/v1/trials/{trial_id}/tracks", json={}).json())
        wait_job(client, client.post(f"/api/v1/trials/{trial_id}/fits", json={}).json())
        empty = client.post("/api/v1/trials", json={**TRIAL, "free_fall_cm": 5.0}).json()
        empty_id = empty["trial_id"]
        yield client, trial_id, empty_id, TrialStore(data_dir)


def test_frame_png_is_the_frame_in_grey_levels(fitted):
    client, trial_id, _, _ = fitted
    recording = acquisition.read_recording(SAMPLE)
    index = 500
    response = client.get(f"/web/api/trials/{trial_id}/frames/{index}.png")
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    assert float(response.headers["x-frame-time-s"]) == recording.timestamps_s[index]
    assert response.headers["x-frame-count"] == "1080"
    grey = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_UNCHANGED)
    raw = recording.frames[index].astype(float)
    assert grey.shape == raw.shape == (160, 20) and grey.dtype == np.uint8
    # a monotone map of the raw levels: brighter raw pixels are never darker
    order = np.argsort(raw, axis=None, kind="stable")
    assert np.all(np.diff(grey.ravel()[order].astype(int)) >= 0)
    assert grey.min() == 0 and grey.max() == 255


def test_frame_beyond_the_recording_is_404(fitted):
    client, trial_id, empty_id, _ = fitted
    response = client.get(f"/web/api/trials/{trial_id}/frames/1080.png")
    assert (response.status_code, response.json()) == (
        404, {"detail": f"trial {trial_id!r} has 1080 frames; no frame 1080"})
    response = client.get(f"/web/api/trials/{empty_id}/frames/0.png")
    assert (response.status_code, response.json()) == (
        404, {"detail": f"trial {empty_id!r} has no recording"})
    assert client.get("/web/api/trials/not-an-id/frames/0.png").status_code == 422


def test_kymograph_has_one_column_per_kept_frame(fitted):
    client, trial_id, _, _ = fitted
    response = client.get(f"/web/api/trials/{trial_id}/kymograph.png?max_columns=100")
    assert response.status_code == 200
    every = math.ceil(1080 / 100)
    assert response.headers["x-every"] == str(every) == "11"
    image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image.shape == (160, math.ceil(1080 / every)) == (160, 99)
    recording = acquisition.read_recording(SAMPLE)
    profile = recording.frames[::every, :, 5:15].astype(float).mean(axis=2).T
    # the same picture up to the grey-level map
    left, right = profile[:, 3], image[:, 3].astype(float)
    assert np.corrcoef(left, right)[0, 1] > 0.99


def test_fit_curve_is_the_force_law_at_the_fitted_parameters(fitted):
    client, trial_id, _, store = fitted
    fit = client.get(f"/api/v1/trials/{trial_id}/fits/1").json()
    curve = client.get(f"/web/api/trials/{trial_id}/fits/1/curve?max_points=100").json()
    params = dict(m=fit["mass_g"], k=fit["k_g_s2"], d1=fit["d1_cm"], g=fit["g_cm_s2"],
                  f0=fit["f0_dyn"])
    assert curve["n_points"] == fit["n_points"] == 844
    assert curve["every"] == math.ceil(844 / 100)
    depth = np.array(curve["depth_cm"])
    assert depth.size == math.ceil(844 / curve["every"])
    model = fitting.speed_at_depth(depth, fit["v0_cm_s"], **params)
    np.testing.assert_allclose(curve["fit_speed_cm_s"], model, rtol=1e-12)
    np.testing.assert_allclose(curve["residual_cm_s"],
                               np.array(curve["speed_cm_s"]) - model, rtol=1e-12, atol=1e-12)
    assert curve["final_depth_cm"] == pytest.approx(
        float(fitting.final_depth(fit["v0_cm_s"], **params)), rel=1e-12)
    assert curve["curve_depth_cm"][0] == 0.0
    assert curve["curve_speed_cm_s"][0] == pytest.approx(fit["v0_cm_s"], rel=1e-12)
    assert curve["curve_depth_cm"][-1] == pytest.approx(curve["final_depth_cm"], rel=1e-12)
    assert curve["impact"] == fit["impact"]
    quick = client.get(f"/web/api/trials/{trial_id}/fits/1/curve?samples=false").json()
    assert sorted(quick) == ["curve_depth_cm", "curve_speed_cm_s", "final_depth_cm",
                             "fit_version", "impact", "track_version", "trial_id"]
    assert quick["curve_speed_cm_s"] == curve["curve_speed_cm_s"]
    assert quick["final_depth_cm"] == curve["final_depth_cm"]
    response = client.get(f"/web/api/trials/{trial_id}/fits/9/curve")
    assert (response.status_code, response.json()) == (
        404, {"detail": f"trial {trial_id!r} has no fit version 9"})


def test_trials_table_rows_sorting_and_dates(fitted):
    client, trial_id, empty_id, store = fitted
    fit = client.get(f"/api/v1/trials/{trial_id}/fits/1").json()
    for order in ("asc", "desc"):  # trials with no fit sort last either way
        page = client.get(f"/web/api/trials?sort=depth&order={order}").json()
        assert [row["trial_id"] for row in page["data"]] == [trial_id, empty_id]
    row = page["data"][0]
    assert row["fit"] == {
        "version": 1, "model": fit["model"], "success": True,
        "k_g_s2": fit["k_g_s2"], "k_err_g_s2": fit["stderr"]["k_g_s2"], "d1_cm": fit["d1_cm"],
        "d1_err_cm": fit["stderr"]["d1_cm"], "v0_cm_s": fit["v0_cm_s"],
        "v0_err_cm_s": fit["stderr"]["v0_cm_s"],
        "depth_cm": fit["impact"]["depth_cm"], "status": fit.get("status"),
        "reasons": [reason["message"] for reason in fit.get("reasons") or []]}
    assert row["job"]["kind"] == "fit" and row["job"]["status"] == "succeeded"
    assert (row["n_frames"], row["tracks"], row["fits"]) == (1080, 1, 1)
    assert page["data"][1]["fit"] is None and page["data"][1]["job"] is None
    by_height = client.get("/web/api/trials?sort=free_fall_cm&order=desc").json()["data"]
    assert [row["free_fall_cm"] for row in by_height] == [20.0, 5.0]
    today = datetime.now(UTC).date()

    def ids(**query):
        rows = client.get("/web/api/trials", params=query).json()["data"]
        return [row["trial_id"] for row in rows]
    assert ids(created_to=today.isoformat()) == [trial_id, empty_id]
    assert ids(created_to=(today - timedelta(days=1)).isoformat()) == []
    assert ids(created_from=today.isoformat(), projectile="steel_ball_2p54cm",
               limit=1, offset=1) == [empty_id]
    pages = [ids(sort="created", order=order, limit=1, offset=offset)
             for order in ("asc", "desc") for offset in (0, 1, 2)]
    assert pages == [[trial_id], [empty_id], [], [empty_id], [trial_id], []]
    assert ids(order="desc", limit=5) == [empty_id, trial_id]
    response = client.get("/web/api/trials?sort=colour")
    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["query", "sort"]


def test_track_file_is_the_stored_hdf5(fitted):
    client, trial_id, _, store = fitted
    response = client.get(f"/web/api/trials/{trial_id}/tracks/1/file")
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/x-hdf5"
    assert response.content == (store.trial_dir(trial_id) / "track-1.h5").read_bytes()
    assert client.get(f"/web/api/trials/{trial_id}/tracks/2/file").json() == {
        "detail": f"trial {trial_id!r} has no track version 2"}


def test_campaign_numbers_are_the_joint_fit(fitted):
    client, trial_id, _, _ = fitted
    campaign = client.get("/web/api/campaign").json()
    assert campaign["n_trials"] == 1 and campaign["skipped"] == campaign["left_out"] == []
    assert campaign["n_synthetic"] == 1  # the sample is a synthetic-camera recording
    (group,) = campaign["groups"]
    assert (group["projectile"], group["medium"], group["trial_ids"]) == (
        "steel_ball_2p54cm", "glass_beads", [trial_id])
    k, d1 = fitting.predict_drag(fitting.PROJECTILES["steel_ball_2p54cm"],
                                 fitting.MEDIA["glass_beads"])
    assert (group["predicted_k_g_s2"], group["predicted_d1_cm"]) == (pytest.approx(k),
                                                                     pytest.approx(d1))
    fit = client.get(f"/api/v1/trials/{trial_id}/fits/1").json()
    assert group["k_g_s2"] == pytest.approx(fit["k_g_s2"], rel=1e-3)  # one trial: the same law
    assert [s["name"] for s in campaign["scalings"]] == [
        "d1_vs_density", "k_vs_density", "d1_vs_mu", "k_vs_mu"]
    assert [s["paper_exponent"] for s in campaign["scalings"]] == [1.0, -0.5, -1.0, 1.0]
    assert all(s["exponent"] is None for s in campaign["scalings"])  # one group: no power law


def test_pages_are_html_and_unknown_ids_rejected(fitted):
    client, trial_id, _, _ = fitted
    for path in ("/", "/trials", f"/trials/{trial_id}", "/campaign", "/predict"):
        response = client.get(path)
        assert response.status_code == 200, path
        assert response.headers["content-type"].startswith("text/html")
        assert "<main id=\"main\">" in response.text
    assert client.get("/trials/NOT-AN-ID").status_code == 200  # the page reports the API's 422
    assert client.get("/static/vendor/uplot/uPlot.iife.min.js").status_code == 200
    assert client.get("/static/vendor/uplot/LICENSE").text.startswith("The MIT License")
