"""Speed-fit errors propagated from a position track's noise (segment_noise, fit_trial(segment_noise=)).

Known answers: the derivative rows are velocimetry's local polynomial; the
contact's response reproduces its error exactly; and over seeded drops
sampled like the camera's (white and white-plus-wandering position noise,
speeds from a cubic local polynomial) the propagated errors of v0, k and d1
have pulls of unit spread, where the inflation model's are too large.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import velocimetry
from fitting import SegmentNoise, fit_trial, fit_trials, impact_trajectory, locate_impact, segment_noise
from fitting._segment_noise import _derivative_rows
from tests.fitting.synth import ou_noise

M, K, D1 = 70.0, 6e4, 3.0
RATE_HZ = 10_000.0
WINDOW = 21



def _drop(rng, v0, white_cm, wander_cm=0.0, wander_samples=100.0, rate_hz=RATE_HZ):
    """A drop's track (t, z, z_err) with free fall, penetration and rest."""
    t = np.arange(-0.02, 0.06, 1.0 / rate_hz) + rng.uniform(0.0, 1.0 / rate_hz)
    depth, _ = impact_trajectory(np.clip(t, 0.0, None), v0, m=M, k=K, d1=D1)
    z_true = np.where(t < 0.0, -v0 * t - 490.0 * t * t, -depth)
    noise = white_cm * rng.standard_normal(t.size)
    if wander_cm:
        noise += ou_noise(rng, t.size, wander_cm, wander_samples)
    return t, z_true + noise, np.full(t.size, max(white_cm, 1e-9))


def _pipeline_fit(t, z, z_err, *, propagate: bool, impact=None):
    """Locate (unless ``impact`` is given), cut half a window after contact and before the
    stop, cubic speeds, fit."""
    impact = locate_impact(t, z, z_err_cm=z_err) if impact is None else impact
    _, dz_dt, _, _, dz_dt_err, _ = velocimetry.local_polynomial(t, z, z_err, window=WINDOW, order=3)
    idx = np.arange(impact.contact_index + WINDOW // 2, impact.stop_index - WINDOW // 2)
    noise = segment_noise(impact, t, idx, window=WINDOW, order=3, z_err_cm=z_err) if propagate else None
    return fit_trial(impact.z_contact_cm - z[idx], -dz_dt[idx], m=M, speed_err_cm_s=dz_dt_err[idx],
                     model="inertial+friction", depth_err_cm=impact.z_contact_err_cm,
                     segment_noise=noise), impact


def test_derivative_rows_are_velocimetrys_local_polynomial(rng):
    # non-uniform times (two dropped frames) and varying weights, at the ends too
    t = np.delete(np.arange(200) * 5e-5, [40, 41, 120])
    err = 1e-5 * (1.0 + 0.5 * np.sin(t * 3e3))
    y = rng.standard_normal(t.size)
    _, slope, *_ = velocimetry.local_polynomial(t, y, err, window=WINDOW, order=3)
    rows = np.arange(t.size)
    start, coef = _derivative_rows(t, 1.0 / err**2, rows, WINDOW, 3)
    ours = np.einsum("nw,nw->n", coef, y[start[:, None] + np.arange(WINDOW)])
    assert np.allclose(ours, slope, rtol=1e-9, atol=1e-9 * np.abs(slope).max())


def test_contact_response_reproduces_the_contact_error(rng):
    # z_contact is (to first order) a linear function of the positions: the
    # response applied to a small change of the positions gives the
    # contact's change, and a common shift moves the contact with it (at the
    # camera's 20 kHz; sparser samples make the contact less linear)
    t, z, z_err = _drop(rng, 150.0, 1e-5, rate_hz=20_000.0)
    before = locate_impact(t, z, z_err_cm=z_err)
    change = 1e-5 * rng.standard_normal(t.size)  # a second draw of the noise
    after = locate_impact(t, z + change, z_err_cm=z_err)
    response = before.position_noise
    predicted = response.weights @ change[response.start:response.start + response.weights.size]
    assert after.z_contact_cm - before.z_contact_cm == pytest.approx(predicted, rel=0.05)
    assert response.weights.sum() == pytest.approx(1.0, rel=1e-3)  # numerical Jacobian


@pytest.mark.slow
def test_white_position_noise_pulls_are_honest(rng):
    # 40 drops, white position noise only: the propagated errors' pulls of
    # v0, k and c = 1/d1 have unit spread (chi2_40 0.001-0.999 band on the
    # mean square: 0.43-1.84)
    pulls = []
    for _ in range(40):
        v0 = rng.uniform(80.0, 300.0)
        fit, _ = _pipeline_fit(*_drop(rng, v0, 1e-5), propagate=True)
        pulls.append(((fit.v0 - v0) / fit.stderr["v0"], (fit.k - K) / fit.stderr["k"],
                      (fit.c - 1.0 / D1) / fit.stderr["c"]))
    mean_square = np.mean(np.square(pulls), axis=0)
    assert np.all(mean_square > 0.43) and np.all(mean_square < 1.84), mean_square


@pytest.mark.slow
def test_wandering_position_noise_pulls_are_honest_where_inflation_is_not(rng):
    # white 0.05 um plus a wander of 0.15 um over 100 samples (10 ms), like
    # velocimetry's: the propagated pulls stay in the chi2_40 band, the
    # inflation model's errors are too large (mean square below 0.6)
    propagated, inflated = [], []
    for _ in range(40):
        v0 = rng.uniform(80.0, 300.0)
        track = _drop(rng, v0, 5e-6, 1.5e-5)
        impact = None  # located once: both error models fit the same segment
        for store, propagate in ((propagated, True), (inflated, False)):
            fit, impact = _pipeline_fit(*track, propagate=propagate, impact=impact)
            store.append(((fit.v0 - v0) / fit.stderr["v0"], (fit.k - K) / fit.stderr["k"],
                          (fit.c - 1.0 / D1) / fit.stderr["c"]))
    honest = np.mean(np.square(propagated), axis=0)
    assert np.all(honest > 0.43) and np.all(honest < 1.84), honest
    assert np.mean(np.square(inflated)) < 0.6 * np.mean(honest)


def test_segment_noise_checks_its_arguments(rng):
    t, z, z_err = _drop(rng, 150.0, 1e-5)
    impact = locate_impact(t, z, z_err_cm=z_err)
    idx = np.arange(impact.contact_index + 10, impact.stop_index - 10)
    noise = segment_noise(impact, t, idx, window=WINDOW)
    assert isinstance(noise, SegmentNoise) and noise.size == idx.size
    with pytest.raises(ValueError, match="`indices` must be increasing"):
        segment_noise(impact, t, idx[::-1], window=WINDOW)
    with pytest.raises(ValueError, match="`indices` must be a 1-d array of integers"):
        segment_noise(impact, t, idx.astype(float), window=WINDOW)
    with pytest.raises(ValueError, match="`window` must be an integer >= 2"):
        segment_noise(impact, t, idx, window=1)
    with pytest.raises(ValueError, match="`z_err_cm` must have the shape"):
        segment_noise(impact, t, idx, window=WINDOW, z_err_cm=z_err[:-1])
    with pytest.raises(ValueError, match="no position-noise model"):
        segment_noise(object(), t, idx, window=WINDOW)
    depth, speed = impact.z_contact_cm - z[idx], np.full(idx.size, 100.0)
    with pytest.raises(ValueError, match="`segment_noise` describes"):
        fit_trial(depth[:-1], speed[:-1], m=M, segment_noise=noise)
    with pytest.raises(TypeError, match="`segment_noise` must be a fitting.SegmentNoise"):
        fit_trial(depth, speed, m=M, segment_noise="white")
    assert "position_noise" not in impact.to_dict()


def test_joint_fit_of_one_trial_with_segment_noise_equals_fit_trial(rng):
    t, z, z_err = _drop(rng, 150.0, 1e-5, 5e-6)
    single, impact = _pipeline_fit(t, z, z_err, propagate=True)
    _, dz_dt, _, _, dz_dt_err, _ = velocimetry.local_polynomial(t, z, z_err, window=WINDOW, order=3)
    idx = np.arange(impact.contact_index + WINDOW // 2, impact.stop_index - WINDOW // 2)
    noise = segment_noise(impact, t, idx, window=WINDOW, order=3, z_err_cm=z_err)
    joint = fit_trials([(impact.z_contact_cm - z[idx], -dz_dt[idx], dz_dt_err[idx],
                         impact.z_contact_err_cm, noise)], m=M, model="inertial+friction")
    assert np.isclose(joint.k, single.k, rtol=1e-6)  # its weights carry the inflation (prior unscaled)
    # the joint fit rescales each trial's weights by its own inflation: the
    # propagated covariance is the same noise under other weights, near equal
    assert joint.stderr["k"] == pytest.approx(single.stderr["k"], rel=0.05)
    assert joint.stderr["c"] == pytest.approx(single.stderr["c"], rel=0.05)


def test_scale_error_is_still_carried_with_segment_noise(rng):
    # Track.scale_rel_err adds (d x / d scale)^2 scale_rel_err^2 to the
    # propagated covariance: v0 scales with the lengths, so its variance
    # gains (v0 eps)^2
    t, z, z_err = _drop(rng, 150.0, 1e-5, 5e-6, rate_hz=20_000.0)
    impact = locate_impact(t, z, z_err_cm=z_err)
    _, dz_dt, _, _, dz_dt_err, _ = velocimetry.local_polynomial(t, z, z_err, window=WINDOW, order=3)
    idx = np.arange(impact.contact_index + WINDOW // 2, impact.stop_index - WINDOW // 2)
    noise = segment_noise(impact, t, idx, window=WINDOW, order=3, z_err_cm=z_err)
    args = (impact.z_contact_cm - z[idx], -dz_dt[idx])
    kwargs = dict(m=M, speed_err_cm_s=dz_dt_err[idx], model="inertial+friction",
                  depth_err_cm=impact.z_contact_err_cm, segment_noise=noise)
    without = fit_trial(*args, **kwargs)
    with_scale = fit_trial(*args, scale_rel_err=1e-3, **kwargs)
    expected = math.hypot(without.stderr["v0"], 1e-3 * without.v0)
    assert with_scale.stderr["v0"] == pytest.approx(expected, rel=0.02)
