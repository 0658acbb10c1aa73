"""Predictions from parameters and from materials, checked against fitting."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fitting

URL = "/api/v1/predictions"
LAW = {"mass_g": 66.9, "k_g_s2": 1.0e5, "d1_cm": 5.0, "v0_cm_s": 300.0}


def test_parameters_prediction(client):
    response = client.post(f"{URL}/parameters", json={**LAW, "n_points": 50,
                                                      "depth_cm": [0.0, 1.0, 2.0]})
    assert response.status_code == 200
    body = response.json()
    law = {"m": 66.9, "k": 1.0e5, "d1": 5.0}
    depth = float(fitting.final_depth(300.0, **law))
    assert body["depth_cm"] == pytest.approx(depth, rel=1e-12)
    assert body["speed_at_depth"] == {
        "depth_cm": [0.0, 1.0, 2.0],
        "speed_cm_s": pytest.approx(list(fitting.speed_at_depth(np.array([0.0, 1.0, 2.0]),
                                                                300.0, **law)))}
    trajectory = body["trajectory"]
    assert len(trajectory["t_s"]) == 50 and trajectory["t_s"][0] == 0.0
    assert trajectory["t_s"][-1] == pytest.approx(body["stop_time_s"])
    assert trajectory["depth_cm"][-1] == pytest.approx(depth, rel=1e-4)
    assert trajectory["speed_cm_s"][-1] == 0.0 and trajectory["speed_cm_s"][-2] > 0
    # stop time: resting just after it, moving just before
    _, speed = fitting.impact_trajectory(np.array([0.0, body["stop_time_s"] * 0.999,
                                                   body["stop_time_s"] * 1.001]), 300.0, **law)
    assert speed[1] > 0 and speed[2] == 0
    assert {key: body[key] for key in ("mass_g", "k_g_s2", "d1_cm", "v0_cm_s", "f0_dyn",
                                       "g_cm_s2", "free_fall_cm", "total_drop_cm",
                                       "empirical_depth_cm")} == {
        **LAW, "f0_dyn": 0.0, "g_cm_s2": 980.0, "free_fall_cm": None, "total_drop_cm": None,
        "empirical_depth_cm": None}


def test_never_stopping_gives_null_depth(client):
    response = client.post(f"{URL}/parameters", json={**LAW, "k_g_s2": 0.0, "d1_cm": None,
                                                      "n_points": 3})
    assert response.status_code == 200
    body = response.json()
    assert (body["depth_cm"], body["stop_time_s"], body["d1_cm"]) == (None, None, None)
    # the nulls say what they stand for (issue 14); a finite answer has no flags
    assert body["nonfinite"] == {"d1_cm": "inf", "depth_cm": "inf", "stop_time_s": "inf"}
    finite = client.post(f"{URL}/parameters", json={**LAW, "n_points": 2}).json()
    assert "nonfinite" not in finite and finite["stop_time_s"] > 0
    # free fall with g: depth = v0 t + g t^2 / 2 at t = 1 s
    assert body["trajectory"]["depth_cm"] == pytest.approx([0.0, 150 + 122.5, 300 + 490.0])


def test_materials_prediction(client):
    response = client.post(f"{URL}/materials", json={
        "projectile": "steel_ball_2p54cm", "medium": "glass_beads", "free_fall_cm": 20.0,
        "n_points": 10})
    assert response.status_code == 200
    body = response.json()
    k, d1 = fitting.predict_drag("steel_ball_2p54cm", "glass_beads")
    depth = float(fitting.predict_depth("steel_ball_2p54cm", "glass_beads", free_fall_cm=20.0))
    assert body["k_g_s2"] == pytest.approx(k) and body["d1_cm"] == pytest.approx(d1)
    assert body["v0_cm_s"] == pytest.approx(math.sqrt(2 * 980.0 * 20.0))
    assert body["depth_cm"] == pytest.approx(depth)
    assert body["total_drop_cm"] == pytest.approx(20.0 + depth)
    assert body["empirical_depth_cm"] == pytest.approx(float(fitting.empirical_depth(
        "steel_ball_2p54cm", "glass_beads", 20.0 + depth)))
    assert body["mass_g"] == pytest.approx(fitting.PROJECTILES["steel_ball_2p54cm"].mass_g)


def test_materials_by_properties_equals_catalogue(client):
    ball = fitting.PROJECTILES["steel_ball_2p54cm"]
    beads = fitting.MEDIA["glass_beads"]
    explicit = client.post(f"{URL}/materials", json={
        "projectile": {"shape": "sphere", "diameter_cm": ball.diameter_cm,
                       "density_g_cm3": ball.density_g_cm3},
        "medium": {"density_g_cm3": beads.density_g_cm3,
                   "repose_angle_deg": beads.repose_angle_deg},
        "total_drop_cm": 30.0, "n_points": 5}).json()
    slugs = client.post(f"{URL}/materials", json={
        "projectile": "steel_ball_2p54cm", "medium": "glass_beads", "total_drop_cm": 30.0,
        "n_points": 5}).json()
    for key in ("k_g_s2", "d1_cm", "depth_cm", "free_fall_cm", "v0_cm_s"):
        assert explicit[key] == pytest.approx(slugs[key], rel=1e-9), key


@pytest.mark.parametrize(("body", "status", "detail"), [
    ({"projectile": "steel_ball_2p54cm", "medium": "glass_beads", "total_drop_cm": 0.01},
     422, "`total_drop_cm` must be >= "),
    ({"projectile": "steel_ball_2p54cm", "medium": "glass_beads"}, 422,
     "give exactly one of `free_fall_cm` and `total_drop_cm`"),
    ({"projectile": "steel_ball_2p54cm", "medium": "mud", "free_fall_cm": 1.0}, 422,
     "unknown medium 'mud'"),
])
def test_materials_errors(client, body, status, detail):
    response = client.post(f"{URL}/materials", json=body)
    assert response.status_code == status
    text = response.json()["detail"]
    text = text if isinstance(text, str) else " ".join(issue["msg"] for issue in text)
    assert detail in text


@pytest.mark.parametrize(("change", "loc"), [
    ({"mass_g": -1.0}, ["body", "mass_g"]),
    ({"v0_cm_s": "Infinity"}, ["body", "v0_cm_s"]),
    ({"n_points": 1}, ["body", "n_points"]),
])
def test_parameter_errors_name_the_field(client, change, loc):
    response = client.post(f"{URL}/parameters", json={**LAW, **change})
    assert response.status_code == 422
    assert [issue["loc"] for issue in response.json()["detail"]] == [loc]


def test_trajectory_matches_the_ode_and_repeats_are_equal_copies(client):
    body = {**LAW, "v0_cm_s": 287.5, "n_points": 40}
    first = client.post(f"{URL}/parameters", json=body).json()
    law = {"m": 66.9, "k": 1.0e5, "d1": 5.0}
    t_s = np.asarray(first["trajectory"]["t_s"])
    depth, speed = fitting.impact_trajectory(t_s, 287.5, **law)
    final = float(fitting.final_depth(287.5, **law))
    np.testing.assert_allclose(first["trajectory"]["depth_cm"], depth, rtol=0, atol=1e-9 * final)
    np.testing.assert_allclose(first["trajectory"]["speed_cm_s"], speed, rtol=0, atol=1e-9 * 287.5)
    assert first["stop_time_s"] == float(fitting.time_to_stop(287.5, **law))
    again = client.post(f"{URL}/parameters", json=body).json()  # the cached answer
    assert again == first

