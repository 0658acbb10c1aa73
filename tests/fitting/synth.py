"""Seeded synthetic trials for fit tests and benchmarks (camera-like time sampling)."""

from __future__ import annotations

import math

import numpy as np

from fitting import MEDIA, PROJECTILES, impact_trajectory, predict_drag
from fitting._trajectory import time_to_stop


def synthetic_trial(rng, v0, *, m, k, d1, noise_cm_s, n_samples=1000, g=980.0, f0=0.0):
    """Exact depth and noisy speed at ``n_samples`` times uniform in (0, t_stop)."""
    t_stop = float(time_to_stop(v0, m=m, k=k, d1=d1, g=g, f0=f0))
    offset = rng.uniform(0.0, 1.0)
    t = (np.arange(n_samples) + offset) * t_stop / n_samples
    depth, speed = impact_trajectory(t, v0, m=m, k=k, d1=d1, g=g, f0=f0)
    return depth, speed + rng.normal(0.0, noise_cm_s, n_samples)


LIGHT = ("wood_ball", "delrin_ball", "ptfe_ball", "aluminum_cylinder_1p27x5p08cm")
DENSE = ("steel_ball_2p54cm", "tungsten_carbide_ball", "steel_ball_5p08cm", "steel_ball_0p635cm")


def random_case(rng):
    """(v0, m, k, d1, noise) drawn like the coverage study of issue 3."""
    names = LIGHT + DENSE
    projectile = PROJECTILES[names[rng.integers(len(names))]]
    medium = list(MEDIA.values())[rng.integers(len(MEDIA))]
    k, d1 = predict_drag(projectile, medium)
    v0 = rng.uniform(0.0, 400.0)
    noise = float(np.exp(rng.uniform(np.log(0.1), np.log(1.0))))
    return v0, projectile.mass_g, k, d1, noise


def ou_noise(rng, n, sigma, length):
    """Stationary exponentially correlated (AR(1)) noise: variance sigma^2, correlation
    length ``length`` [samples]."""
    phi = math.exp(-1.0 / length)
    out = np.empty(n)
    out[0] = sigma * rng.standard_normal()
    kicks = sigma * math.sqrt(1.0 - phi * phi) * rng.standard_normal(n)
    for i in range(1, n):
        out[i] = phi * out[i - 1] + kicks[i]
    return out


# --- tracks with a stated position-error covariance (fitting.TrackNoise) ---------------


def sample_track_noise(rng, model):
    """One draw of position errors [cm] from a ``fitting.TrackNoise`` (exactly its covariance).

    The white part per sample, each exponential part as a first-order
    recursion over the samples sorted by its coordinate (an exponential
    kernel on a line is a Markov process in that coordinate).
    """
    out = math.sqrt(model.white_scale) * model.err_cm * rng.standard_normal(model.size)
    index = np.arange(model.size, dtype=float)
    for var, length, axis in zip(model.corr_var, model.corr_length, model.corr_axis):
        coord = index if axis == "time" else model.position_cm
        order = np.argsort(coord, kind="stable")
        phi = np.exp(-np.diff(coord[order]) / length)
        kicks = rng.standard_normal(model.size) * math.sqrt(var)
        kicks[1:] *= np.sqrt(1.0 - phi * phi)
        part = np.empty(model.size)
        part[0] = kicks[0]
        for j in range(1, model.size):
            part[j] = phi[j - 1] * part[j - 1] + kicks[j]
        out[order] += part
    return out


STATED_PARTS = ((4e-9, 0.02), (1e-9, 9.0), (4e-8, 1e3))
"""Correlated parts (variance cm^2, length cm along the rod) of the stated-noise drops, like
velocimetry's error model on the demo's scenes: the print the map misses over a view, the warp
walk over the travel (``var = rate x travel``, ``length = 2 x travel``) and the origin (common to
the whole track); with a white error of 1e-4 cm (5 mpx at the demo's ~0.02 cm/px)."""


def stated_noise_drop(rng, v0, *, m, k, d1, white_cm=1e-4, parts=STATED_PARTS, rate_hz=20_000.0,
                      window=21, pre_contact=60, k_at_speed=None):
    """A drop whose track errors are drawn from a stated ``TrackNoise``, cut like the api's segment.

    The true track is free fall (from 5 ms before contact), the force law's
    penetration and rest; its errors are a draw of ``TrackNoise(1, white,
    z, parts)``. The contact is a known linear estimator: free fall with
    fixed g fitted to the ``pre_contact`` samples before the (known)
    contact time, evaluated there (so ``ContactNoise`` is exact and its
    weights sum to 1). Speeds are the cubic local polynomial on ``window``
    samples (velocimetry's filter), cut half a window after contact and
    before the stop. ``k_at_speed`` (a function of v0) replaces k for the
    truth (a speed-dependent k, for power tests).

    Returns a dict: trial (depth_cm, speed_cm_s, speed_err_cm_s,
    depth_err_cm, segment_noise) for :func:`fitting.fit_trials`, and the
    truth v0, k, d1.
    """
    from types import SimpleNamespace

    from fitting import TrackNoise, impact_trajectory, segment_noise
    from fitting._segment_noise import ContactNoise, _derivative_rows
    from fitting._trajectory import time_to_stop

    k_true = float(k if k_at_speed is None else k_at_speed(v0))
    t_stop = float(time_to_stop(v0, m=m, k=k_true, d1=d1))
    dt = 1.0 / rate_hz
    t = (np.arange(int(round(-0.005 * rate_hz)), int(round((t_stop + 0.004) * rate_hz)))
         + rng.uniform(0.0, 1.0)) * dt
    depth_true, _ = impact_trajectory(np.clip(t, 0.0, None), v0, m=m, k=k_true, d1=d1)
    z_true = np.where(t < 0.0, -v0 * t - 490.0 * t * t, -depth_true)
    err = np.full(t.size, white_cm)
    model = TrackNoise(1.0, err, z_true, tuple(v for v, _ in parts), tuple(ln for _, ln in parts),
                       ("position",) * len(parts))
    z = z_true + sample_track_noise(rng, model)
    first_after = int(np.searchsorted(t, 0.0))
    start = first_after - pre_contact
    pre = slice(start, first_after)
    design = np.column_stack([np.ones(pre_contact), t[pre]])
    weights = np.linalg.pinv(design)[0]  # intercept at t = 0 of (z + g t^2/2) = A + B t
    z_contact = float(weights @ (z[pre] + 490.0 * t[pre] ** 2))
    contact = ContactNoise(model, start, weights)
    cols = np.zeros((t.size, 1))
    cols[pre, 0] = weights
    depth_err = float(math.sqrt((cols.T @ model.times(cols))[0, 0]))
    idx = np.flatnonzero((t > (window // 2 + 1) * dt) & (t < t_stop - (window // 2 + 1) * dt))
    f_start, coef = _derivative_rows(t, 1.0 / err**2, idx, window, 3)
    speed = -np.einsum("nw,nw->n", coef, z[f_start[:, None] + np.arange(window)])
    speed_err = white_cm * np.sqrt(np.sum(coef * coef, axis=1))
    noise = segment_noise(SimpleNamespace(position_noise=contact), t, idx, window=window, order=3,
                          z_err_cm=err)
    trial = (z_contact - z[idx], speed, speed_err, depth_err, noise)
    return {"trial": trial, "v0": v0, "k": k_true, "d1": d1}
