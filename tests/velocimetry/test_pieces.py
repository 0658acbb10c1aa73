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


def _local_polynomial_by_window(t, y, err, window, order):
    """Reference: one weighted least-squares fit per sample (the definition)."""
    n = t.size
    start = np.clip(np.arange(n) - window // 2, 0, n - window)
    scale = (t[-1] - t[0]) / (n - 1) * window / 2.0
    out = np.empty((6, n))
    for i in range(n):
        idx = start[i] + np.arange(window)
        tau = (t[idx] - t[i]) / scale
        vander = tau[:, None] ** np.arange(order + 1)
        w = 1.0 / err[idx] ** 2
        normal = vander.T @ (vander * w[:, None])
        cov = np.linalg.inv(normal)
        coef = cov @ (vander.T @ (w * y[idx]))
        factors = np.array([1.0, 1.0 / scale, 2.0 / scale**2])
        out[:3, i] = coef[:3] * factors
        out[3:, i] = np.sqrt(np.diag(cov)[:3]) * factors
    return out


@pytest.mark.parametrize("dropped", [False, True])
def test_local_polynomial_matches_one_fit_per_sample(rng, dropped):
    # evenly spaced windows take the windowed-moments path, windows over a gap the per-window one
    t = np.arange(400) * 5e-5
    if dropped:
        t = np.delete(t, [40, 41, 200, 333])
    y = 0.3 - 40.0 * t - 490.0 * t**2 + rng.normal(0.0, 1e-4, t.size)
    err = rng.uniform(0.5e-4, 2e-4, t.size)
    got = np.array(local_polynomial(t, y, err, window=15, order=2))
    want = _local_polynomial_by_window(t, y, err, 15, 2)
    scale = np.abs(want).max(axis=1, keepdims=True)
    assert np.all(np.abs(got - want) <= 1e-6 * scale)  # both paths measure ~1e-7 (the ridge, rounding)


def test_unwrap_by_prediction_equals_the_frame_by_frame_rule(rng):
    from velocimetry._phase import initial_step_px, unwrap_by_prediction

    def frame_by_frame(w, t, p, lag, direction):
        first = initial_step_px(list(w), list(t), p, direction=direction, margin=0.1, steps=lag)
        d = [w[0]]
        for k in range(1, w.size):
            if k == 1:
                pred = d[0] + (first or 0.0)
            else:
                j = max(0, k - 1 - lag)
                pred = d[k - 1] + (d[k - 1] - d[j]) / (t[k - 1] - t[j]) * (t[k] - t[k - 1])
            d.append(w[k] + p * round((pred - w[k]) / p))
        return np.array(d)

    for trial in range(60):  # smooth falls, jerky tracks whose guess fails midway, gaps, every direction
        n = int(rng.integers(2, 600))
        p = float(rng.uniform(4.0, 12.0))
        t = np.cumsum(rng.choice([1, 1, 1, 2, 3], n)) * 1e-4
        frame = t / 1e-4
        true = rng.uniform(-0.9, 0.9) * p * frame + rng.uniform(-0.5, 0.5) * p / n * frame**2
        true += rng.normal(0.0, [0.01, 0.3, 2.0][trial % 3], n)
        wrapped = np.mod(true + p / 2, p) - p / 2
        direction = ("down", "up", "any")[trial % 3]
        got = unwrap_by_prediction(wrapped, t, np.ones(n, bool), p, lag=4, direction=direction)
        assert np.array_equal(got, frame_by_frame(wrapped, t, p, 4, direction))
