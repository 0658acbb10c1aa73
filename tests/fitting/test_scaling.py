"""Power-law scaling fits recover the paper's exponents from predict_drag data."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fitting import MEDIA, PROJECTILES, predict_drag, scaling_exponents, scaling_record


def _records(rng=None, noise=0.0):
    records = []
    for p in PROJECTILES:
        for med in MEDIA:
            k, d1 = predict_drag(p, med)
            if rng is not None:
                k *= np.exp(rng.normal(0, noise))
                d1 *= np.exp(rng.normal(0, noise))
            records.append(scaling_record(p, med, k=k, d1=d1,
                                          k_err=noise * k if noise else None,
                                          d1_err=noise * d1 if noise else None))
    return records


def test_exact_exponents_from_the_scaling_laws():
    fit = scaling_exponents(_records())
    assert fit.d1_rho_exponent == pytest.approx(1.0, abs=1e-10)
    assert fit.d1_mu_exponent == pytest.approx(-1.0, abs=1e-10)
    assert fit.k_rho_exponent == pytest.approx(-0.5, abs=1e-10)
    assert fit.k_mu_exponent == pytest.approx(1.0, abs=1e-10)
    assert fit.d1_prefactor == pytest.approx(0.25, rel=1e-10)
    assert fit.k_prefactor == pytest.approx(12.0, rel=1e-10)
    assert fit.d1_ndata == fit.k_ndata == len(PROJECTILES) * len(MEDIA)
    json.dumps(fit.to_dict(), allow_nan=False)


def test_noisy_exponents_within_errors(rng):
    fit = scaling_exponents(_records(rng, 0.05))
    for name, truth in (("d1_rho_exponent", 1.0), ("d1_mu_exponent", -1.0),
                        ("k_rho_exponent", -0.5), ("k_mu_exponent", 1.0)):
        assert abs(getattr(fit, name) - truth) < 4 * fit.stderr[name]
    assert 0.5 < fit.k_redchi < 1.6


def test_single_medium_warns_and_skips_infinite_d1():
    records = [r for r in _records() if r["mu"] == MEDIA["glass_beads"].mu]
    records[0] = dict(records[0], d1=float("inf"))
    with pytest.warns(UserWarning, match="mu exponent is not determined"):
        fit = scaling_exponents(records)
    assert np.isnan(fit.k_mu_exponent) and fit.k_rho_exponent == pytest.approx(-0.5)
    assert fit.d1_ndata == len(records) - 1


def test_bad_records():
    with pytest.raises(ValueError, match="at least one record"):
        scaling_exponents([])
    with pytest.raises(ValueError, match="record 0 of `records` lacks `d1`"):
        scaling_exponents([{"k": 1.0}])
    rec = _records()[0]
    with pytest.raises(ValueError, match="`k` of record 0 must be finite and > 0"):
        scaling_exponents([dict(rec, k=-1.0)])
