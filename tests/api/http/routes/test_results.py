"""Tracks and fits as JSON and CSV (full bodies), from results stored directly."""

from __future__ import annotations

import numpy as np
import pytest

from tests.api.support import TRIAL_BODY

T = [0.0, 0.001, 0.002, 0.003]


@pytest.fixture
def stored(client, auth, store):
    trial_id = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    store.add_track(trial_id, {
        "t_s": np.array(T), "z_cm": np.array([0.0, -0.1, np.nan, -0.3]),
        "v_cm_s": np.array([-100.0, -100.0, np.nan, -100.0]), "a_cm_s2": np.zeros(4),
        "z_err_cm": np.full(4, 0.001), "v_err_cm_s": np.full(4, 0.5),
        "a_err_cm_s2": np.full(4, 2.0), "valid": np.array([1, 1, 0, 1], bool),
        "settings": {"preset": "fast"}, "quality": {"snr": 9.5}, "cm_per_px": 0.0035,
    }, {"step": "test"})
    store.add_fit(trial_id, {"k": 1.0e5, "d1": np.inf, "v0": 99.0, "f0": 0.0,
                             "stderr": {"k": 10.0, "d1": np.inf, "v0": 0.1, "f0": 0.0},
                             "model": "friction"}, {"step": "test"})
    return trial_id


def test_track_versions_and_json(client, stored, store):
    listing = client.get(f"/api/v1/trials/{stored}/tracks")
    assert listing.status_code == 200
    created = store.read_track(stored)["created"]
    assert listing.json() == {"data": [{"version": 1, "created": created, "n_samples": 4,
                                        "n_valid": 3, "t_start_s": 0.0, "t_end_s": 0.003,
                                        "preset": "fast", "status": None, "meta_version": 1,
                                        "stale": False}]}
    response = client.get(f"/api/v1/trials/{stored}/tracks/1")
    assert response.status_code == 200
    assert response.json() == {
        "trial_id": stored, "version": 1, "created": created, "every": 1, "t_s": T,
        "z_cm": [0.0, -0.1, None, -0.3], "v_cm_s": [-100.0, -100.0, None, -100.0],
        "a_cm_s2": [0.0] * 4, "z_err_cm": [0.001] * 4, "v_err_cm_s": [0.5] * 4,
        "a_err_cm_s2": [2.0] * 4, "valid": [True, True, False, True],
        "z_origin": "first_frame", "cm_per_px": 0.0035,
        "settings": {"preset": "fast"}, "quality": {"snr": 9.5}, "provenance": {"step": "test"},
        "status": None, "reasons": [], "meta_version": 1, "stale": False,
        "nonfinite": {"z_cm": {"2": "nan"}, "v_cm_s": {"2": "nan"}}}
    every = client.get(f"/api/v1/trials/{stored}/tracks/1", params={"every": 2}).json()
    assert (every["every"], every["t_s"], every["valid"]) == (2, [0.0, 0.002], [True, False])


def test_track_csv(client, stored):
    response = client.get(f"/api/v1/trials/{stored}/tracks/1", params={"format": "csv",
                                                                         "max_points": 2})
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/csv")
    assert response.text == ("# z_origin: first_frame\n"
                             "t_s,z_cm,v_cm_s,a_cm_s2,z_err_cm,v_err_cm_s,a_err_cm_s2,valid\n"
                             "0.0,0.0,-100.0,0.0,0.001,0.5,2.0,1\n"
                             "0.002,,,0.0,0.001,0.5,2.0,0\n")


def test_track_z_is_from_the_surface_once_a_fit_located_the_contact(client, stored, store):
    """Read before and after the fit: the answer kept for the first read is not the second's."""
    before = client.get(f"/api/v1/trials/{stored}/tracks/1").json()
    assert before["z_origin"] == "first_frame"
    store.add_fit(stored, {"k": 1.0e5, "d1": np.inf, "v0": 99.0, "f0": 0.0, "track_version": 1,
                           "impact": {"z_contact_cm": -0.1}, "model": "friction"},
                  {"step": "test"})
    body = client.get(f"/api/v1/trials/{stored}/tracks/1").json()
    assert body["z_origin"] == "surface"
    assert body["z_cm"] == pytest.approx([0.1, 0.0, None, -0.2])
    csv = client.get(f"/api/v1/trials/{stored}/tracks/1", params={"format": "csv"}).text
    assert csv.splitlines()[0] == "# z_origin: surface"
    assert csv.splitlines()[2].split(",")[1] == "0.1"


def test_fit_json_and_csv(client, stored, store):
    fit = store.read_fit(stored)
    listing = client.get(f"/api/v1/trials/{stored}/fits").json()
    assert listing == {"data": [{"version": 1, "created": fit["created"], "k_g_s2": 1.0e5,
                                 "d1_cm": None, "v0_cm_s": 99.0, "f0_dyn": 0.0,
                                 "model": "friction", "success": None, "status": None,
                                 "stale": False}]}
    response = client.get(f"/api/v1/trials/{stored}/fits/1")
    assert response.status_code == 200
    assert response.json() == {
        "k_g_s2": 1.0e5, "d1_cm": None, "v0_cm_s": 99.0, "f0_dyn": 0.0,
        "stderr": {"k_g_s2": 10.0, "d1_cm": None, "v0_cm_s": 0.1, "f0_dyn": 0.0,
                   "nonfinite": {"d1_cm": "inf"}},
        "model": "friction", "nonfinite": {"d1_cm": "inf"},
        "version": 1, "trial_id": stored, "created": fit["created"],
        "software_version": fit["software_version"], "provenance": {"step": "test"},
        "status": None, "reasons": [], "stale": False}
    csv = client.get(f"/api/v1/trials/{stored}/fits/1", params={"format": "csv"}).text
    assert csv == ("parameter,value,stderr,units\nk_g_s2,100000.0,10.0,g/s^2\n"
                   "d1_cm,inf,inf,cm\nv0_cm_s,99.0,0.1,cm/s\nf0_dyn,0.0,0.0,dyn\n")


def _make_old_format(store, trial_id: str) -> None:
    """Rewrite a trial's fit 1 as an earlier version stored it: k, d1, v0, f0, no flags."""
    import json
    import sqlite3

    path = store.trial_dir(trial_id) / "fit-1.json"
    document = json.loads(path.read_text(encoding="utf-8"))
    old = {"k": document.pop("k_g_s2"), "d1": document.pop("d1_cm"),
           "v0": document.pop("v0_cm_s"), "f0": document.pop("f0_dyn"),
           "stderr": {"k": 10.0, "d1": None, "v0": 0.1, "f0": 0.0}}
    document.pop("nonfinite", None)
    path.write_text(json.dumps({**document, **old}), encoding="utf-8")
    summary = {"k": old["k"], "d1": None, "v0": old["v0"], "f0": 0.0, "model": "friction",
               "success": None, "version": 1}
    with sqlite3.connect(store.data_dir / "index.sqlite") as conn:
        conn.execute("UPDATE fits SET summary = ? WHERE trial_id = ? AND version = 1",
                     (json.dumps(summary), trial_id))


def test_a_store_written_before_the_units_in_names_vocabulary_still_reads(client, stored, store):
    _make_old_format(store, stored)
    fit = client.get(f"/api/v1/trials/{stored}/fits/1").json()
    assert (fit["k_g_s2"], fit["d1_cm"], fit["v0_cm_s"], fit["f0_dyn"]) == (1.0e5, None, 99.0, 0.0)
    assert fit["stderr"] == {"k_g_s2": 10.0, "d1_cm": None, "v0_cm_s": 0.1, "f0_dyn": 0.0}
    assert not {"k", "d1", "v0", "f0"} & set(fit)
    listing = client.get(f"/api/v1/trials/{stored}/fits").json()["data"]
    assert [(s["k_g_s2"], s["v0_cm_s"]) for s in listing] == [(1.0e5, 99.0)]
    latest = client.get(f"/api/v1/trials/{stored}").json()["latest_fit"]
    assert (latest["k_g_s2"], latest["v0_cm_s"], latest["f0_dyn"]) == (1.0e5, 99.0, 0.0)
    assert not {"k", "d1", "v0", "f0"} & set(latest)
    csv = client.get(f"/api/v1/trials/{stored}/fits/1", params={"format": "csv"}).text
    assert csv.splitlines()[1] == "k_g_s2,100000.0,10.0,g/s^2"
    assert store.usable_fit(stored) == (1, None)  # the figures still find it


@pytest.mark.parametrize("path", ["tracks/2", "fits/2", "tracks/0", "fits/-1"])
def test_missing_versions(client, stored, path):
    response = client.get(f"/api/v1/trials/{stored}/{path}")
    if path.endswith("/2"):
        kind = path.split("/")[0][:-1]
        assert response.status_code == 404
        assert response.json() == {"detail": f"trial '{stored}' has no {kind} version 2"}
    else:
        assert response.status_code == 422
        assert response.json()["detail"][0]["loc"] == ["path", "version"]


def test_joint_fit_refuses_stale_and_failed_tracks(client, auth, stored, store):
    other = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    track = store.read_track(stored)
    store.add_track(other, track, {"step": "test"}, verdict={"status": "failed", "reasons": []})
    response = client.post("/api/v1/joint-fits", json={"trial_ids": [stored, other]},
                           headers=auth)
    assert (response.status_code, response.json()) == (409, {"detail": (
        f"trial {other!r}: its latest track (version 1) was judged failed; see its reasons, "
        "correct and reprocess")})
    patched = client.patch(f"/api/v1/trials/{stored}", json={"notes": "edited"}, headers=auth)
    assert patched.status_code == 200
    response = client.post("/api/v1/joint-fits", json={"trial_ids": [stored, other]},
                           headers=auth)
    assert (response.status_code, response.json()) == (409, {"detail": (
        f"trial {stored!r}: its latest track (version 1) is stale (the metadata changed "
        "since); POST .../tracks first")})
