"""A lab catalogue (TOML or JSON) beside the paper's: predict, acquire, trials edit, fit."""

from __future__ import annotations

import json
import math

import pytest

import fitting
from api import cli as _cli
from api.core import load_catalogue, parse_catalogue
from api.store import TrialStore

LAB_TOML = """
[projectiles.glass_marble_1cm]
name = "Glass marble 1 cm"
shape = "sphere"
diameter_cm = 1.0
mass_g = 1.31

[media.lab_sand]
name = "Lab sand"
density_g_cm3 = 1.62
repose_angle_deg = 33.0
grain_size_mm = [0.2, 0.4]
"""


@pytest.fixture
def lab(tmp_path, monkeypatch):
    path = tmp_path / "lab.toml"
    path.write_text(LAB_TOML, encoding="utf-8")
    monkeypatch.setenv("IMPACTLAB_CATALOGUE", str(path))
    return path


def test_records_are_the_typed_metadata(lab):
    catalogue = load_catalogue(lab)
    marble = catalogue.projectile("glass_marble_1cm")
    assert (marble.slug, marble.mass_g, marble.shape) == ("glass_marble_1cm", 1.31, "sphere")
    assert marble.density_g_cm3 == pytest.approx(1.31 / (math.pi / 6))
    sand = catalogue.medium("lab_sand")
    assert sand.mu == pytest.approx(math.tan(math.radians(33.0)))
    assert catalogue.projectile("steel_ball_2p54cm").mass_g == fitting.PROJECTILES[
        "steel_ball_2p54cm"].mass_g
    json_path = lab.with_suffix(".json")
    json_path.write_text(json.dumps({"media": {"lab_sand": {"density_g_cm3": 1.62, "mu": 0.65}}}))
    assert load_catalogue(json_path).medium("lab_sand").mu == 0.65


@pytest.mark.parametrize(("data", "message"), [
    ({"projectiles": {"steel_ball_2p54cm": {"shape": "sphere", "diameter_cm": 1, "mass_g": 1}}},
     "projectiles.steel_ball_2p54cm shadows the paper's projectile"),
    ({"projectiles": {"x": {"shape": "sphere", "diameter_cm": 1}}},
     "projectiles.x: a projectile needs `density_g_cm3` or `mass_g`"),
    ({"projectiles": {"x": {"diameter_cm": 1}}}, "projectiles.x needs `shape` and `diameter_cm`"),
    ({"media": {"y": {"density_g_cm3": 1.5, "colour": "red"}}}, "media.y: unknown key(s) colour"),
    ({"media": {"y": {"density_g_cm3": 1.5}}}, "media.y needs `density_g_cm3` and `mu` or"),
    ({"rocks": {}}, "unknown section(s) rocks"),
])
def test_bad_entries_are_named(data, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse_catalogue(data)


def test_predict_lists_and_uses_lab_materials(lab, capsys):
    assert _cli.main(["predict", "--list", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    marble = next(p for p in listing["projectiles"] if p["slug"] == "glass_marble_1cm")
    assert (marble["source"], marble["mass_g"]) == (str(lab), 1.31)
    assert next(p for p in listing["projectiles"] if p["slug"] == "wood_ball")["source"] == "paper"
    assert _cli.main(["predict", "--projectile", "glass_marble_1cm", "--medium", "lab_sand",
                      "--drop-height", "10", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    expected = fitting.predict_drag(load_catalogue(lab).projectile("glass_marble_1cm").to_fitting(),
                                    load_catalogue(lab).medium("lab_sand").to_fitting())
    assert result["mass_g"] == 1.31 and result["projectile"]["slug"] == "glass_marble_1cm"
    assert result["k_g_s2"] == pytest.approx(expected[0])
    assert _cli.main(["predict", "--projectile", "granite", "--medium", "lab_sand",
                      "--drop-height", "10"]) == 2
    assert "unknown --projectile 'granite'" in capsys.readouterr().err


def test_synthetic_drop_of_a_lab_marble_is_stored_and_fitted(lab, tmp_path, capsys):
    store_dir = tmp_path / "store"
    assert _cli.main(["acquire", "--camera", "synthetic", "--projectile", "glass_marble_1cm",
                      "--medium", "lab_sand", "--drop-height", "5", "--rows", "64", "--cols",
                      "16", "--store", str(store_dir), "--json", "--no-progress"]) == 0
    trial_id = json.loads(capsys.readouterr().out)["trial_id"]
    meta = TrialStore(store_dir).read_trial(trial_id)["meta"]
    assert (meta["projectile"]["slug"], meta["projectile"]["mass_g"]) == ("glass_marble_1cm", 1.31)
    assert meta["medium"]["slug"] == "lab_sand"
    assert _cli.main(["trials", "edit", trial_id, "--medium", "glass_beads", "--data-dir",
                      str(store_dir), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["meta"]["medium"]["slug"] == "glass_beads"
    assert _cli.main(["trials", "edit", trial_id, "--medium", "lab_sand", "--data-dir",
                      str(store_dir), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["meta"]["medium"]["slug"] == "lab_sand"


def test_a_broken_catalogue_is_a_usage_error(tmp_path, monkeypatch, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[projectiles.x\n")
    monkeypatch.setenv("IMPACTLAB_CATALOGUE", str(bad))
    assert _cli.main(["predict", "--list"]) == 2
    err = capsys.readouterr().err
    assert f"catalogue file {str(bad)!r} is not valid TOML" in err
