"""``impactlab predict``: depth, v(depth) and trajectory from parameters or materials."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import fitting
from api import cli as _cli


def _json(capsys, argv):
    assert _cli.main(["predict", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_parameters_give_the_force_law_depth(capsys):
    out = _json(capsys, ["--m", "70.5", "--k", "61056", "--d1", "8.08", "--v0", "99",
                         "--profile", "5"])
    expected = fitting.final_depth(99.0, m=70.5, k=61056.0, d1=8.08)
    assert out["depth_cm"] == pytest.approx(expected, rel=1e-12)
    profile = out["speed_at_depth"]
    assert profile["depth_cm"] == pytest.approx(np.linspace(0, expected, 5))
    assert profile["speed_cm_s"][0] == pytest.approx(99.0)
    assert profile["speed_cm_s"][-1] == pytest.approx(0.0, abs=1e-6)
    # the speed at each depth solves Eq. 2 (substituted back)
    for depth, speed in zip(profile["depth_cm"][1:-1], profile["speed_cm_s"][1:-1]):
        assert speed == pytest.approx(
            float(fitting.speed_at_depth(depth, 99.0, m=70.5, k=61056.0, d1=8.08)))
    assert out["trajectory"] == {"t_s": [], "depth_cm": [], "speed_cm_s": []}
    assert out["stop_time_s"] is None  # not asked for: no solver run


def test_f0_deepens_nothing_when_zero_and_shortens_when_positive(capsys):
    base = _json(capsys, ["--m", "10", "--k", "2000", "--d1", "3", "--v0", "150"])["depth_cm"]
    braked = _json(capsys, ["--m", "10", "--k", "2000", "--d1", "3", "--v0", "150",
                            "--f0", "5000"])["depth_cm"]
    assert braked < base
    assert braked == pytest.approx(
        fitting.final_depth(150.0, m=10.0, k=2000.0, d1=3.0, f0=5000.0), rel=1e-12)


def test_trajectory_ends_at_rest_at_the_final_depth(capsys):
    out = _json(capsys, ["--m", "70.5", "--k", "61056", "--d1", "8.08", "--v0", "99",
                         "--trajectory", "40"])
    rows = out["trajectory"]
    assert (rows["t_s"][0], rows["depth_cm"][0]) == (0.0, 0.0)
    assert rows["speed_cm_s"][0] == pytest.approx(99.0)
    # the last row is the stop time (fitting.time_to_stop), at rest at the final depth
    assert rows["t_s"][-1] == pytest.approx(float(fitting.time_to_stop(
        99.0, m=70.5, k=61056.0, d1=8.08)), rel=1e-12) == pytest.approx(out["stop_time_s"])
    assert rows["speed_cm_s"][-1] == 0.0
    assert rows["depth_cm"][-1] == out["depth_cm"]
    # the sample before the stop is the solver's own answer, still moving, shallower
    assert 0 < rows["speed_cm_s"][-2] and rows["depth_cm"][-2] < out["depth_cm"]
    depths = rows["depth_cm"]
    assert all(b >= a for a, b in zip(depths, depths[1:]))


def test_materials_use_the_scaling_laws(capsys):
    out = _json(capsys, ["--projectile", "steel_ball_2p54cm", "--medium", "glass_beads",
                         "--drop-height", "20"])
    projectile = fitting.PROJECTILES["steel_ball_2p54cm"]
    medium = fitting.MEDIA["glass_beads"]
    k, d1 = fitting.predict_drag(projectile, medium)
    assert out["k_g_s2"] == pytest.approx(k) and out["d1_cm"] == pytest.approx(d1)
    assert out["v0_cm_s"] == pytest.approx(math.sqrt(2 * 980.0 * 20.0))
    assert out["depth_cm"] == pytest.approx(
        fitting.predict_depth(projectile, medium, free_fall_cm=20.0), rel=1e-9)
    assert out["mass_g"] == pytest.approx(projectile.mass_g)
    assert out["projectile"]["slug"] == "steel_ball_2p54cm"


def test_text_output_names_the_depth(capsys):
    assert _cli.main(["predict", "--m", "70.5", "--k", "61056", "--d1", "8.08", "--v0", "99"]) == 0
    text = capsys.readouterr().out
    expected = float(fitting.final_depth(99.0, m=70.5, k=61056.0, d1=8.08))
    assert f"final depth d = {expected:.6g} cm" in text


def test_list_shows_the_catalogue(capsys):
    assert _cli.main(["predict", "--list"]) == 0
    text = capsys.readouterr().out
    for slug in list(fitting.PROJECTILES) + list(fitting.MEDIA):
        assert slug in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--m", "1", "--projectile", "steel_ball_2p54cm"], "not both"),
        (["--m", "1", "--k", "2"], "give --m, --k, --d1 and --v0"),
        (["--projectile", "nope", "--medium", "glass_beads", "--drop-height", "1"], "unknown --projectile 'nope'"),
        (["--projectile", "delrin_ball", "--medium", "mud", "--drop-height", "1"], "unknown --medium 'mud'"),
        (["--projectile", "delrin_ball", "--medium", "sugar"], "go together"),
        (["--projectile", "delrin_ball", "--medium", "sugar", "--drop-height", "-1"], "must be >= 0"),
        (["--m", "1", "--k", "0", "--d1", "inf", "--v0", "10", "--profile", "3"], "never stops"),
    ],
)
def test_bad_input_is_a_clear_error(capsys, argv, message):
    assert _cli.main(["predict", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("impactlab predict: error:")
    assert message in err


def test_report_formatting_known_answers():
    from api.cli._format import format_number, format_table, format_with_error

    assert format_number(None) == "-"
    assert format_number(float("inf")) == "inf"
    assert format_number(float("nan")) == "nan"
    assert format_number(1234.5678) == "1235"
    # the value to the error's second significant digit, never coarser
    assert format_with_error(8.0931, 0.00321) == "8.0931 ± 0.0032"
    assert format_with_error(20764.3, 1.6) == "20764.3 ± 1.6"
    assert format_with_error(1.0, 0.001) == "1.0000 ± 0.001"
    assert format_with_error(8.0931, float("inf")) == "8.093"
    assert format_table([{"a": 1, "bb": "x"}], ["a", "bb"]).splitlines() == [
        "a  bb", "-  --", "1  x"]


def test_cli_and_http_give_the_same_prediction(capsys, client):
    """One implementation: the same inputs give the same JSON on both interfaces."""
    cli = _json(capsys, ["--m", "66.9", "--k", "6.1e4", "--d1", "8.1", "--v0", "198",
                         "--trajectory", "20"])
    http = client.post("/api/v1/predictions/parameters", json={
        "mass_g": 66.9, "k_g_s2": 6.1e4, "d1_cm": 8.1, "v0_cm_s": 198, "n_points": 20}).json()
    assert cli == http
