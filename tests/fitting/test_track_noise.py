"""A track's stated error model (TrackNoise) and locate_impact(noise_model=...).

Known answers: the exponential kernel's recursion equals the dense matrix
product (positions unsorted, repeated, spread over 1e5 lengths); the model's
covariance equals the dense one it describes; white noise gives the plain
least-squares covariance; and over seeded drops whose position errors follow
the rod's position (as velocimetry's do), a fit's covariance under the
stated model matches the actual scatter (a seeded Monte Carlo), and
locate_impact's contact error is that covariance through its response.
Without a stated model locate_impact is unchanged (the residual fit).
"""

from __future__ import annotations

import numpy as np
import pytest

from fitting import TrackNoise, impact_trajectory, locate_impact
from fitting._fit_core import CorrelatedNoise, correlated_covariance
from fitting._track_noise import exp_kernel_times


def _dense(coord, length):
    return np.exp(-np.abs(coord[:, None] - coord[None, :]) / length)


@pytest.mark.parametrize("length", [1e-3, 0.7, 40.0, 1e5])
def test_exp_kernel_recursion_is_the_dense_product(rng, length):
    # a falling track that comes to rest: repeated and near-repeated positions, unsorted at rest
    coord = np.concatenate([np.cumsum(rng.exponential(1.0, 600)), 600.0 + 1e-4 * rng.standard_normal(200)])
    x = rng.standard_normal((coord.size, 3))
    dense = _dense(coord, length) @ x
    assert np.allclose(exp_kernel_times(coord, length, x), dense, rtol=0, atol=1e-10 * np.abs(dense).max())
    assert np.allclose(exp_kernel_times(coord, length, x[:, 0]), dense[:, 0], atol=1e-10 * np.abs(dense).max())


def test_track_noise_times_is_its_dense_covariance(rng):
    n = 300
    err = rng.uniform(1e-5, 3e-5, n)
    pos = -np.cumsum(rng.uniform(0.0, 2e-3, n))
    model = TrackNoise(0.8, err, pos, (2e-10, 5e-11), (7.0, 0.05), ("time", "position"))
    index = np.arange(n, dtype=float)
    sigma = (np.diag(0.8 * err**2) + 2e-10 * _dense(index, 7.0) + 5e-11 * _dense(pos, 0.05))
    x = rng.standard_normal((120, 2))
    assert np.allclose(model.times(x, 100), sigma[100:220, 100:220] @ x, rtol=1e-10, atol=0)
    with pytest.raises(ValueError, match="outside the model's 300 samples"):
        model.times(x, 250)


def test_white_track_noise_gives_the_plain_covariance(rng):
    jac = rng.standard_normal((200, 3))
    err = np.full(200, 0.5)
    cov = correlated_covariance(jac, 1.0 / err, TrackNoise(1.0, err, np.zeros(200)))
    assert np.allclose(cov, np.linalg.inv(jac.T @ jac), rtol=1e-10)
    # the stationary model through the same interface
    assert np.allclose(cov, correlated_covariance(jac, 1.0 / err, CorrelatedNoise(0.25, (), ())), rtol=1e-10)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"white_scale": -1.0}, "`white_scale` must be finite and >= 0"),
    ({"position_cm": np.zeros(3)}, "must be 1-d of equal length"),
    ({"corr_var": (1.0,), "corr_length": (), "corr_axis": ()}, "must have equal lengths"),
    ({"corr_var": (1.0,), "corr_length": (0.0,), "corr_axis": ("time",)}, "`corr_length` must be finite and > 0"),
    ({"corr_var": (1.0,), "corr_length": (1.0,), "corr_axis": ("space",)}, "'time' or 'position'"),
])
def test_track_noise_checks_its_arguments(kwargs, message):
    args = {"white_scale": 1.0, "err_cm": np.ones(4), "position_cm": np.zeros(4), **kwargs}
    with pytest.raises(ValueError, match=message):
        TrackNoise(**args)


def _position_noise(rng, z, var, length):
    """A draw of noise with covariance var exp(-|z_i - z_j| / length) (exact, by sorting)."""
    order = np.argsort(z)
    zs = z[order]
    out = np.empty(z.size)
    phi = np.exp(-np.diff(zs) / length)
    value = np.sqrt(var) * rng.standard_normal()
    out[order[0]] = value
    kicks = rng.standard_normal(z.size - 1) * np.sqrt(var * (1.0 - phi**2))
    for i in range(1, z.size):
        value = phi[i - 1] * value + kicks[i - 1]
        out[order[i]] = value
    return out


def _drop(rng, v0, rate=20_000.0):
    t = np.arange(-0.01, 0.05, 1.0 / rate) + rng.uniform(0.0, 1.0 / rate)
    depth, _ = impact_trajectory(np.clip(t, 0.0, None), v0, m=70.0, k=6e4, d1=3.0)
    return t, np.where(t < 0.0, -v0 * t - 490.0 * t * t, -depth)


def test_stated_covariance_predicts_the_scatter_of_a_fit(rng):
    # a quadratic in time fitted to a rod that falls and comes to rest, with errors that follow
    # the rod's position (velocimetry's print errors: shared by the whole rest) plus white
    # noise: over 300 seeded draws the sandwich covariance under the stated model matches the
    # parameters' mean squares (each known to ~8 %; within 20 %)
    n = 400
    t = np.linspace(0.0, 1.0, n)
    z = -np.minimum(t, 0.7) ** 2                       # cm: at rest from t = 0.7
    err = np.full(n, 1e-3)
    var, length = (3e-3) ** 2, 0.05
    model = TrackNoise(1.0, err, z, (var,), (length,), ("position",))
    jac = np.column_stack([np.ones(n), t, t * t]) / err[:, None]
    predicted = correlated_covariance(jac, 1.0 / err, model)
    draws = []
    for _ in range(300):
        noise = 1e-3 * rng.standard_normal(n) + _position_noise(rng, z, var, length)
        coef, *_ = np.linalg.lstsq(jac, noise / err, rcond=None)
        draws.append(coef)
    actual = np.mean(np.square(draws), axis=0)
    assert np.diag(predicted) == pytest.approx(actual, rel=0.2)
    white = correlated_covariance(jac, 1.0 / err, TrackNoise(1.0, err, z))
    assert np.all(np.diag(white) < 0.5 * actual)  # the white part alone: far too small


def test_locate_impact_uses_the_stated_model(rng):
    # the contact's error is the stated covariance through its response: var = a' Sigma a
    t, z = _drop(rng, 150.0, rate=10_000.0)
    err = np.full(t.size, 5e-6)
    model = TrackNoise(1.0, err, z, ((1e-5) ** 2,), (0.05,), ("position",))
    impact = locate_impact(t, z + 5e-6 * rng.standard_normal(t.size), z_err_cm=err, noise_model=model)
    contact = impact.position_noise
    assert contact.model is model
    a = contact.weights
    variance = a @ model.times(a, contact.start)
    assert impact.z_contact_err_cm == pytest.approx(np.sqrt(variance), rel=1e-6)


def test_without_a_stated_model_the_residual_fit_is_used(rng):
    t, z = _drop(rng, 150.0)
    z = z + 1e-5 * rng.standard_normal(t.size)
    impact = locate_impact(t, z, z_err_cm=1e-5)
    assert isinstance(impact.position_noise.model, CorrelatedNoise)
    with pytest.raises(ValueError, match="`noise_model` describes 3 samples"):
        locate_impact(t, z, z_err_cm=1e-5, noise_model=TrackNoise(1.0, np.ones(3), np.zeros(3)))
    with pytest.raises(TypeError, match="`noise_model` must be a fitting.TrackNoise"):
        locate_impact(t, z, z_err_cm=1e-5, noise_model=CorrelatedNoise(1.0, (), ()))
