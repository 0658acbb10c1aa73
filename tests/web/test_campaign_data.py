"""The campaign's numbers (/web/api/campaign) over two groups: the exponents are the analysis's."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from api.web import install_web
from api.web._bridge import (PAPER_EXPONENTS, Settings, TrialStore, analyse_store, create_app,
                             create_key)

from .conftest import SAMPLES, wait_job

DROPS = (("steel_ball_2p54cm", 20.0, "steel_beads_h20.h5"),
         ("hollow_pp_ball", 10.0, "pp_beads_h10.h5"))


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("web-campaign") / "data"
    key = create_key(TrialStore(data_dir), "write", "web tests")[1]
    app = create_app(Settings(data_dir=data_dir, job_executor="thread"))
    install_web(app)
    ids = {}
    with TestClient(app, headers={"Authorization": f"Bearer {key}"}) as client:
        for projectile, free_fall_cm, sample in DROPS:
            body = {"projectile": projectile, "medium": "glass_beads",
                    "free_fall_cm": free_fall_cm, "camera": {"cm_per_px": 0.0035}}
            trial_id = client.post("/api/v1/trials", json=body).json()["trial_id"]
            response = client.put(f"/api/v1/trials/{trial_id}/recording",
                                  content=(SAMPLES / sample).read_bytes(),
                                  headers={"Content-Type": "application/x-hdf5"})
            assert response.status_code == 201, response.text
            wait_job(client, client.post(f"/api/v1/trials/{trial_id}/tracks", json={}).json())
            wait_job(client, client.post(f"/api/v1/trials/{trial_id}/fits", json={}).json())
            ids[projectile] = trial_id
        yield client, ids, TrialStore(data_dir)


def test_campaign_groups_and_exponents_are_the_analysis(campaign):
    client, ids, store = campaign
    answer = client.get("/web/api/campaign").json()
    analysis = analyse_store(store)
    assert answer["n_trials"] == 2
    assert {g["projectile"]: g["trial_ids"] for g in answer["groups"]} == {
        name: [trial_id] for name, trial_id in ids.items()}
    for group, expected in zip(answer["groups"], analysis.groups):
        assert (group["k_g_s2"], group["d1_cm"]) == (expected.k, expected.d1)
        assert (group["k_err_g_s2"], group["d1_err_cm"]) == (expected.k_err, expected.d1_err)
        assert group["consistent"] == expected.consistent
    rows = {row["name"]: row for row in answer["scalings"]}
    assert sorted(analysis.scalings) == ["d1_vs_density", "k_vs_density"]  # one medium
    for name, panel in analysis.scalings.items():
        assert (rows[name]["exponent"], rows[name]["exponent_err"]) == (panel.exponent,
                                                                         panel.exponent_err)
    for name in ("d1_vs_mu", "k_vs_mu"):
        assert rows[name]["exponent"] is None
    assert {name: row["paper_exponent"] for name, row in rows.items()} == PAPER_EXPONENTS
