"""The white part of a track's stated noise at every speed (what the fits' stated noise holds).

velocimetry calibrates the white part of its error model with one factor
per track, set by its many slow frames; with the demo's irregular print
(edge jitter 0.12 px) a frame moving several px per frame sees a part of
the print its neighbours do not, and its frame-to-frame error grew with the
speed: against the truth, over the demo's constant-coefficient drops of
seeds 0-4 (135), the third differences' variance over the stated was
0.6-0.8 below 1 px per frame, 1.3-1.4 at 2-3, 1.7-2.1 at 3-4 and 3-4 at
4-5 px per frame (0.9-1.1 at every speed with a perfectly periodic print).
Those are the frames right before and after the contact, from which the
fits take v0 and d1. ``api.pipeline._segment.track_noise_model`` now scales
the fast samples' white part to their own third differences
(``api.pipeline._white_speed.white_by_speed``; the figures are in
``api.campaign._analysis.STATED_NOISE``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from api.pipeline import track_as_dict
from api.pipeline._segment import track_noise_model
from api.pipeline._white_speed import white_by_speed
from tests.velocimetry.demo_drops import track_demo_drop

FRAME_S = 5e-5


def _fall(n, rng, sigma_slow, sigma_fast, fast_from_px=3.0):
    """(t, z, speed): a track speeding up from 0 to 5 px/frame, white errors sigma_slow / sigma_fast
    below / above ``fast_from_px`` px per frame."""
    t = np.arange(n) * FRAME_S
    speed = np.linspace(0.0, 5.0, n)
    sigma = np.where(speed > fast_from_px, sigma_fast, sigma_slow)
    return t, np.cumsum(speed) + sigma * rng.standard_normal(n), speed


def test_an_honest_white_part_is_kept(rng):
    t, z, _ = _fall(4000, rng, 1e-3, 1e-3)
    factor = white_by_speed(z, np.full(z.size, 1e-3), t)
    assert factor.shape == z.shape and np.all(factor >= 1.0)
    assert np.max(factor) < 1.2  # chance only (>= 32 windows per class, ~400 here)


def test_fast_samples_get_their_own_white_error(rng):
    # stated 1 mpx everywhere, actual 2 mpx above 3 px/frame: those samples get ~2x, the slow ones 1
    t, z, speed = _fall(6000, rng, 1e-3, 2e-3)
    factor = white_by_speed(z, np.full(z.size, 1e-3), t)
    assert np.median(factor[speed > 3.6]) == pytest.approx(2.0, rel=0.12)
    assert np.all(factor[speed < 0.9] == 1.0)  # below 1 px/frame: the track's calibration


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), excess=st.floats(1.0, 4.0), offset_px=st.floats(-1e4, 1e4),
       start_s=st.floats(0.0, 10.0), down=st.booleans())
def test_the_factor_is_at_least_one_and_blind_to_origin_and_direction(seed, excess, offset_px, start_s, down):
    """Properties: >= 1 and finite everywhere; 1 below 1 px per frame; the same for a rod moving
    the other way, for another position origin and another clock start."""
    rng = np.random.default_rng(seed)
    t, z, speed = _fall(3000, rng, 1e-3, excess * 1e-3)
    white = np.full(z.size, 1e-3)
    factor = white_by_speed(z, white, t)
    assert np.all(np.isfinite(factor)) and np.all(factor >= 1.0)
    assert np.all(factor[speed < 0.9] == 1.0)
    moved = (-z if down else z) + offset_px
    np.testing.assert_allclose(white_by_speed(moved, white, t + start_s), factor, rtol=1e-6)


def test_gaps_and_short_or_bad_input_leave_the_white_part(rng):
    t, z, speed = _fall(4000, rng, 1e-3, 2e-3)
    white = np.full(z.size, 1e-3)
    assert np.all(white_by_speed(z[:30], white[:30], t[:30]) == 1.0)
    assert np.all(white_by_speed(z, np.zeros(z.size), t) == 1.0)
    assert np.all(white_by_speed(np.where(speed > 4, np.nan, z), white, t) == 1.0)
    # an invalid or dropped frame (a gap in time): no third difference straddles it
    keep = np.ones(z.size, bool)
    keep[3000:3003] = False
    factor = white_by_speed(z[keep], white[keep], t[keep])
    assert np.all(np.isfinite(factor))
    assert np.median(factor[speed[keep] > 3.6]) == pytest.approx(2.0, rel=0.12)


def _third_difference_ratio(drops, low_px, high_px):
    """Pooled actual/stated variance of the errors' third differences, samples at low-high px/frame."""
    actual = stated = 0.0
    for rec, result in drops:
        truth = rec.meta["truth"]
        track = {**track_as_dict(result), "settings": result.settings}
        white = track_noise_model(track).err_cm / result.cm_per_px
        ok = np.flatnonzero(result.valid)
        t = result.t_s[ok]
        error = (result.z_cm[ok] - np.interp(t, truth["t_s"], truth["z_cm"])) / result.cm_per_px
        speed = np.abs(np.interp(t, truth["t_s"], truth["v_cm_s"])) / result.cm_per_px * FRAME_S
        i = np.flatnonzero(ok[3:] - ok[:-3] == 3)  # four consecutive frames
        i = i[(speed[i + 1] >= low_px) & (speed[i + 1] < high_px)
              & (np.abs(ok[i + 1] - int(truth["contact_index"])) > 6)]  # the impact's jump
        d3 = error[i + 3] - 3 * error[i + 2] + 3 * error[i + 1] - error[i]
        w2 = white**2
        actual += np.sum(d3**2)
        stated += np.sum(w2[i + 3] + 9 * w2[i + 2] + 9 * w2[i + 1] + w2[i])
    return actual / stated


@pytest.fixture(scope="module")
def fast_drops():
    """Three of the demo's fastest drops (50 cm into glass beads; ~4.5 px per frame at contact)."""
    return [track_demo_drop(projectile, 50.0, seed) for projectile, seed in
            (("steel_ball_2p54cm", 501), ("tungsten_carbide_ball", 502), ("steel_ball_5p08cm", 503))]


@pytest.mark.slow  # three demo drops through camera -> PIV (~5 s)
def test_the_fastest_frames_state_their_white_error(fast_drops):
    # 2-4 at 3-5 px/frame with velocimetry's one calibration factor; the honest value is 1
    assert 0.6 < _third_difference_ratio(fast_drops, 3.0, 5.0) < 1.3


@pytest.mark.slow  # the same three drops
def test_the_slow_frames_keep_the_tracks_calibration(fast_drops):
    # below 1 px/frame the factor is 1: as velocimetry states them (0.6-0.8 in the demo, conservative)
    assert 0.4 < _third_difference_ratio(fast_drops, 0.0, 1.0) < 1.1
