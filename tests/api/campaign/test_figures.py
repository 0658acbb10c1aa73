"""The figures' numbers (known answers from the scaling laws), the PNGs and the API route."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fitting
from api.campaign import _figures_data as data
from api.campaign import CampaignAnalysis, GroupResult, TrialResult, analyse_store, scaling_fits
from api.campaign import FIGURES, figure_png, write_figures
from api.store import TrialStore

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _exact_group(projectile_slug: str, medium_slug: str, heights=(10.0, 30.0)) -> GroupResult:
    """A group whose 'fits' are exactly the scaling-law k and d1 (noise-free)."""
    projectile = fitting.PROJECTILES[projectile_slug]
    medium = fitting.MEDIA[medium_slug]
    k, d1 = fitting.predict_drag(projectile, medium)
    trials = []
    for height in heights:
        v0 = math.sqrt(2 * 980.0 * height)
        depth = float(fitting.final_depth(v0, m=projectile.mass_g, k=k, d1=d1))
        grid = np.linspace(0.0, depth, 30)
        trials.append(TrialResult(
            trial_id=f"{projectile_slug}-{medium_slug}-{height:g}", projectile=projectile_slug,
            medium=medium_slug, shape=projectile.shape, diameter_cm=projectile.diameter_cm,
            effective_diameter_cm=projectile.effective_diameter_cm,
            density_g_cm3=projectile.density_g_cm3, mass_g=projectile.mass_g,
            medium_density_g_cm3=medium.density_g_cm3, mu=medium.mu, free_fall_cm=height,
            depth_cm=depth, v0_cm_s=v0, segment_depth_cm=grid,
            segment_speed_cm_s=fitting.speed_at_depth(grid, v0, m=projectile.mass_g, k=k, d1=d1),
            segment_speed_err_cm_s=None,
            fit={"k": k, "d1": d1, "v0": v0, "f0": 0.0, "stderr": {"k": 0.01 * k, "d1": 0.01 * d1}},
        ))
    joint = {"k": k, "d1": d1, "f0": 0.0, "v0": [t.v0_cm_s for t in trials],
             "stderr": {"k": 0.01 * k, "d1": 0.01 * d1}, "consistent": True}
    return GroupResult(projectile_slug, medium_slug, tuple(trials), joint, k, d1, k, d1)


@pytest.fixture
def exact_analysis() -> CampaignAnalysis:
    groups = [_exact_group(p, "glass_beads") for p in
              ("wood_ball", "delrin_ball", "steel_ball_2p54cm", "tungsten_carbide_ball")]
    groups += [_exact_group("steel_ball_2p54cm", m) for m in ("rice", "beach_sand", "sugar")]
    groups.append(_exact_group("aluminum_cylinder_1p27x5p08cm", "glass_beads"))
    trials = tuple(t for g in groups for t in g.trials)
    return CampaignAnalysis(trials=trials, groups=tuple(groups), scalings=scaling_fits(groups))


def test_scaling_fits_recover_the_paper_exponents_exactly(exact_analysis):
    fits = exact_analysis.scalings
    assert fits["d1_vs_density"].exponent == pytest.approx(1.0, abs=1e-9)
    assert fits["k_vs_density"].exponent == pytest.approx(-0.5, abs=1e-9)
    assert fits["d1_vs_mu"].exponent == pytest.approx(-1.0, abs=1e-9)
    assert fits["k_vs_mu"].exponent == pytest.approx(1.0, abs=1e-9)
    # prefactors of Eqs. 9-10 (x = rho_p/rho_g for the density series)
    assert fits["d1_vs_density"].prefactor == pytest.approx(0.25 / fitting.MEDIA["glass_beads"].mu)
    assert fits["k_vs_density"].prefactor == pytest.approx(12 * fitting.MEDIA["glass_beads"].mu)
    assert fits["d1_vs_mu"].prefactor == pytest.approx(0.25)
    assert fits["k_vs_mu"].prefactor == pytest.approx(12.0)
    # the density series is every glass-bead group, cylinder included (Dp' = 3 pi/8 Dp);
    # the friction series every group
    assert fits["d1_vs_density"].x.size == 5
    assert fits["d1_vs_mu"].x.size == len(exact_analysis.groups)
    np.testing.assert_allclose(fits["d1_vs_mu"].y, 0.25 / fits["d1_vs_mu"].x, rtol=1e-9)
    np.testing.assert_allclose(fits["k_vs_mu"].y, 12.0 * fits["k_vs_mu"].x, rtol=1e-9)


def test_figure2_points_are_the_trials(exact_analysis):
    numbers = data.figure2_data(exact_analysis)
    assert numbers["x"].size == len(exact_analysis.trials)
    for x, y, trial_id in zip(numbers["x"], numbers["y"], numbers["trial_id"]):
        trial = next(t for t in exact_analysis.trials if t.trial_id == trial_id)
        assert x == pytest.approx(trial.density_g_cm3 / trial.medium_density_g_cm3)
        assert y == pytest.approx(trial.depth_cm / trial.diameter_cm)
    assert numbers["consistent"].all()


def test_figure1_curves_start_at_v0_and_follow_the_fit(exact_analysis):
    group = exact_analysis.group("steel_ball_2p54cm", "glass_beads")
    (panel,) = data.figure1_data(exact_analysis, [group])["panels"]
    assert [c["v0_cm_s"] for c in panel["trials"]] == sorted(t.v0_cm_s for t in group.trials)
    for curve in panel["trials"]:
        assert curve["joint_speed_cm_s"][0] == pytest.approx(curve["v0_cm_s"])
        np.testing.assert_allclose(curve["joint_speed_cm_s"], curve["per_trial_speed_cm_s"])
        assert curve["joint_speed_cm_s"][-1] == pytest.approx(0.0, abs=1e-6)
        assert curve["curve_depth_cm"][-1] == pytest.approx(curve["depth_cm"][-1])


def test_figure1_shows_spheres_in_glass_beads_spread_in_density(exact_analysis):
    groups = data.figure1_groups(exact_analysis)
    assert [g.projectile for g in groups] == [
        "wood_ball", "delrin_ball", "steel_ball_2p54cm", "tungsten_carbide_ball"]
    assert [g.projectile for g in data.figure1_groups(exact_analysis, max_panels=2)] == [
        "wood_ball", "tungsten_carbide_ball"]


def test_figure5_mean_point_is_the_force_law_depth(exact_analysis):
    numbers = data.figure5_data(exact_analysis, n_points=7)
    means = numbers["means"]
    trials = exact_analysis.trials
    assert means["H"] == pytest.approx(math.exp(np.mean([math.log(t.total_drop_cm) for t in trials])))
    sphere = fitting.Projectile("s", "sphere", means["rho_p"], means["Dp"])
    medium = fitting.Medium("m", means["rho_g"], math.degrees(math.atan(means["mu"])), (0.3, 0.3))
    expected = fitting.predict_depth(sphere, medium, total_drop_cm=means["H"])
    assert numbers["mean_point"][1] == pytest.approx(expected, rel=1e-9)
    # x is the abscissa of Eq. 12, so the empirical law is y = 0.14 x
    trial = trials[0]
    assert numbers["x"][0] == pytest.approx(
        (trial.density_g_cm3 / trial.medium_density_g_cm3) ** 0.5
        * trial.effective_diameter_cm ** (2 / 3) * trial.total_drop_cm ** (1 / 3) / trial.mu)
    assert set(numbers["curves"]) == {"H", "Dp", "rho_p", "rho_g", "mu"}
    depth_vs_h = numbers["curves"]["H"]["depth_cm"]
    assert np.all(np.diff(depth_vs_h) > 0)  # deeper from higher
    assert np.all(np.diff(numbers["curves"]["mu"]["depth_cm"]) < 0)  # shallower in rougher grains


def test_figure3_and_4_panels_carry_the_fits(exact_analysis):
    fig3 = data.figure3_data(exact_analysis)
    assert fig3["rho_g"] == pytest.approx(1.45)
    assert fig3["d1"]["exponent"] == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(fig3["k"]["line_y"],
                               fig3["k"]["prefactor"] * fig3["k"]["line_x"] ** -0.5, rtol=1e-9)
    # on the laws exactly, the paper's line through the points is the fitted line
    for panel in (fig3["d1"], fig3["k"]):
        np.testing.assert_allclose(panel["paper_line_y"], panel["line_y"], rtol=1e-9)
    fig4 = data.figure4_data(exact_analysis)
    assert fig4["k"]["paper_exponent"] == 1.0
    assert sorted(set(fig4["d1"]["x"])) == pytest.approx(sorted(m.mu for m in fitting.MEDIA.values()))


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_every_figure_renders_a_png(exact_analysis, name):
    png = figure_png(exact_analysis, name)
    assert png[:8] == PNG_MAGIC
    assert len(png) > 10_000


def test_unknown_figure_is_refused(exact_analysis):
    with pytest.raises(KeyError, match="unknown figure 'fig9'"):
        figure_png(exact_analysis, "fig9")


def test_write_figures_names_and_subset(exact_analysis, tmp_path):
    paths = write_figures(exact_analysis, tmp_path / "figs", names=["fig2", "fig5"])
    assert sorted(paths) == ["fig2", "fig5"]
    assert paths["fig2"].name == "fig2_depth_vs_density.png"
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == [
        "fig2_depth_vs_density.png", "fig5_depth_scaling.png"]


def test_analysis_of_a_store_matches_its_fits(quick_campaign):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    analysis = analyse_store(store)
    assert len(analysis.trials) == store.count_trials()
    for trial in analysis.trials:
        fit = store.read_fit(trial.trial_id)
        assert trial.fit["k"] == fit["k"]
        assert trial.depth_cm == pytest.approx(fit["impact"]["depth_cm"])
        assert trial.v0_cm_s == pytest.approx(fit["impact"]["v0_cm_s"])
    numbers = data.figure2_data(analysis)
    by_id = {t.trial_id: t for t in analysis.trials}
    for y, trial_id in zip(numbers["y"], numbers["trial_id"]):
        assert y == pytest.approx(by_id[trial_id].depth_cm / by_id[trial_id].diameter_cm)


def test_figures_command_writes_the_pngs(quick_campaign, capsys, tmp_path):
    import json

    from api import cli as _cli

    data_dir, _ = quick_campaign
    out = tmp_path / "out"
    assert _cli.main(["figures", "--data-dir", str(data_dir), "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert sorted(result["figures"]) == sorted(FIGURES)
    for path in result["figures"].values():
        assert open(path, "rb").read(8) == PNG_MAGIC


def test_figures_command_needs_a_store(tmp_path, capsys):
    from api import cli as _cli

    assert _cli.main(["figures", "--data-dir", str(tmp_path / "nothing")]) == 2
    assert "no trial store at" in capsys.readouterr().err


def test_api_serves_the_figures(quick_campaign, tmp_path):
    from fastapi.testclient import TestClient

    from api import create_app
    from api.core import Settings

    data_dir, _ = quick_campaign
    with TestClient(create_app(Settings(data_dir=data_dir))) as client:
        listing = client.get("/api/v1/figures")
        assert listing.status_code == 200
        assert [f["name"] for f in listing.json()["data"]] == sorted(FIGURES)
        response = client.get("/api/v1/figures/fig3")
        assert response.status_code == 200
        assert response.headers["content-type"] == "image/png"
        assert response.content[:8] == PNG_MAGIC
        assert client.get("/api/v1/figures/fig9").status_code == 422
    empty = tmp_path / "empty"
    with TestClient(create_app(Settings(data_dir=empty))) as client:
        response = client.get("/api/v1/figures/fig1")
        assert response.status_code == 404
        assert response.json() == {"detail": "the store has no fitted trials to draw"}
