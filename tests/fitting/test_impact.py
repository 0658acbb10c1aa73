"""locate_impact on synthetic tracks: held, free fall, contact, penetration, rest."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fitting import ImpactNotFound, final_depth, impact_trajectory, locate_impact


def synthetic_track(rng, free_fall_cm, *, m=70.0, k=6e4, d1=8.0, rate_hz=2000.0, noise_cm=2e-3,
                    held_s=0.03, until_s=0.3):
    """Held at h, released, free fall, force-law penetration, rest; z = 0 at the surface."""
    v0 = math.sqrt(2 * 980.0 * free_fall_cm)
    t_release = -v0 / 980.0
    t = np.arange(t_release - held_s, until_s, 1.0 / rate_hz) + rng.uniform(0, 1.0 / rate_hz)
    z = np.where(t < t_release, free_fall_cm, free_fall_cm - 0.5 * 980.0 * (t - t_release) ** 2)
    depth, _ = impact_trajectory(np.clip(t, 0.0, None), v0, m=m, k=k, d1=d1)
    z = np.where(t >= 0, -depth, z)
    return t, z + rng.normal(0.0, noise_cm, t.size), v0, final_depth(v0, m=m, k=k, d1=d1)


@pytest.mark.parametrize("free_fall_cm", [0.0, 0.5, 20.0, 85.0])
def test_contact_speed_and_depth_recovered(rng, free_fall_cm):
    t, z, v0, depth = synthetic_track(rng, free_fall_cm)
    impact = locate_impact(t, z)
    assert impact.v0_cm_s == pytest.approx(v0, abs=5 * impact.v0_err_cm_s + 1e-3)
    # released at the surface, a ~1 ms fall before contact is nearly degenerate
    # with the start of the penetration: the profile-likelihood error says so
    assert impact.v0_err_cm_s < (3.0 if free_fall_cm == 0 else 0.5)
    assert abs(impact.t_contact_s) < 5e-4
    assert abs(impact.z_contact_cm) < 0.01
    assert impact.depth_cm == pytest.approx(depth, abs=0.01)
    assert impact.stopped
    assert t[impact.contact_index] >= impact.t_contact_s > t[impact.contact_index - 1]
    assert t[impact.stop_index - 1] < impact.t_stop_s <= t[impact.stop_index]
    assert math.isfinite(impact.t_release_s)
    assert impact.to_dict()["v0_cm_s"] == impact.v0_cm_s


def test_track_that_starts_in_free_fall_and_never_stops(rng):
    t = np.linspace(-0.05, 0.1, 301)
    v0 = 150.0
    depth, _ = impact_trajectory(np.clip(t, 0, None), v0, m=10.0, k=0.0, d1=3.0)
    z = np.where(t < 0, -v0 * t - 490.0 * t**2, -depth) + rng.normal(0, 1e-3, t.size)
    impact = locate_impact(t, z, z_err_cm=1e-3)
    assert impact.v0_cm_s == pytest.approx(v0, abs=5 * impact.v0_err_cm_s)
    assert not impact.stopped and impact.stop_index == t.size
    assert impact.t_stop_s == math.inf and impact.to_dict()["t_stop_s"] is None
    assert math.isnan(impact.t_release_s)


def test_bad_input():
    t = np.linspace(0, 1, 20)
    with pytest.raises(ValueError, match="`t_s` and `z_cm` must be 1-d of equal length"):
        locate_impact(t, t[:-1])
    with pytest.raises(ValueError, match="at least 8 samples"):
        locate_impact(t[:5], t[:5])
    with pytest.raises(ValueError, match="`z_cm` must not contain NaN"):
        locate_impact(t, np.where(t > 0.5, np.nan, t))
    with pytest.raises(ValueError, match="strictly increasing"):
        locate_impact(t[::-1], t)
    with pytest.raises(ImpactNotFound, match="never moves"):
        locate_impact(t, np.zeros_like(t), z_err_cm=1e-3)


@pytest.mark.slow
def test_correlated_position_noise_gives_honest_contact_errors():
    """Velocimetry's errors on real prints are correlated (tau ~ 10-80 samples).

    AR(1) noise with tau ~ 39 samples: the white-noise covariance would make
    v0 and t_contact pulls ~5 (measured: RMS 5.1 before the residuals' reduced
    chi-square and autocorrelation time entered the covariance); now ~1.
    """
    from scipy.signal import lfilter

    pulls_v0, pulls_tc = [], []
    for seed in range(6):
        rng = np.random.default_rng(1000 + seed)
        t, z, v0, _ = synthetic_track(rng, [5.0, 20.0, 50.0][seed % 3], noise_cm=0.0,
                                      rate_hz=5000.0, held_s=0.0)
        phi = 0.95
        z = z + lfilter([1.0], [1.0, -phi], rng.normal(0, 2e-4 * math.sqrt(1 - phi**2), t.size))
        impact = locate_impact(t, z)
        pulls_v0.append((impact.v0_cm_s - v0) / impact.v0_err_cm_s)
        pulls_tc.append(impact.t_contact_s / impact.t_contact_err_s)
    for pulls in (np.array(pulls_v0), np.array(pulls_tc)):
        assert np.sqrt(np.mean(pulls**2)) < 1.8
        assert np.abs(pulls).max() < 3.5


def test_scale_error_adds_to_the_impact_speed_error(rng):
    """A common length-scale error moves v0 by v0 eps: added in quadrature; t_contact unchanged.

    The track starts in free fall (as the camera's do): there the measured
    slope d ln v0 / d ln scale is 0.93-1.0; for a held rod it is ~1.2
    (the fall time ties v0 = g delta with g fixed), documented in locate_impact.
    """
    t, z, v0, _ = synthetic_track(rng, 20.0)
    falling = t > t[0] + 0.03 + 0.1  # 0.1 s after the release
    t, z = t[falling], z[falling]
    plain = locate_impact(t, z, z_err_cm=2e-3)
    scaled = locate_impact(t, z, z_err_cm=2e-3, scale_rel_err=1e-3)
    assert scaled.v0_cm_s == plain.v0_cm_s and scaled.t_contact_s == plain.t_contact_s
    assert scaled.v0_err_cm_s == pytest.approx(math.hypot(plain.v0_err_cm_s, 1e-3 * plain.v0_cm_s),
                                               rel=1e-12)
    rescaled = locate_impact(t, z * 1.001, z_err_cm=2e-3 * 1.001)  # what the error stands for
    assert rescaled.v0_cm_s / plain.v0_cm_s - 1 == pytest.approx(1e-3, rel=0.1)
    with pytest.raises(ValueError, match=r"`scale_rel_err` must be in \[0, 0.5\)"):
        locate_impact(t, z, scale_rel_err=-0.1)
