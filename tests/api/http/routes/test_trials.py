"""Health, materials and trials CRUD: status codes and full bodies."""

from __future__ import annotations

import math

import pytest

import fitting
from tests.api.support import BEADS, STEEL, TRIAL_BODY

STEEL_BALL = fitting.PROJECTILES[STEEL]
GLASS = fitting.MEDIA[BEADS]


def expected_meta() -> dict:
    return {
        "projectile": {
            "slug": STEEL, "name": STEEL_BALL.name, "shape": "sphere",
            "diameter_cm": STEEL_BALL.diameter_cm, "length_cm": None,
            "density_g_cm3": STEEL_BALL.density_g_cm3, "mass_g": STEEL_BALL.mass_g,
            "effective_diameter_cm": STEEL_BALL.effective_diameter_cm,
        },
        "medium": {
            "slug": BEADS, "name": GLASS.name, "density_g_cm3": GLASS.density_g_cm3,
            "mu": GLASS.mu, "repose_angle_deg": GLASS.repose_angle_deg,
            "grain_size_mm": list(GLASS.grain_size_mm),
        },
        "free_fall_cm": 5.0, "total_drop_cm": None,
        "camera": {"cm_per_px": 0.0035, "stripe_pitch_cm": 0.03, "frame_rate_hz": 20000.0,
                   "exposure_s": None, "bit_depth": None, "source": None},
        "g_cm_s2": 980.0, "notes": "test",
    }


def test_materials_lists_the_catalogue(client):
    response = client.get("/api/v1/materials")
    assert response.status_code == 200
    body = response.json()
    assert [p["slug"] for p in body["projectiles"]] == sorted(fitting.PROJECTILES)
    assert [m["slug"] for m in body["media"]] == sorted(fitting.MEDIA)
    steel = next(p for p in body["projectiles"] if p["slug"] == STEEL)
    assert steel == {**expected_meta()["projectile"], "source": "paper"}


def test_create_read_list_delete(client, auth):
    response = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth)
    assert response.status_code == 201
    created = response.json()
    assert created == {"trial_id": created["trial_id"], "created": created["created"],
                       "meta": expected_meta(), "recording": None, "tracks": [], "fits": [],
                       "latest_fit": None, "meta_version": 1, "synthetic": False,
                       "error": None}
    trial_id = created["trial_id"]
    assert client.get(f"/api/v1/trials/{trial_id}").json() == created
    listing = client.get("/api/v1/trials", params={"projectile": STEEL, "limit": 10})
    assert listing.status_code == 200
    assert listing.json() == {"data": [created], "count": 1, "limit": 10, "offset": 0}
    assert client.get("/api/v1/trials", params={"medium": "rice"}).json()["count"] == 0
    response = client.delete(f"/api/v1/trials/{trial_id}", headers=auth)
    assert response.status_code == 204 and response.content == b""
    response = client.get(f"/api/v1/trials/{trial_id}")
    assert response.status_code == 404
    assert response.json() == {"detail": f"unknown trial '{trial_id}'"}


def test_list_filters_and_pagination(client, auth):
    ids = []
    for height in (1.0, 5.0, 20.0):
        body = {**TRIAL_BODY, "free_fall_cm": height}
        ids.append(client.post("/api/v1/trials", json=body, headers=auth).json()["trial_id"])
    page = client.get("/api/v1/trials", params={"limit": 2, "offset": 1}).json()
    assert [t["trial_id"] for t in page["data"]] == ids[1:]
    assert page["count"] == 3
    window = client.get("/api/v1/trials",
                        params={"free_fall_min_cm": 2, "free_fall_max_cm": 10}).json()
    assert [t["trial_id"] for t in window["data"]] == [ids[1]]
    later = client.get("/api/v1/trials", params={"created_after": "2999-01-01T00:00:00Z"}).json()
    assert later == {"data": [], "count": 0, "limit": 100, "offset": 0}
    assert client.get("/api/v1/trials", params={"has_recording": True}).json()["count"] == 0


def test_explicit_properties_resolve_mass(client, auth):
    body = {"projectile": {"shape": "cylinder", "diameter_cm": 1.0, "length_cm": 2.0,
                           "mass_g": 10.0},
            "medium": {"density_g_cm3": 1.5, "mu": 1.0}, "total_drop_cm": 30.0}
    response = client.post("/api/v1/trials", json=body, headers=auth)
    assert response.status_code == 201
    meta = response.json()["meta"]
    assert meta["projectile"] == {"slug": None, "name": None, "shape": "cylinder",
                                  "diameter_cm": 1.0, "length_cm": 2.0,
                                  "density_g_cm3": pytest.approx(10.0 / (math.pi / 2)),
                                  "mass_g": 10.0,
                                  "effective_diameter_cm": pytest.approx(3 * math.pi / 8)}
    assert meta["medium"] == {"slug": None, "name": None, "density_g_cm3": 1.5, "mu": 1.0,
                              "repose_angle_deg": pytest.approx(45.0), "grain_size_mm": None}


@pytest.mark.parametrize(
    ("change", "loc", "msg"),
    [
        ({"projectile": "no_such_ball"}, ["body", "projectile"], "unknown projectile 'no_such_ball'"),
        ({"free_fall_cm": -1.0}, ["body", "free_fall_cm"], "greater than or equal to 0"),
        ({"camera": {"cm_per_px": 0}}, ["body", "camera", "cm_per_px"], "greater than 0"),
        ({"g_cm_s2": "NaN"}, ["body", "g_cm_s2"], "finite number"),
        ({"colour": "red"}, ["body", "colour"], "Extra inputs are not permitted"),
    ],
)
def test_invalid_trial_is_422_naming_the_field(client, auth, change, loc, msg):
    response = client.post("/api/v1/trials", json={**TRIAL_BODY, **change}, headers=auth)
    assert response.status_code == 422
    issues = response.json()["detail"]
    assert any(issue["loc"] == loc and msg in issue["msg"] for issue in issues), issues


def test_nan_in_raw_json_is_422(client, auth):
    text = '{"projectile": "steel_ball_2p54cm", "medium": "glass_beads", "free_fall_cm": NaN}'
    response = client.post("/api/v1/trials", content=text, headers={
        **auth, "Content-Type": "application/json"})
    assert response.status_code == 422
    assert response.json() == {"detail": [{"loc": ["body", "free_fall_cm"],
                                           "msg": "Input should be a finite number",
                                           "type": "finite_number"}]}


def test_negative_mass_names_the_field(client, auth):
    body = {**TRIAL_BODY, "projectile": {"shape": "sphere", "diameter_cm": 1.0, "mass_g": -3}}
    response = client.post("/api/v1/trials", json=body, headers=auth)
    assert response.status_code == 422
    assert response.json() == {"detail": [{"loc": ["body", "projectile", "mass_g"],
                                           "msg": "Input should be greater than 0",
                                           "type": "greater_than"}]}


@pytest.mark.parametrize("path", [
    "/api/v1/trials/..%2F..%2Fetc%2Fpasswd",
    "/api/v1/trials/../../index.sqlite",
    "/api/v1/trials/%2e%2e/recording",
    "/api/v1/trials/0123456789ABCDEF",
    "/api/v1/trials/0123456789abcdef0",
])
def test_path_traversal_never_reaches_files(client, path):
    response = client.get(path)
    assert response.status_code in (404, 422)
    assert "root:" not in response.text and "SQLite" not in response.text


def test_malformed_id_is_422_and_unknown_is_404(client, auth):
    response = client.get("/api/v1/trials/not-an-id")
    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["path", "trial_id"]
    response = client.delete("/api/v1/trials/0123456789abcdef", headers=auth)
    assert response.status_code == 404
    assert response.json() == {"detail": "unknown trial '0123456789abcdef'"}


@pytest.mark.parametrize("column, stored, problem", [
    ("meta", "{not json", "the stored metadata (meta) is not valid JSON (JSONDecodeError: "
                          "Expecting property name enclosed in double quotes: line 1 column 2 "
                          "(char 1))"),
    ("meta", '["a", "list"]', "the stored metadata (meta) is not a JSON object (got list)"),
    ("recording", '"abc"', "the stored recording summary is not a JSON object (got str)"),
    ("recording", '{"n_frames": "many"}',
     "the stored trial does not validate (recording.n_frames: Input should be a valid integer, "
     "unable to parse string as an integer; recording.rows: Field required; recording.cols: "
     "Field required; recording.dtype: Field required; recording.size_bytes: Field required)"),
    ("meta_version", "x", "meta_version is not an integer ('x')"),
])
def test_a_bad_stored_row_never_breaks_the_listing(client, auth, store, column, stored, problem):
    """Issue 12: one corrupt index row (unparsable or invalid JSON, a wrong type) is listed with
    an error marker; the other trials are listed as before; GET of it is a 409 saying what."""
    ids = [client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
           for _ in range(3)]
    good = client.get("/api/v1/trials").json()["data"]
    with store.connect() as conn:
        conn.execute(f"UPDATE trials SET {column} = ? WHERE trial_id = ?", (stored, ids[1]))
    response = client.get("/api/v1/trials")
    assert response.status_code == 200
    body = response.json()
    assert body["count"] == 3
    assert [t["trial_id"] for t in body["data"]] == [t["trial_id"] for t in good]
    listed = {t["trial_id"]: t for t in body["data"]}
    assert listed[ids[0]] == next(t for t in good if t["trial_id"] == ids[0])
    assert listed[ids[2]] == next(t for t in good if t["trial_id"] == ids[2])
    created = listed[ids[1]]["created"]
    assert listed[ids[1]] == {"trial_id": ids[1], "created": created, "meta": {},
                              "recording": None, "tracks": [], "fits": [], "latest_fit": None,
                              "meta_version": 1, "synthetic": False, "error": problem}
    one = client.get(f"/api/v1/trials/{ids[1]}")
    assert (one.status_code, one.json()) == (409, {
        "detail": f"trial '{ids[1]}' cannot be read from the index: {problem}; correct or "
                  "delete it"})
    # the bad trial can still be deleted, and then the listing is clean
    assert client.delete(f"/api/v1/trials/{ids[1]}", headers=auth).status_code == 204
    assert [t["trial_id"] for t in client.get("/api/v1/trials").json()["data"]] == [ids[0], ids[2]]


def test_the_listing_follows_every_change_and_keeps_a_bounded_memo(client, auth, monkeypatch):
    """Listed JSON is kept by each index row's values: a correction or a deletion shows at
    once, and no more than the memo's bound of rows is kept."""
    from api.http._memo import AnswerMemo
    from api.http.routes import trials as route

    monkeypatch.setattr(route, "LISTED", AnswerMemo(max_entries=2, max_bytes=10**6))
    ids = [client.post("/api/v1/trials", json={**TRIAL_BODY, "notes": f"n{i}"},
                       headers=auth).json()["trial_id"] for i in range(4)]
    first = client.get("/api/v1/trials").json()["data"]
    assert [t["meta"]["notes"] for t in first] == ["n0", "n1", "n2", "n3"]
    assert len(route.LISTED) <= 2
    patched = client.patch(f"/api/v1/trials/{ids[2]}", json={"notes": "corrected"}, headers=auth)
    assert patched.status_code == 200
    again = client.get("/api/v1/trials").json()["data"]
    assert [t["meta"]["notes"] for t in again] == ["n0", "n1", "corrected", "n3"]
    assert again[2] == patched.json() and again[2]["meta_version"] == 2
    assert [t for i, t in enumerate(again) if i != 2] == [t for i, t in enumerate(first) if i != 2]
    assert client.delete(f"/api/v1/trials/{ids[0]}", headers=auth).status_code == 204
    assert [t["trial_id"] for t in client.get("/api/v1/trials").json()["data"]] == ids[1:]
    assert len(route.LISTED) <= 2


@pytest.mark.parametrize("query, loc, message", [
    ({"limit": 0}, ["query", "limit"], "Input should be greater than or equal to 1"),
    ({"fit_status": "great"}, ["query", "fit_status"], "Input should be 'ok', 'warning' or 'failed'"),
    ({"free_fall_min_cm": "inf"}, ["query", "free_fall_min_cm"], "Input should be a finite number"),
    ({"created_after": "yesterday"}, ["query", "created_after"], "Input should be a valid datetime"),
])
def test_a_bad_listing_query_is_422_naming_the_parameter(client, query, loc, message):
    response = client.get("/api/v1/trials", params=query)
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert [d["loc"] for d in detail] == [loc]
    assert detail[0]["msg"].startswith(message)


def test_the_listing_query_is_documented_parameter_by_parameter(client):
    operation = client.get("/openapi.json").json()["paths"]["/api/v1/trials"]["get"]
    parameters = {p["name"]: p for p in operation["parameters"] if p["in"] == "query"}
    assert set(parameters) == {"projectile", "medium", "created_after", "created_before",
                               "free_fall_min_cm", "free_fall_max_cm", "has_recording",
                               "fit_status", "synthetic", "limit", "offset"}
    assert parameters["limit"]["schema"]["maximum"] == 1000
    assert parameters["fit_status"]["description"] == (
        "Only trials whose latest fit has this verdict.")
