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
