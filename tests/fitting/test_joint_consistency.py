"""The joint consistency test (fit_trials -> consistency_pvalue) under the trials' stated noise.

Groups of three seeded drops (3, 15 and 50 cm free falls of the steel 2.54 cm
ball into glass beads) whose track errors are drawn from a stated
``TrackNoise`` and whose speeds are velocimetry's cubic filter
(tests/fitting/synth.py: stated_noise_drop), fitted as the api fits them
(each trial with its contact error and its ``SegmentNoise``). Under the
null (one k, d1) the p-values are uniform; a k that changes with the
impact speed by a few of its per-trial errors is found. Before the score
statistic, the likelihood ratio on the inflation scale averaged 0.18 for 4
degrees of freedom on these groups (200 groups: p mean 0.995, none below
0.05) and found the change below in 0 of 40 groups.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from fitting import fit_trials
from tests.fitting.synth import stated_noise_drop

M, K, D1 = 70.51408031695803, 61056.0, 8.0835
SPEEDS = (76.68, 171.46, 313.05)


def _group(rng, k_at_speed=None):
    drops = [stated_noise_drop(rng, v0, m=M, k=K, d1=D1, k_at_speed=k_at_speed) for v0 in SPEEDS]
    return fit_trials([d["trial"] for d in drops], m=M, model="inertial+friction")


@pytest.mark.slow
def test_pvalues_are_uniform_under_the_null(rng):
    # 120 groups from one (k, d1): KS against uniform p > 0.01, mean within 0.5 +- 0.08
    # (3 standard errors of 120 uniforms: 0.026 each), the fraction below 0.05 within
    # 0.01-0.12 (binomial 120 x 0.05: 6 +- 2.4); the old statistic (mean p 0.995) fails
    # every one of these
    fits = [_group(rng) for _ in range(120)]
    p = np.array([f.consistency_pvalue for f in fits])
    assert {f.consistency_dof for f in fits} == {4}
    assert stats.kstest(p, "uniform").pvalue > 0.01, np.sort(p)
    assert abs(p.mean() - 0.5) < 0.08, p.mean()
    assert 0.01 <= np.mean(p < 0.05) <= 0.12, np.mean(p < 0.05)
    statistic = np.array([f.consistency_chisqr for f in fits])
    assert abs(statistic.mean() - 4.0) < 3.0 * np.sqrt(8.0 / statistic.size)  # chi2_4: mean 4, var 8


@pytest.mark.slow
def test_a_speed_dependent_k_is_found(rng):
    # k rising with the impact speed by 3e-4 per 171 cm/s (0.041% from the 3 cm drop to the
    # 50 cm one, about 3 of each trial's k errors): p < 0.05 in at least 80% of 40 groups
    # (measured 39 of 40; the old statistic 0 of 40)
    def k_at_speed(v0):
        return K * (1.0 + 3e-4 * (v0 - SPEEDS[1]) / SPEEDS[1])

    fits = [_group(rng, k_at_speed) for _ in range(40)]
    change = k_at_speed(SPEEDS[2]) - k_at_speed(SPEEDS[0])
    per_trial_err = np.median([trial.stderr["k"] for f in fits for trial in f.per_trial])
    assert 2.0 < change / per_trial_err < 5.0  # the stated amount, in per-trial errors
    p = np.array([f.consistency_pvalue for f in fits])
    assert np.mean(p < 0.05) >= 0.8, np.sort(p)
    assert not any(f.consistent for f in fits if f.consistency_pvalue < 0.05)


def test_groups_without_a_stated_noise_keep_the_likelihood_ratio(rng):
    # trials without segment_noise (white speeds of given errors): the statistic is the
    # likelihood ratio chi2(shared) - sum chi2(per trial) over the per-trial fits' noise
    # inflation, unchanged
    drops = [stated_noise_drop(rng, v0, m=M, k=K, d1=D1, parts=()) for v0 in SPEEDS]
    joint = fit_trials([d["trial"][:3] for d in drops], m=M, model="inertial+friction")
    chi_sum = sum(f.chisqr for f in joint.per_trial)
    scale = np.average([f.noise_inflation for f in joint.per_trial], weights=[f.ndata for f in joint.per_trial])
    assert joint.consistency_chisqr == pytest.approx(max(joint.chisqr - chi_sum, 0.0) / scale, rel=1e-9)
    assert joint.consistency_dof == 4
