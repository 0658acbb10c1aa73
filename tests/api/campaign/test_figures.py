"""The figures' numbers (known answers from the scaling laws), the PNGs and the API route."""

from __future__ import annotations

import math
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import acquisition
import fitting
from api.campaign import _figures, cached_figure, figure_bytes, render_figure
from api.campaign import figure_state, selection_summary
from api.campaign import _figures_data as data
from api.campaign import CampaignAnalysis, GroupResult, TrialResult, analyse_store, scaling_fits
from api.campaign import FIGURES, figure_png, write_figures
from api.pipeline import fit_stored_trial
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
            fit={"k_g_s2": k, "d1_cm": d1, "v0_cm_s": v0, "f0_dyn": 0.0,
                 "stderr": {"k_g_s2": 0.01 * k, "d1_cm": 0.01 * d1}},
        ))
    joint = {"k_g_s2": k, "d1_cm": d1, "f0_dyn": 0.0, "v0_cm_s": [t.v0_cm_s for t in trials],
             "stderr": {"k_g_s2": 0.01 * k, "d1_cm": 0.01 * d1}, "consistent": True}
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
        assert trial.fit["k_g_s2"] == fit["k_g_s2"]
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
        assert response.json() == {"detail": "the store has no usable fits to draw"}


# --- a tiny store: which fits the figures (and the joint fits) take, the cache, formats ---


STEEL, BEADS = "steel_ball_2p54cm", "glass_beads"


def _analytic_track(free_fall_cm: float, seed: int, n: int = 400, dt: float = 2.5e-4) -> dict:
    """A steel ball's z(t) on the force law (20 ms of free fall, then Eq. 2), 2 um noise."""
    projectile = fitting.PROJECTILES[STEEL]
    k, d1 = fitting.predict_drag(projectile, fitting.MEDIA[BEADS])
    g, t_contact = 980.0, 0.02
    t = np.arange(n) * dt
    v0 = math.sqrt(2 * g * free_fall_cm)
    v_start = v0 - g * t_contact
    z = -(v_start * t + 0.5 * g * t**2)
    after = t >= t_contact
    depth, _ = fitting.impact_trajectory(t[after] - t_contact, v0, m=projectile.mass_g, k=k,
                                         d1=d1)
    z[after] = -(v_start * t_contact + 0.5 * g * t_contact**2) - depth
    z = z + np.random.default_rng(seed).normal(0.0, 2e-4, n)
    return {"t_s": t, "z_cm": z, "v_cm_s": np.gradient(z, t), "a_cm_s2": np.zeros(n),
            "z_err_cm": np.full(n, 2e-4), "v_err_cm_s": np.full(n, 0.5),
            "a_err_cm_s2": np.full(n, np.nan), "valid": np.ones(n, bool),
            "settings": {"preset": "fast"}, "quality": {}, "cm_per_px": 0.0035}


def _recording(source: str):
    frames = np.zeros((2, 4, 3), dtype=np.uint16)
    return acquisition.Recording(frames, np.array([0.0, 1e-3]), np.arange(2),
                                 {"source": source, "cm_per_px": 0.0035, "frame_rate_hz": 4000.0})


ROLES = ("ok", "synthetic", "failed", "stale", "older_track")


def _build_tiny_store(data_dir) -> dict:
    """Five steel-ball drops, one per role: an ok fit, an ok fit of a synthetic recording,
    a failed fit, a fit made stale by a metadata edit, a fit of a replaced track."""
    store = TrialStore(data_dir)
    ids = {}
    for index, role in enumerate(ROLES):
        height = 5.0 + 3.0 * index
        meta = {"projectile": {"slug": STEEL}, "medium": {"slug": BEADS}, "free_fall_cm": height}
        trial_id = ids[role] = store.create_trial(meta)
        store.put_recording(trial_id, _recording("synthetic" if role == "synthetic" else "file"))
        store.add_track(trial_id, _analytic_track(height, index), {"meta_version": 1})
        version = fit_stored_trial(store, trial_id)
        if role == "failed":  # the only fit of its track says failed
            fit = store.read_fit(trial_id, version)
            store.add_fit(trial_id, {**fit, "status": "failed",
                                     "reasons": [{"code": "not_converged"}]}, {"step": "test"})
            (store.trial_dir(trial_id) / f"fit-{version}.json").unlink()
            store.recover()
        if role == "stale":
            store.update_trial_meta(trial_id, {**meta, "notes": "corrected"})
        if role == "older_track":
            store.add_track(trial_id, _analytic_track(height, 99), {"meta_version": 1})
    return ids


@pytest.fixture(scope="module")
def tiny_source(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("tiny") / "data"
    return data_dir, _build_tiny_store(data_dir)


@pytest.fixture
def tiny(tiny_source, tmp_path):
    """A private copy of the tiny store: (TrialStore, role -> trial id)."""
    source, ids = tiny_source
    shutil.copytree(source, tmp_path / "data")
    return TrialStore(tmp_path / "data"), ids


def test_usable_fits_are_of_the_latest_track_current_metadata_and_not_failed(tiny):
    store, ids = tiny
    assert store.usable_fit(ids["ok"]) == (1, None)
    assert store.usable_fit(ids["synthetic"]) == (1, None)
    assert store.usable_fit(ids["failed"]) == (None, "failed")
    assert store.usable_fit(ids["stale"]) == (None, "stale")
    assert store.usable_fit(ids["older_track"]) == (None, "older track")


def test_analysis_and_its_joint_fit_take_only_the_usable_fits(tiny):
    store, ids = tiny
    analysis = analyse_store(store)
    assert sorted(t.trial_id for t in analysis.trials) == sorted([ids["ok"], ids["synthetic"]])
    assert dict(analysis.left_out) == {ids["failed"]: "failed", ids["stale"]: "stale",
                                       ids["older_track"]: "older track"}
    (group,) = analysis.groups
    assert group.joint["trial_ids"] == [t.trial_id for t in group.trials]
    assert [t.synthetic for t in group.trials] == [False, True]
    assert analysis.n_synthetic == 1
    assert data.selection_note(analysis) == (
        "2 trials (each its newest usable fit); left out: 1 failed, 1 older track, 1 stale; "
        "synthetic source: 1 of 2 (not measurements)")


def test_filtered_fits_are_not_drawn_and_the_figure_says_so(tiny):
    store, ids = tiny
    analysis = analyse_store(store)
    numbers = data.figure2_data(analysis)
    assert sorted(numbers["trial_id"]) == sorted([ids["ok"], ids["synthetic"]])
    assert list(numbers["synthetic"]) == [t == ids["synthetic"] for t in numbers["trial_id"]]
    (panel,) = data.figure1_data(analysis)["panels"]
    assert sorted(c["trial_id"] for c in panel["trials"]) == sorted([ids["ok"], ids["synthetic"]])
    figure = render_figure(analysis, "fig2")
    texts = [t.get_text() for t in figure.findobj(lambda a: hasattr(a, "get_text"))]
    assert data.selection_note(analysis) in texts
    assert "synthetic source" in texts  # the legend entry of the "s" marker


@pytest.fixture
def renders(monkeypatch) -> list:
    """(figure, format) of every figure actually drawn (not served from the cache)."""
    drawn = []
    original = _figures._render
    monkeypatch.setattr(_figures, "_render",
                        lambda *args: drawn.append(args[1:]) or original(*args))
    return drawn


def test_the_cache_returns_the_same_bytes_without_drawing_again(tiny, renders):
    store, ids = tiny
    first = cached_figure(store, "fig2", fmt="svg")
    assert cached_figure(store, "fig2", fmt="svg") == first
    assert renders == [("fig2", "svg")]
    cached_figure(store, "fig2", fmt="png")  # another format is another entry
    assert renders == [("fig2", "svg"), ("fig2", "png")]
    # a metadata edit changes what is drawn: drawn again, the ok trial now left out as stale
    trial = store.read_trial(ids["ok"])
    store.update_trial_meta(ids["ok"], {**trial["meta"], "notes": "edited"})
    edited = cached_figure(store, "fig2", fmt="svg")
    assert len(renders) == 3 and edited != first
    assert selection_summary(figure_state(store, [ids["ok"], ids["synthetic"]])) == {
        "n_trials": 1, "left_out": {"stale": 1}, "n_synthetic": 1}
    # a new fit of the edited trial makes it usable again: drawn again
    fit_stored_trial(store, ids["ok"])
    cached_figure(store, "fig2", fmt="svg")
    assert len(renders) == 4
    # a deleted trial: drawn again; only one cached SVG of fig2 is kept
    store.delete_trial(ids["synthetic"])
    cached_figure(store, "fig2", fmt="svg")
    assert len(renders) == 5
    assert len(list((store.data_dir / "campaign").glob("figure-fig2-*.svg"))) == 1


def test_svg_and_pdf_are_valid_vector_files(tiny):
    store, _ = tiny
    analysis = analyse_store(store)
    for i, name in enumerate(sorted(FIGURES)):  # every figure in one of the two vector formats
        if i % 2 == 0:
            root = ET.fromstring(figure_bytes(analysis, name, "svg"))
            assert root.tag == "{http://www.w3.org/2000/svg}svg"
        else:
            pdf = figure_bytes(analysis, name, "pdf")
            assert pdf.startswith(b"%PDF-") and pdf.rstrip().endswith(b"%%EOF")
    with pytest.raises(ValueError, match="`fmt` must be one of"):
        figure_bytes(analysis, "fig1", "jpg")


def test_no_two_labels_overlap(exact_analysis):
    for name in ("fig3", "fig4"):
        figure = render_figure(exact_analysis, name)
        renderer = figure.canvas.get_renderer()
        for axes in figure.axes:
            boxes = [t.get_window_extent(renderer) for t in axes.texts]
            assert boxes, name
            legend = axes.get_legend().get_window_extent(renderer)
            for i, box in enumerate(boxes):
                assert not box.overlaps(legend)
                assert not any(box.overlaps(other) for other in boxes[i + 1:])


def test_every_medium_has_one_colour(exact_analysis):
    from matplotlib.colors import to_rgb

    from api.campaign import medium_color

    assert medium_color("rice") == "tab:green" and medium_color("lab_sand") == medium_color(
        "lab_sand")
    figure = render_figure(exact_analysis, "fig2")
    (axes,) = figure.axes
    legend = {t.get_text(): h for t, h in zip(axes.get_legend().get_texts(),
                                             axes.get_legend().legend_handles)}
    for medium in ("glass_beads", "rice", "beach_sand", "sugar"):
        assert to_rgb(legend[medium].get_color()) == to_rgb(medium_color(medium))


def test_api_serves_svg_and_pdf_from_the_cache(tiny, renders):
    from fastapi.testclient import TestClient

    from api import create_app
    from api.core import Settings

    store, _ = tiny
    with TestClient(create_app(Settings(data_dir=store.data_dir))) as client:
        svg = client.get("/api/v1/figures/fig1", params={"format": "svg"})
        assert svg.status_code == 200 and svg.headers["content-type"] == "image/svg+xml"
        ET.fromstring(svg.content)
        again = client.get("/api/v1/figures/fig1", params={"format": "svg"})
        assert again.content == svg.content and renders == [("fig1", "svg")]
        pdf = client.get("/api/v1/figures/fig1", params={"format": "pdf"})
        assert pdf.headers["content-type"] == "application/pdf" and pdf.content[:5] == b"%PDF-"
        assert client.get("/api/v1/figures/fig1", params={"format": "gif"}).status_code == 422
        none = client.get("/api/v1/figures/fig1", params={"medium": "sugar"})
        assert none.status_code == 404


def test_figures_command_writes_pdf(tiny, capsys, tmp_path):
    import json

    from api import cli as _cli

    store, _ = tiny
    out = tmp_path / "pdf"
    assert _cli.main(["figures", "--data-dir", str(store.data_dir), "--out", str(out),
                      "--format", "pdf", "--only", "fig2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result == {"figures": {"fig2": str(out / "fig2_depth_vs_density.pdf")},
                      "format": "pdf", "n_trials": 2,
                      "left_out": {"failed": 1, "older track": 1, "stale": 1}, "n_synthetic": 1}
    assert (out / "fig2_depth_vs_density.pdf").read_bytes()[:5] == b"%PDF-"


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_nothing_is_cut_off_at_the_figure_edge(exact_analysis, name):
    figure = render_figure(exact_analysis, name)
    figure.canvas.draw()
    drawn = figure.get_tightbbox(figure.canvas.get_renderer())  # every drawn artist [in]
    page = figure.bbox_inches
    assert (drawn.x0 >= page.x0 - 0.01 and drawn.y0 >= page.y0 - 0.01
            and drawn.x1 <= page.x1 + 0.01 and drawn.y1 <= page.y1 + 0.01), (drawn, page)
