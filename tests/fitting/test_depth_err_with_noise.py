"""A contact error (depth_err_cm) given together with the track's stated noise (segment_noise).

With ``segment_noise`` the contact's error is inside the noise already (its
response to the positions and the track's covariance): the fit counts it
once, through that response, and the depth offset's prior is the contact's
error relative to the segment (``SegmentNoise.depth_origin_err_cm``), in
which the track's origin and slow walk cancel as they do in the depths.
Known answers on seeded synthetic tracks whose errors are drawn from a
stated ``TrackNoise`` (white, the print over a view, a walk along the rod,
the origin) with an exactly linear contact estimator
(tests/fitting/synth.py: stated_noise_drop).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fitting import TrackNoise, fit_trial, fit_trials, segment_noise
from fitting._segment_noise import ContactNoise
from tests.fitting.synth import STATED_PARTS, stated_noise_drop

M, K, D1 = 70.51408031695803, 61056.0, 8.0835  # steel 2.54 cm into glass beads
SPEEDS = (76.68, 171.46, 313.05)  # free falls of 3, 15 and 50 cm
BIG_SLOW_PARTS = ((4e-9, 0.02), (1e-7, 9.0), (1e-6, 1e3))
"""A walk (3 um over 9 cm) and an origin (10 um) far above the white 1 um: the absolute contact
error is dominated by parts that cancel in the depths."""


def _fit(trial, **kwargs):
    depth, speed, speed_err, _, noise = trial
    return fit_trial(depth, speed, m=M, speed_err_cm_s=speed_err, model="inertial+friction",
                     segment_noise=noise, **kwargs)


def test_prior_width_is_the_contact_error_relative_to_the_segment():
    # known answers: white noise gives w' Sigma w = sigma^2 (sum a^2 + 1/m) (the contact's
    # samples lie before the segment's); a shift common to the track cancels exactly
    n, sigma = 400, 2e-4
    t = np.arange(n) * 5e-5
    z = -100.0 * t
    a = np.linspace(-1.0, 3.0, 30)
    a /= a.sum()
    idx = np.arange(100, 380)
    white = TrackNoise(1.0, np.full(n, sigma), z)
    noise = segment_noise(SimpleNamespace(position_noise=ContactNoise(white, 40, a)), t, idx, window=21)
    expected = sigma * math.sqrt(np.sum(a * a) + 1.0 / idx.size)
    assert noise.depth_origin_err_cm == pytest.approx(expected, rel=1e-12)
    origin = TrackNoise(1.0, np.full(n, 1e-9), z, (1e-4,), (1e9,), ("position",))
    shifted = segment_noise(SimpleNamespace(position_noise=ContactNoise(origin, 40, a)), t, idx, window=21)
    # a 100 um origin error cancels (the kernel's finite 1e9 cm length leaves ~sqrt(var x
    # distance / length) = 0.5 nm over the 2 cm the segment spans)
    assert shifted.depth_origin_err_cm < 1e-4 * math.sqrt(1e-4)
    absolute = math.sqrt(float(a @ origin.times(a, 40)))
    assert absolute == pytest.approx(1e-2, rel=1e-3)  # the contact's own error holds it whole


def test_a_depth_err_inside_the_noise_does_not_change_the_fit(rng):
    # the absolute contact error, none, 10x it or a tenth of it: with segment_noise the
    # estimates and errors are the same (tolerance 1e-9 relative: the same computation)
    for v0 in SPEEDS:
        trial = stated_noise_drop(rng, v0, m=M, k=K, d1=D1, parts=BIG_SLOW_PARTS)["trial"]
        depth_err = trial[3]
        assert depth_err > 3.0 * trial[4].depth_origin_err_cm  # the origin dominates it
        reference = _fit(trial, depth_err_cm=depth_err)
        for other in (None, 10.0 * depth_err, 0.1 * depth_err):
            fit = _fit(trial, depth_err_cm=other)
            for name in ("v0", "k", "d1"):
                assert getattr(fit, name) == pytest.approx(getattr(reference, name), rel=1e-9)
                assert fit.stderr[name] == pytest.approx(reference.stderr[name], rel=1e-9)
        joint = fit_trials([trial[:3] + (10.0 * depth_err, trial[4])], m=M, model="inertial+friction")
        assert joint.stderr["k"] == pytest.approx(reference.stderr["k"], rel=0.05)


def _pulls(rng, n_drops, parts):
    out = []
    for i in range(n_drops):
        drop = stated_noise_drop(rng, SPEEDS[i % 3], m=M, k=K, d1=D1, parts=parts)
        fit = _fit(drop["trial"], depth_err_cm=drop["trial"][3])
        out.append([(fit.v0 - drop["v0"]) / fit.stderr["v0"], (fit.k - K) / fit.stderr["k"],
                    (fit.d1 - D1) / fit.stderr["d1"]])
    return np.array(out)


@pytest.mark.slow
@pytest.mark.parametrize("parts", [STATED_PARTS, BIG_SLOW_PARTS], ids=["demo-like", "big-origin-and-walk"])
def test_pulls_are_honest_with_both_inputs(rng, parts):
    # 90 drops (3 speeds), depth_err_cm and segment_noise both given: the pulls of v0, k
    # and d1 spread 0.8-1.25 (the std of 90 Gaussian pulls is itself +-0.075) and centre
    # on 0 (+-0.35, 4.7 standard errors)
    pulls = _pulls(rng, 90, parts)
    spread = pulls.std(axis=0)
    assert np.all(spread > 0.8) and np.all(spread < 1.25), spread
    assert np.all(np.abs(pulls.mean(axis=0)) < 0.35), pulls.mean(axis=0)
