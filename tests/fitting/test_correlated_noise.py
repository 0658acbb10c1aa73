"""The correlated-noise model of fit residuals (fit_correlated_noise) and its covariance.

Known answers: white noise gives the plain least-squares covariance; for
slowly wandering noise, which a fit absorbs into its parameters, the model
fitted to the residuals *as the fit leaves them* predicts the parameters'
actual scatter, where the residuals' own autocorrelation does not; and
through locate_impact the contact position's error is honest under such noise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fitting import impact_trajectory, locate_impact
from fitting._fit_core import CorrelatedNoise, correlated_covariance, fit_correlated_noise
from tests.fitting.synth import ou_noise



def test_white_noise_model_gives_the_plain_covariance(rng):
    jac = rng.standard_normal((300, 3))
    weights = np.full(300, 2.0)
    cov = correlated_covariance(jac, weights, CorrelatedNoise(0.25, (), ()))
    # weighted residuals of unit variance: (J'J)^-1
    assert np.allclose(cov, np.linalg.inv(jac.T @ jac), rtol=1e-10)
    assert CorrelatedNoise(0.25, (0.5,), (10.0,)).acov(3) == pytest.approx(
        [0.75, 0.5 * math.exp(-0.1), 0.5 * math.exp(-0.2)])


def test_wandering_noise_absorbed_by_a_fit_is_recovered(rng):
    # a short straight-line fit (offset and slope over 400 samples) to noise
    # wandering over 150 samples: the slope is dominated by the wander, which
    # the fit absorbs; the model's slope error must match the actual scatter
    n, sigma_w, sigma_c, length = 400, 0.3, 1.0, 150.0
    x = np.linspace(-1.0, 1.0, n)
    jac = np.column_stack([np.ones(n), x])
    slopes, predicted, naive = [], [], []
    for _ in range(200):
        noise = sigma_w * rng.standard_normal(n) + ou_noise(rng, n, sigma_c, length)
        coef, *_ = np.linalg.lstsq(jac, noise, rcond=None)
        residual = noise - jac @ coef
        model = fit_correlated_noise(jac, residual, np.ones(n))
        predicted.append(correlated_covariance(jac, np.ones(n), model)[1, 1])
        slopes.append(coef[1])
        naive.append(np.linalg.inv(jac.T @ jac)[1, 1] * residual.var())
    actual = float(np.mean(np.square(slopes)))
    # 200 draws: the mean square is known to ~10 %; the model within 25 %
    assert float(np.mean(predicted)) == pytest.approx(actual, rel=0.25)
    assert float(np.mean(naive)) < 0.2 * actual  # white errors from the residuals: far too small


@pytest.mark.slow
def test_contact_error_is_honest_under_wandering_position_noise(rng):
    # drops sampled at 20 kHz with velocimetry-like position errors: white
    # 0.05 um plus a wander of 0.2 um over 100 samples (5 ms); z_err as a
    # tracker states it (the white level times 3, no correlation). The
    # contact position's pulls: RMS inside the chi2_40 0.001-0.999 band.
    rate = 20_000.0
    pulls = []
    for _ in range(40):
        v0 = rng.uniform(80.0, 300.0)
        t = np.arange(-0.01, 0.08, 1.0 / rate) + rng.uniform(0.0, 1.0 / rate)
        depth, _ = impact_trajectory(np.clip(t, 0.0, None), v0, m=70.0, k=6e4, d1=3.0)
        z = np.where(t < 0.0, -v0 * t - 490.0 * t * t, -depth)
        noise = 5e-6 * rng.standard_normal(t.size) + ou_noise(rng, t.size, 2e-5, 100.0)
        impact = locate_impact(t, z + noise, z_err_cm=1.5e-5)
        pulls.append(impact.z_contact_cm / impact.z_contact_err_cm)
    from scipy.stats import chi2

    total = float(np.sum(np.square(pulls)))
    assert chi2.ppf(0.001, 40) < total < chi2.ppf(0.999, 40), np.round(pulls, 2)
