"""Known answers for the lower-level pieces: find_rod, stripe_pitch_px, crlb_px, local_polynomial."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.stripes import render_stripes
from velocimetry import NoStripes, crlb_px, find_rod, local_polynomial, stripe_pitch_px


def test_find_rod_finds_the_striped_columns(rng):
    frames = render_stripes([0.0, 0.3], rows=256, cols=40, rod_cols=(9, 27), noise_sigma=3.0, rng=rng)
    assert find_rod(frames) == (0, 256, 9, 27)


def test_find_rod_blank_raises():
    with pytest.raises(NoStripes, match="no stripe contrast"):
        find_rod(np.full((3, 64, 8), 7.0))


@pytest.mark.parametrize("pitch", [5.3, 8.0, 11.37, 19.7])
def test_stripe_pitch_known_answer(pitch, rng):
    frames = render_stripes(np.linspace(0, 3, 8), pitch_px=pitch, edge_sigma_px=0.7, noise_sigma=4.0, rng=rng)
    assert stripe_pitch_px(frames) == pytest.approx(pitch, rel=2e-5)


def test_stripe_pitch_rejects_noise(rng):
    with pytest.raises(NoStripes):
        stripe_pitch_px(rng.normal(size=(4, 256)))


def test_crlb_formula():
    slope = np.array([3.0, -4.0, 0.0])
    assert crlb_px(slope, 10.0, n_columns=4) == pytest.approx(5.0 / 5.0)
    assert crlb_px(np.zeros(4), 1.0) == np.inf
    with pytest.raises(ValueError, match="`n_columns`"):
        crlb_px(slope, 1.0, n_columns=0)


@settings(max_examples=25)
@given(
    a=st.floats(-50, 50), b=st.floats(-50, 50), c=st.floats(-50, 50),
    window=st.sampled_from([5, 7, 11]),
)
def test_local_polynomial_exact_on_quadratics(a, b, c, window):
    t = np.array([0, 1, 2, 3, 5, 6, 7, 9, 10, 11, 12, 13], dtype=float) * 1e-3  # gaps = dropped frames
    y = a + b * t + c * t**2
    s, v, acc, *_ = local_polynomial(t, y, window=window, order=2)
    np.testing.assert_allclose(s, y, atol=1e-9 * (1 + abs(a)))
    np.testing.assert_allclose(v, b + 2 * c * t, atol=1e-6 * (1 + abs(b)))
    np.testing.assert_allclose(acc, 2 * c, atol=1e-3)


def test_local_polynomial_errors_are_honest(rng):
    t = np.arange(200) * 2e-5
    sigma = np.full(t.size, 0.01)
    trials = []
    for _ in range(200):
        y = 5.0 * t + rng.normal(0, 0.01, t.size)
        _, v, _, _, v_err, _ = local_polynomial(t, y, sigma, window=21, order=2)
        trials.append((v[100] - 5.0) / v_err[100])
    assert np.std(trials) == pytest.approx(1.0, abs=0.15)


def test_local_polynomial_bad_window():
    with pytest.raises(ValueError, match="`window`"):
        local_polynomial([0.0, 1.0, 2.0], [1.0, 2.0, 3.0], window=1)
