"""The pieces of the rod map's error model and learning choices: the origin's fit, the learning
frames of a rod at rest, the map's resolution, the thread pool."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import velocimetry._parallel as parallel
from tests.stripes import render_stripes
from velocimetry import track
from velocimetry._estimate_rodmap import FINE_MAP_VIEW_PX, MIN_LEARN_FRAMES, REST_FRAMES, along_the_rod
from velocimetry._measure import _origin

ROWS, COLS, ROD = 256, 16, (4, 12)
SETTINGS = {"sg_order": 2, "sg_window": 21}


def _frames(shifts, rng, *, noise=1.0, pitch=9.61, jitter=0.1, rows=ROWS):
    return render_stripes(
        shifts, rows=rows, cols=COLS, rod_cols=ROD, pitch_px=pitch, dark=80, bright=160,
        noise_sigma=noise, rng=rng, edge_jitter_px=jitter, edge_sigma_px=0.5, dtype=np.float32,
    )


def test_origin_uses_the_longest_consistent_window(rng):
    n = 2000
    t = np.arange(n) * 5e-5
    truth = 0.4 + 2.0 * np.arange(n) + 1e-4 * np.arange(n) ** 2  # px: a free fall
    sigma = 0.01
    errors, stated = [], []
    for _ in range(40):
        shift = truth + rng.normal(0.0, sigma, n)
        origin, err = _origin(shift, np.full(n, sigma), t, np.ones(n, bool), SETTINGS)
        errors.append(origin - truth[0])
        stated.append(err)
    # a quadratic over 401 frames: 3 / sqrt(401) of one frame's error at its end
    assert np.median(stated) == pytest.approx(3.0 * sigma / np.sqrt(401), rel=0.1)
    assert 0.7 < np.std(errors) / np.median(stated) < 1.3


def test_origin_avoids_an_impact_inside_its_window(rng):
    n = 600
    t = np.arange(n) * 5e-5
    i = np.arange(n)
    truth = np.where(i < 150, 2.0 * i, 300.0 + 0.2 * (i - 150))  # px: stops sharply at frame 150
    sigma = 0.01
    pulls = []
    for _ in range(20):
        shift = truth + rng.normal(0.0, sigma, n)
        origin, err = _origin(shift, np.full(n, sigma), t, np.ones(n, bool), SETTINGS)
        assert err < sigma  # a window of > 21 frames before the impact
        pulls.append((origin - truth[0]) / err)
    assert np.sqrt(np.mean(np.square(pulls))) < 1.5  # no bias from the impact


def test_a_rod_at_rest_still_teaches_the_map_on_frames_spread_in_time():
    shift = np.full(5000, 0.37)
    picks = along_the_rod(shift, 1024, 9.0)
    assert MIN_LEARN_FRAMES <= picks.size <= MIN_LEARN_FRAMES + REST_FRAMES + 8
    assert picks[0] == 0 and picks[-1] == 4999
    assert np.max(np.diff(picks)) <= 4999 / (MIN_LEARN_FRAMES - 1) + 1  # spread in time
    moving_then_rest = np.concatenate([0.8 * np.arange(500), np.full(4500, 400.0)])
    picks = along_the_rod(moving_then_rest, 10**9, 9.0)
    assert np.all(np.isin(np.arange(500), picks))  # every moving frame
    rest = picks[picks >= 500]
    assert REST_FRAMES <= rest.size <= REST_FRAMES + 8  # a few of the rest, spread over it
    assert rest.min() < 1000 and rest.max() > 4500


def test_map_resolution_follows_the_travel_and_the_view(rng):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        travelling = track(_frames(1.3 * np.arange(120), rng), frame_interval_s=5e-5, cm_per_px=1.0,
                           preset="fast", state_error_model=False)
        # with the errors stated (the default): 2 knots/px only in a long view (a warp the stretch
        # cannot see)
        short_view = track(_frames(1.3 * np.arange(120), rng), frame_interval_s=5e-5, cm_per_px=1.0,
                           preset="fast", state_error_model=True)
        long_view = track(_frames(1.3 * np.arange(120), rng, rows=FINE_MAP_VIEW_PX), frame_interval_s=5e-5,
                          cm_per_px=1.0, preset="fast", state_error_model=True)
        creeping = track(_frames(np.linspace(0.0, 2.0, 120), rng), frame_interval_s=5e-5, cm_per_px=1.0,
                         preset="fast", state_error_model=False)
        fixed = track(_frames(1.3 * np.arange(120), rng), frame_interval_s=5e-5, cm_per_px=1.0,
                      preset="fast", map_knots_per_px=3)
    assert travelling.quality["map_knots_per_px"] == 2
    assert short_view.quality["map_knots_per_px"] == 1 and long_view.quality["map_knots_per_px"] == 2
    assert creeping.quality["map_knots_per_px"] == 1
    assert fixed.quality["map_knots_per_px"] == 3 and fixed.settings["map_knots_per_px"] == 3
    with pytest.raises(ValueError, match="`map_knots_per_px` must be None or an integer >= 1"):
        track(_frames(np.arange(20.0), rng), frame_interval_s=5e-5, cm_per_px=1.0, map_knots_per_px=0)


def test_a_rod_racing_through_a_short_view_is_measured_or_marked(rng):
    """64 rows at 5 px per frame: some views are seen by one cross-fitted half only (was LinAlgError)."""
    frames = render_stripes(
        5.0 * np.arange(300), rows=64, cols=16, rod_cols=ROD, pitch_px=7.7, dark=80, bright=160,
        noise_sigma=2.0, rng=rng, edge_jitter_px=0.1, edge_sigma_px=0.5, dtype=np.float32,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = track(frames, frame_interval_s=5e-5, cm_per_px=1.0, preset="balanced")
    assert np.all(np.isfinite(tr.z_err_cm[tr.valid])) and tr.valid.mean() > 0.9
    error = -tr.z_cm[tr.valid] - 5.0 * np.flatnonzero(tr.valid)
    assert np.std(error - error.mean()) < 0.05


def test_threads_give_the_serial_answer(rng, monkeypatch):
    frames = _frames(0.9 * np.arange(1500), rng, noise=4.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pooled = track(frames, frame_interval_s=5e-5, cm_per_px=1.0, preset="balanced")
        monkeypatch.setattr(parallel, "workers", lambda: 1)
        serial = track(frames, frame_interval_s=5e-5, cm_per_px=1.0, preset="balanced")
    np.testing.assert_array_equal(pooled.z_cm, serial.z_cm)
    np.testing.assert_array_equal(pooled.z_err_cm, serial.z_err_cm)


def test_a_recording_too_short_for_any_origin_fit_takes_the_first_frame():
    """Five frames leave no origin candidate its 4 degrees of freedom: the first frame's own
    position is the origin (it raised TypeError before)."""
    from velocimetry._measure import _origin

    shift = np.array([0.5, 0.8, 1.1, 1.4, 1.7])
    err = np.full(5, 0.01)
    origin = _origin(shift, err, np.arange(5) * 1e-5, np.ones(5, bool),
                     {"sg_order": 2, "sg_window": 21})
    assert origin == (0.5, 0.01)
