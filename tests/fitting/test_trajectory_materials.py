"""impact_trajectory against the depth solution; the materials catalogue."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fitting import (
    MEDIA, PROJECTILES, NoRealDepth, Projectile, empirical_depth, final_depth,
    impact_trajectory, predict_depth, predict_drag, speed_at_depth,
)


@pytest.mark.parametrize(
    ("v0", "m", "k", "d1", "f0"),
    [(150.0, 60.0, 5e5, 4.0, 0.0), (0.0, 60.0, 5e5, 4.0, 0.0), (300.0, 1.0, 1e3, math.inf, 0.0),
     (100.0, 1.0, 0.0, 5.0, 1470.0)],
)
def test_trajectory_consistent_with_exact_solution(v0, m, k, d1, f0):
    t = np.linspace(0.0, 0.3, 1501)
    depth, speed = impact_trajectory(t, v0, m=m, k=k, d1=d1, f0=f0)
    assert depth[0] == 0.0 and speed[0] == v0
    assert depth[-1] == final_depth(v0, m=m, k=k, d1=d1, f0=f0)
    assert speed[-1] == 0.0
    moving = speed > 0.05 * speed.max()
    expected = speed_at_depth(depth[moving], v0, m=m, k=k, d1=d1, f0=f0)
    np.testing.assert_allclose(speed[moving], expected, rtol=1e-8)
    assert np.all(np.diff(depth) >= 0)


def test_trajectory_harmonic_closed_form():
    """d1 = inf: s(t) = G/w^2 (1 - cos wt) + v0/w sin wt until the stop."""
    m, k, v0 = 2.0, 2e4, 120.0
    w = math.sqrt(k / m)
    t = np.linspace(0, 0.02, 41)
    depth, speed = impact_trajectory(t, v0, m=m, k=k, d1=math.inf)
    exact = 980.0 / w**2 * (1 - np.cos(w * t)) + v0 / w * np.sin(w * t)
    moving = speed > 0
    np.testing.assert_allclose(depth[moving], exact[moving], rtol=1e-9)


def test_never_stops_keeps_going_and_broadcasts():
    t = np.array([0.0, 0.1, 0.2])
    depth, speed = impact_trajectory(t, 100.0, m=1.0, k=0.0, d1=5.0)
    assert np.all(np.diff(depth) > 0)
    # w = G d1 + (v0^2 - G d1) e^{-2s/d1}: relaxes toward the terminal sqrt(G d1)
    expected = np.sqrt(980.0 * 5.0 + (100.0**2 - 980.0 * 5.0) * np.exp(-2 * depth / 5.0))
    np.testing.assert_allclose(speed, expected, rtol=1e-9)
    depth2, _ = impact_trajectory(t[:, None], np.array([50.0, 100.0]), m=1.0, k=1e4, d1=5.0)
    assert depth2.shape == (3, 2)
    with pytest.raises(ValueError, match="`t_s` must be >= 0"):
        impact_trajectory(-1.0, 1.0, m=1.0, k=1.0, d1=1.0)


def test_catalogue_tables():
    assert set(MEDIA) == {"glass_beads", "rice", "beach_sand", "sugar"}
    assert MEDIA["glass_beads"].mu == pytest.approx(math.tan(math.radians(24)))
    rho = [PROJECTILES[f"steel_ball_{s}cm"].density_g_cm3 for s in ("5p08", "2p54", "1p27", "0p635", "0p3175")]
    assert rho[0] == pytest.approx(7.96) and rho[-1] == pytest.approx(159.0)
    assert np.all(np.diff(rho) > 0)
    cyl = [p.density_g_cm3 for p in PROJECTILES.values() if p.shape == "cylinder"]
    assert min(cyl) == pytest.approx(2.89) and max(cyl) == pytest.approx(4.26)
    c = PROJECTILES["aluminum_cylinder_1p27x5p08cm"]
    assert c.effective_diameter_cm == pytest.approx(3 * math.pi / 8 * 1.27)
    assert c.mass_g == pytest.approx(c.density_g_cm3 * math.pi * 1.27**2 * 5.08 / 4)
    assert PROJECTILES["wood_ball"].mass_g == pytest.approx(0.95 * math.pi * 2.54**3 / 6)
    assert all(key == key.lower() for key in PROJECTILES)


def test_predict_drag_is_eqs_9_and_10():
    p, med = PROJECTILES["tungsten_carbide_ball"], MEDIA["sugar"]
    k, d1 = predict_drag("tungsten_carbide_ball", "sugar")
    ratio = 15.3 / 0.89
    assert d1 / 2.54 == pytest.approx(0.25 / med.mu * ratio, rel=1e-14)
    assert k * 2.54 / (p.mass_g * 980.0) == pytest.approx(12 * med.mu * ratio**-0.5, rel=1e-14)
    # 2 m g / (k d1) = (2/3) (rho_p/rho_g)^(-1/2): the branch-point parameter
    assert 2 * p.mass_g * 980 / (k * d1) == pytest.approx(2 / 3 * ratio**-0.5, rel=1e-13)


def test_empirical_and_predicted_depth():
    d = empirical_depth("steel_ball_2p54cm", "glass_beads", 8.0)
    p = PROJECTILES["steel_ball_2p54cm"]
    assert d == pytest.approx(0.14 / MEDIA["glass_beads"].mu * (p.density_g_cm3 / 1.45) ** 0.5 * 2.54 ** (2 / 3) * 2.0)
    d_h = predict_depth(p, "glass_beads", free_fall_cm=20.0)
    k, d1 = predict_drag(p, "glass_beads")
    assert d_h == final_depth(math.sqrt(2 * 980 * 20.0), m=p.mass_g, k=k, d1=d1)
    # total drop H = h + d(h): consistent with the free-fall answer
    assert predict_depth(p, "glass_beads", total_drop_cm=20.0 + d_h) == pytest.approx(d_h, rel=1e-12)
    rest = predict_depth(p, "glass_beads", free_fall_cm=0.0)
    with pytest.raises(NoRealDepth, match="`total_drop_cm` must be >= "):
        predict_depth(p, "glass_beads", total_drop_cm=0.5 * rest)
    with pytest.raises(ValueError, match="exactly one"):
        predict_depth(p, "glass_beads")
    with pytest.raises(ValueError, match="must be one of"):
        predict_drag("granite", "glass_beads")
    with pytest.raises(ValueError, match="`shape` must be"):
        Projectile("cube", "cube", 1.0, 1.0)
