"""The demo's scenes: drawn truths, the shape-effect region, where shallow physics is on."""

from __future__ import annotations

import math

import pytest

import fitting
from api.campaign import (SHALLOW_MODES, GroupResult, TrialResult, campaign_specs, drawn_truth,
                          scene_is_shallow, shape_effect_reason)


def test_truths_are_drawn_per_pair_by_scattered_drag():
    specs = campaign_specs(seed=3)
    for spec in specs:
        truth = fitting.scattered_drag(spec.projectile, spec.medium, seed=3)
        assert (spec.k, spec.d1) == (truth.k, truth.d1)
        assert spec.recording_options() == {"k": truth.k, "d1": truth.d1, "shallow": spec.shallow}
    # non-circular: the drawn k, d1 are off the laws (by about K_SCATTER, D1_SCATTER)
    pairs = {(s.projectile, s.medium): s for s in specs}
    log_k = [math.log(s.k / fitting.predict_drag(p, m)[0]) for (p, m), s in pairs.items()]
    assert all(abs(v) > 1e-6 for v in log_k)
    assert max(abs(v) for v in log_k) < 5 * fitting.K_SCATTER
    # another seed draws other truths; the law itself with scatter=False
    other = {(s.projectile, s.medium): s.k for s in campaign_specs(seed=4)}
    assert all(other[key] != s.k for key, s in pairs.items())
    for spec in campaign_specs(scatter=False):
        assert spec.k == pytest.approx(float(fitting.predict_drag(spec.projectile, spec.medium)[0]))
        assert spec.truth_seed is None


def test_full_demo_has_shallow_physics_exactly_in_the_papers_region():
    specs = campaign_specs()
    assert len({s.key for s in specs}) == len(specs)
    for spec in specs:
        projectile = fitting.PROJECTILES[spec.projectile]
        light = projectile.density_g_cm3 < 2.0 * fitting.MEDIA[spec.medium].density_g_cm3
        v0 = math.sqrt(2 * fitting.G_CM_S2 * spec.free_fall_cm)
        shallow_stop = fitting.final_depth(v0, m=projectile.mass_g, k=spec.k, d1=spec.d1) \
            < projectile.diameter_cm / 2
        assert spec.shallow == (light or shallow_stop), spec
        assert (spec.region is not None) == spec.shallow
    light = {s.projectile for s in specs if s.shallow}
    assert light == {"hollow_pp_ball", "wood_ball", "delrin_ball", "ptfe_ball"}
    for projectile in light:
        assert sorted(s.free_fall_cm for s in specs if s.projectile == projectile) == [1, 3, 50]
    assert {s.projectile for s in specs if not s.shallow} >= {
        "steel_ball_2p54cm", "tungsten_carbide_ball", "aluminum_cylinder_1p27x5p08cm"}


def test_quick_and_switches():
    assert not any(s.shallow for s in campaign_specs(quick=True))
    assert all(s.shallow for s in campaign_specs(shallow="all"))
    assert not any(s.shallow for s in campaign_specs(shallow="none"))
    assert all(s.shallow == (s.region is not None)
               for s in campaign_specs(quick=True, shallow="region"))
    assert SHALLOW_MODES == ("region", "all", "none")
    with pytest.raises(ValueError, match=r"`shallow` must be one of \['region', 'all', 'none'\], got 'some'"):
        scene_is_shallow("some", None)
    with pytest.raises(ValueError, match="`seed` must be an integer >= 0, got -1"):
        campaign_specs(seed=-1)


def test_region_known_answers():
    truth = drawn_truth("steel_ball_2p54cm", "glass_beads", seed=0)
    steel = fitting.PROJECTILES["steel_ball_2p54cm"]
    assert shape_effect_reason("steel_ball_2p54cm", "glass_beads", free_fall_cm=3.0,
                               k=truth.k, d1=truth.d1) is None
    # a 16x stiffer medium stops it from a 1 mm drop shallower than Dp/2 (Eq. 3)
    k = 16 * truth.k
    v0 = math.sqrt(2 * fitting.G_CM_S2 * 0.1)
    assert fitting.final_depth(v0, m=steel.mass_g, k=k, d1=truth.d1) < steel.diameter_cm / 2
    assert shape_effect_reason("steel_ball_2p54cm", "glass_beads", free_fall_cm=0.1,
                               k=k, d1=truth.d1) == "d < Dp/2"
    # wood (0.95 g/cm^3) is light in glass beads (1.45) and in rice (0.77 -> ratio 1.23)
    for medium in ("glass_beads", "rice"):
        k, d1 = fitting.predict_drag("wood_ball", medium)
        assert shape_effect_reason("wood_ball", medium, free_fall_cm=50.0, k=k, d1=d1) \
            == "rho_p < 2 rho_g"


def _trial(truth, region=None) -> TrialResult:
    return TrialResult(
        trial_id="t", projectile="steel_ball_2p54cm", medium="glass_beads", shape="sphere",
        diameter_cm=2.54, effective_diameter_cm=2.54, density_g_cm3=8.2, mass_g=70.5,
        medium_density_g_cm3=1.45, mu=0.45, free_fall_cm=3.0, depth_cm=3.0, v0_cm_s=77.0,
        segment_depth_cm=None, segment_speed_cm_s=None, segment_speed_err_cm_s=None, fit={},
        truth=truth, region=region)


def test_expected_verdict_is_constant_iff_no_scene_was_shallow():
    def group(*trials):
        return GroupResult("steel_ball_2p54cm", "glass_beads", trials, {"consistent": True},
                           None, None, None, None)

    assert group(_trial({"k": 1.0}), _trial({"k": 1.0, "shallow": False})).expected_consistent
    mixed = group(_trial({"k": 1.0}), _trial({"k": 1.0, "shallow": True}, "d < Dp/2"))
    assert mixed.expected_consistent is False and mixed.region == "d < Dp/2"
    assert group(_trial(None), _trial({"k": 1.0})).expected_consistent is None
