"""The depth-origin nuisance offset (``depth_err_cm``) and per-trial noise scales."""

from __future__ import annotations

import numpy as np
import pytest

from fitting import final_depth, fit_trial, fit_trials, speed_at_depth

M, K, D1 = 70.0, 6e4, 8.0


def _trial(rng, v0, offset_cm, noise=0.2, n=200):
    s = np.linspace(0.0, 0.9 * final_depth(v0, m=M, k=K, d1=D1), n)
    u = speed_at_depth(s, v0, m=M, k=K, d1=D1) + noise * rng.standard_normal(n)
    return s + offset_cm, u  # measured depth with a wrong origin


@pytest.mark.slow
def test_depth_offset_prior_makes_k_and_d1_errors_honest(rng):
    # origins wrong by N(0, 0.02 cm): with depth_err_cm the (ln k, c) pulls
    # have mean square ~1 (chi2_60 0.999 quantile / 60 = 1.7); a 10x smaller
    # stated error (ignoring most of it) gives pulls far too large
    sigma = 2e-2
    honest, ignored = [], []
    for _ in range(30):
        s, u = _trial(rng, 200.0, sigma * rng.standard_normal())
        for store, err in ((honest, sigma), (ignored, sigma / 10)):
            fit = fit_trial(s, u, m=M, speed_err_cm_s=0.2, depth_err_cm=err,
                            model="inertial+friction")
            store += [(fit.k - K) / fit.stderr["k"], (fit.c - 1 / D1) / fit.stderr["c"]]
    assert np.mean(np.square(honest)) < 1.7
    assert np.mean(np.square(honest)) > 0.5
    assert np.mean(np.square(ignored)) > 2.0


def test_joint_of_one_trial_with_depth_error_equals_fit_trial(rng):
    s, u = _trial(rng, 150.0, 2e-3)
    single = fit_trial(s, u, m=M, speed_err_cm_s=0.2, depth_err_cm=3e-3, model="inertial+friction")
    joint = fit_trials([(s, u, 0.2, 3e-3)], m=M, model="inertial+friction")
    assert np.isclose(joint.k, single.k, rtol=1e-8) and np.isclose(joint.c, single.c, rtol=1e-6)
    assert np.isclose(joint.stderr["k"], single.stderr["k"], rtol=1e-6)
    assert single.var_names[-1] == "delta0"


def test_joint_weights_each_trial_by_its_own_noise(rng):
    # one trial 20x noisier with understated errors: it must not make the
    # exact-model joint fit inconsistent
    trials = []
    for v0, noise in ((100.0, 0.1), (200.0, 2.0), (300.0, 0.1)):
        s, u = _trial(rng, v0, 0.0, noise=noise)
        trials.append((s, u, 0.1, None))
    joint = fit_trials([t[:3] for t in trials], m=M, model="inertial+friction")
    assert joint.consistency_pvalue > 0.01
    assert abs(joint.k - K) < 4 * joint.stderr["k"]


def test_bad_depth_error_raises(rng):
    s, u = _trial(rng, 150.0, 0.0)
    with pytest.raises(ValueError, match="depth_err_cm"):
        fit_trial(s, u, m=M, depth_err_cm=-1.0)
