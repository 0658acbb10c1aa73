"""z_err against the actual error: the white part by third differences, the whole pooled over seeds.

A scene is one draw of the slow errors its frames share (the origin, the
map's noise, the print the map misses), so a single scene's fraction of
frames within +-1 z_err scatters around 68 %; pooled over seeds it must be
68 %. The white part is checked on its own, by the third differences of the
actual error (the slow parts leave them at ~0), on frames with dropped
frames between them: the error calibration's plain third differences across
a gap (``~velocity x gap``) once inflated it by ~10 %.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest

from acquisition import realistic_scene
from velocimetry import track
from velocimetry._measure import calibrate_errors


def _dropped_times(rng, n, rate_hz=20_000.0, probability=0.03):
    ids = np.flatnonzero(rng.random(int(n / (1 - probability)) + 50) >= probability)[:n]
    return ids / rate_hz


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_error_calibration_is_unmoved_by_dropped_frames(seed):
    rng = np.random.default_rng(seed)
    t = _dropped_times(rng, 3000)
    shift = 6.0e4 * t + 2.0e6 * t**2  # px: 3 px per frame, accelerating (a gap moves it by 3-6 px)
    sigma = 1e-3
    noisy = shift + sigma * rng.standard_normal(t.size)
    # the plain third differences across the ~9 % of windows that span a gap gave 1.12-1.15
    assert 0.95 < calibrate_errors(noisy, np.full(t.size, sigma), t) < 1.05
    assert 1.9 < calibrate_errors(noisy, np.full(t.size, sigma / 2), t) < 2.1


def test_error_calibration_on_even_times_is_the_plain_third_difference(rng):
    t = np.arange(500) / 1e4
    shift = 3.0 * np.arange(500) + 1e-3 * rng.standard_normal(500)
    err = np.full(500, 1e-3)
    d3 = shift[3:] - 3 * shift[2:-1] + 3 * shift[1:-2] - shift[:-3]
    z = d3 / np.sqrt(20.0 * 1e-6)
    assert calibrate_errors(shift, err, t) == pytest.approx(1.4826 * np.median(np.abs(z - np.median(z))), rel=1e-12)


@functools.cache
def _scene(name, seed, n_frames):
    """Rendered once per module run (every preset tracks the same frames)."""
    return realistic_scene(name, seed=seed, n_frames=n_frames)


def _tracked(name, seed, n_frames, preset):
    scene = _scene(name, seed, n_frames)
    rec = scene.recording
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = track(rec.frames, timestamps_s=rec.timestamps_s, cm_per_px=scene.cm_per_px, preset=preset,
                   state_error_model=True)
    ok = tr.valid
    error = (-tr.z_cm / scene.cm_per_px - scene.shift_px)[ok]
    return error, (tr.z_err_cm / scene.cm_per_px)[ok], (tr.error_model.white_err_cm / scene.cm_per_px)[ok]


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["fast", "balanced", "accurate"])
def test_white_error_of_a_scene_with_dropped_frames_matches_its_third_differences(preset):
    actual = predicted = 0.0
    for seed in (31, 32):
        error, _, white = _tracked("steel-5cm-dropped", seed, 1500, preset)
        d3 = error[3:] - 3 * error[2:-1] + 3 * error[1:-2] - error[:-3]
        w2 = white**2
        actual += np.sum(d3**2)
        predicted += np.sum(w2[3:] + 9 * w2[2:-1] + 9 * w2[1:-2] + w2[:-3])
    # sd of the ratio ~1.5 % on ~3,000 differences; the gap-inflated calibration gave 0.92-0.94 pooled
    assert 0.955 < np.sqrt(actual / predicted) < 1.05


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["fast", "balanced", "accurate"])
def test_z_err_covers_68_percent_pooled_over_seeds(preset):
    errors, z_errs = [], []
    for name in ("steel-40cm", "steel-5cm-dropped"):
        for seed in (41, 42, 43):
            error, z_err, _ = _tracked(name, seed, 600, preset)
            errors.append(error)
            z_errs.append(z_err)
    error, z_err = np.concatenate(errors), np.concatenate(z_errs)
    # six draws of the slow errors: looser than the benchmark's pooled 0.8-1.25 and 63-73 %
    assert 0.85 < np.sqrt(np.mean(error**2) / np.mean(z_err**2)) < 1.2
    assert 0.61 < np.mean(np.abs(error) <= z_err) < 0.75
