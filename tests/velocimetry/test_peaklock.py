"""Peak locking (a shift error periodic in the sub-pixel phase) found from the track's smoothness,
and the choice of the frames the rod map is learned on."""

from __future__ import annotations

import numpy as np

from velocimetry._estimate_rodmap import REST_FRAMES, REST_WEIGHT, along_the_rod
from velocimetry._peaklock import peak_locking, smoother_weights


def _fall(n, rng, *, amplitude=0.003, noise=0.001, dropped=()):
    t = np.delete(np.arange(n + len(dropped)) * 5e-5, list(dropped))
    truth = 0.2 + 1.1 * t / 5e-5 + 2.0e3 * t**2 / 5e-5  # px: 1.1 -> ~1.5 px per frame
    locking = amplitude * np.sin(2 * np.pi * truth) + 0.3 * amplitude * np.cos(4 * np.pi * truth)
    measured = truth + locking + rng.normal(0.0, noise, t.size)
    return t, truth, locking, measured


def test_the_sub_pixel_phase_error_is_found_and_removed(rng):
    t, truth, locking, measured = _fall(2000, rng, dropped=(300, 301, 1200))
    correction = peak_locking(t, measured, np.full(t.size, 0.001))
    residual = correction - locking
    assert np.std(residual) < 0.2 * np.std(locking)  # 3 mpx sine -> < 0.6 mpx left
    corrected = measured - correction - truth
    assert np.std(corrected) < 1.1e-3  # at the noise (1 mpx)


def test_no_correction_without_locking(rng):
    t, truth, _, measured = _fall(2000, rng, amplitude=0.0)
    correction = peak_locking(t, measured, np.full(t.size, 0.001))
    # 68 coefficients fitted to 2,000 noisy frames take ~(68/2000)^0.5 of the noise (measured 0.23)
    assert np.std(correction) < 3e-4


def test_a_rod_at_rest_or_creeping_is_left_alone(rng):
    n = 1000
    t = np.arange(n) * 5e-5
    for track_px in (np.full(n, 0.37), np.linspace(0.0, 3.0, n)):  # at rest; 3 px in 1000 frames
        measured = track_px + rng.normal(0.0, 0.001, n)
        correction = peak_locking(t, measured, np.full(n, 0.001))
        assert np.max(np.abs(correction)) < 1.5e-3  # not identified: held near 0 by the prior


def test_smoother_weights_fit_quadratics_exactly_across_gaps():
    t = np.delete(np.arange(300) * 1e-4, [50, 51, 200])
    start, weights = smoother_weights(t, 15, 2)
    y = 3.0 - 2.0e3 * t + 4.0e6 * t**2
    smooth = np.einsum("nk,nk->n", weights, y[start[:, None] + np.arange(15)])
    assert np.allclose(smooth, y, rtol=1e-9, atol=1e-9)


def test_learning_frames_thin_a_long_rest():
    moving = np.cumsum(np.full(2000, 1.3))
    shift = np.concatenate([moving, np.full(18000, moving[-1])])  # 90 % of the recording at rest
    picks = along_the_rod(shift, 1000, 9.0)
    at_rest = np.mean(picks >= 2000)
    expected = REST_WEIGHT * 18000 / (2000 + REST_WEIGHT * 18000)
    assert abs(at_rest - expected) < 0.02
    assert np.all(np.diff(picks) > 0)
    every = along_the_rod(shift, 10**9, 9.0)  # as many as frames: every moving frame, rests thinned
    assert np.all(np.isin(np.arange(2000), every)) and every.size <= 2000 + REST_WEIGHT * 18000 + REST_FRAMES + 1


def test_warp_correction_integrates_the_stretch_with_an_honest_error(rng):
    from velocimetry._register import warp_correction

    d = np.linspace(0.0, 2000.0, 4000)  # px of shift, 2 frames per px
    warp = 2e-6 * np.sin(2 * np.pi * d / 1500.0)  # a slow stretch of the map: C = its integral
    truth = 2e-6 * 1500.0 / (2 * np.pi) * (1 - np.cos(2 * np.pi * d / 1500.0))
    clean = warp_correction(d, warp, 0)
    assert np.max(np.abs(clean - truth)) < 0.02 * np.max(truth)
    errors, predicted = [], []
    for _ in range(20):  # each frame's stretch with 10x the warp in noise
        correction, err = warp_correction(d, warp + rng.normal(0.0, 2e-5, d.size), 0, with_error=True)
        errors.append(np.mean((correction - truth) ** 2))
        predicted.append(np.mean(err**2))
    assert 0.8 < np.sqrt(np.mean(errors) / np.mean(predicted)) < 1.25  # the random walk's size


def test_a_rest_next_to_the_motion_keeps_the_motions_locking_with_a_small_error(rng):
    n_move, n_rest = 1500, 1500
    t = np.arange(n_move + n_rest) * 5e-5
    moving = 0.2 + 1.3 * np.arange(n_move)
    truth = np.concatenate([moving, np.full(n_rest, moving[-1] + 0.35)])  # rests at sub-pixel phase 0.25
    locking = 0.003 * np.sin(2 * np.pi * truth)  # 3 mpx at the rest
    measured = truth + locking + rng.normal(0.0, 0.001, t.size)
    correction, err = peak_locking(t, measured, np.full(t.size, 0.001), with_error=True)
    assert np.median(err[100 : n_move - 200]) < 0.0005  # identified by the motion
    rest = slice(n_move + 500, None)
    left = np.mean((measured - correction - truth)[rest])  # the rest's common error after the correction
    # the motion's locking at the rest's own phase: 3 mpx -> ~1 mpx (the rest's tied knots still carry
    # their priors toward 0), and the stated error says so (6 seeds: left 0.9-1.5, stated 0.87-1.07 mpx, 0.4-0.5 of the size)
    assert abs(left) < 0.5 * 0.003
    size = np.sqrt(np.mean(locking[:n_move] ** 2))  # 2.1 mpx
    assert np.median(err[rest]) < 0.6 * size
    assert abs(left) < 2.5 * np.median(err[rest])
    # without the travel-scaled walk the rest's coefficients drift in time: the error is the locking's size
    _, err_time = peak_locking(t, measured, np.full(t.size, 0.001), with_error=True, step_travel_px=None)
    assert 0.7 * size < np.median(err_time[rest]) < 1.3 * size


def test_the_posterior_variances_are_those_of_the_whole_inverse(rng):
    from velocimetry._peaklock import _banded_quadratic, _hats

    n, q = 3000, 4
    count, left, frac = _hats(n, 128.0)
    size, band = count * q, 3 * q
    dense = np.zeros((size, size))
    for off in range(band + 1):
        values = rng.normal(0.0, 1.0, size - off) * (0.1 if off else 0.0) + (30.0 if off == 0 else 0.0)
        dense += np.diag(values, off) + (np.diag(values, -off) if off else 0.0)
    upper = np.zeros((band + 1, size))
    for off in range(band + 1):
        upper[band - off, off:] = np.diagonal(dense, off)
    phases = rng.normal(size=(n, q))
    b = np.concatenate([(1.0 - frac)[:, None] * phases, frac[:, None] * phases], axis=1)
    cov = np.linalg.inv(dense)
    cols = (left[:, None] * q + np.arange(2 * q)[None, :])
    want = np.einsum("ni,nij,nj->n", b, cov[cols[:, :, None], cols[:, None, :]], b)
    assert np.allclose(_banded_quadratic(upper, b, left, q, count), want, rtol=1e-10)
