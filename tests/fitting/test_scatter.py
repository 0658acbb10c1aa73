"""scattered_drag: seeded lognormal truth about the scaling laws (issue 15.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fitting import (
    D1_SCATTER, K_SCATTER, MEDIA, PROJECTILES, predict_drag, scaling_exponents, scaling_record,
    scattered_drag,
)

PAIRS = [(p, "glass_beads") for p in PROJECTILES] + [("steel_ball_2p54cm", m) for m in MEDIA
                                                   if m != "glass_beads"]


def test_median_on_the_law_and_the_documented_spread():
    """ln(k/k_law) ~ N(0, 0.10^2), ln(d1/d1_law) ~ N(0, 0.15^2) over 4,000 seeded draws."""
    draws = [scattered_drag("wood_ball", "glass_beads", seed=s) for s in range(4000)]
    log_k = np.log([d.k_factor for d in draws])
    log_d1 = np.log([d.d1_factor for d in draws])
    n = len(draws)
    for values, sigma in ((log_k, K_SCATTER), (log_d1, D1_SCATTER)):
        assert abs(values.mean()) < 4 * sigma / math.sqrt(n)
        assert abs(values.std() / sigma - 1) < 4 / math.sqrt(2 * n)
    assert abs(np.corrcoef(log_k, log_d1)[0, 1]) < 4 / math.sqrt(n)  # independent
    k_law, d1_law = predict_drag("wood_ball", "glass_beads")
    assert draws[0].k == pytest.approx(k_law * draws[0].k_factor, rel=1e-15)
    assert draws[0].d1 == pytest.approx(d1_law * draws[0].d1_factor, rel=1e-15)


def test_a_pair_draw_does_not_depend_on_the_others():
    forward = [scattered_drag(p, m, seed=7) for p, m in PAIRS]
    backward = [scattered_drag(p, m, seed=7) for p, m in reversed(PAIRS)][::-1]
    assert forward == backward
    assert len({d.k_factor for d in forward}) == len(PAIRS)  # different pairs, different draws
    assert scattered_drag("wood_ball", "rice", seed=8) != scattered_drag("wood_ball", "rice", seed=7)


def test_zero_scatter_is_the_law():
    truth = scattered_drag(PROJECTILES["ptfe_ball"], MEDIA["sugar"], seed=3, k_scatter=0.0,
                           d1_scatter=0.0)
    assert (truth.k, truth.d1) == predict_drag("ptfe_ball", "sugar")


@pytest.mark.slow
def test_exponents_fitted_on_scattered_truth_cover_the_laws():
    """Over 60 seeded campaigns, the exponents' 1-sigma intervals cover the laws' ~68%.

    Records carry the true scatter as their error (k_err = K_SCATTER k), as a
    campaign's error would once the scatter dominates the fit errors.
    """
    n, hits = 60, np.zeros(4)
    truths = (1.0, -1.0, -0.5, 1.0)
    for seed in range(n):
        records = []
        for p, m in PAIRS:
            t = scattered_drag(p, m, seed=seed)
            records.append(scaling_record(p, m, k=t.k, d1=t.d1, k_err=K_SCATTER * t.k,
                                          d1_err=D1_SCATTER * t.d1))
        fit = scaling_exponents(records)
        for i, (name, truth) in enumerate(zip(("d1_rho_exponent", "d1_mu_exponent", "k_rho_exponent",
                                               "k_mu_exponent"), truths)):
            hits[i] += abs(getattr(fit, name) - truth) <= fit.stderr[name]
    tolerance = 3 * math.sqrt(0.683 * 0.317 / n)
    assert np.all(np.abs(hits / n - 0.683) <= tolerance), hits / n


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    (dict(seed=-1), ValueError, "`seed` must be a non-negative integer"),
    (dict(seed=1.5), ValueError, "`seed` must be a non-negative integer"),
    (dict(seed=0, k_scatter=-0.1), ValueError, r"`k_scatter` must be in \[0, 2\]"),
    (dict(seed=0, d1_scatter=math.nan), ValueError, r"`d1_scatter` must be in \[0, 2\]"),
    (dict(seed=0, k_scatter="big"), TypeError, "`k_scatter` must be a real number"),
])
def test_bad_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        scattered_drag("wood_ball", "glass_beads", **kwargs)
