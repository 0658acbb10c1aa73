"""fit_trial / fit_trials: known answers, model selection, consistency, coverage."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fitting import DragFit, JointDragFit, final_depth, fit_trial, fit_trials, speed_at_depth
from tests.fitting.synth import random_case, synthetic_trial

M, K, D1 = 70.5, 6.1e4, 8.08


@pytest.mark.parametrize(("v0", "m", "k", "d1"), [
    (200.0, M, K, D1), (0.0, M, K, D1), (400.0, 4.4, 1.5e4, 0.5), (50.0, 546.0, 2.4e5, 15.7),
])
def test_noise_free_data_give_back_the_parameters(v0, m, k, d1):
    depth = np.linspace(0.0, 0.97 * final_depth(v0, m=m, k=k, d1=d1), 300)
    speed = speed_at_depth(depth, v0, m=m, k=k, d1=d1)
    fit = fit_trial(depth, speed, m=m, speed_err_cm_s=0.1, model="inertial+friction")
    assert isinstance(fit, DragFit) and fit.success
    assert fit.k == pytest.approx(k, rel=1e-6)
    assert fit.d1 == pytest.approx(d1, rel=1e-6)
    assert fit.v0 == pytest.approx(v0, abs=1e-6 * max(v0, 1.0))
    assert fit.f0 == 0.0 and fit.chisqr < 1e-6
    # the model at the fitted parameters reproduces the data
    used = fit.used
    model = speed_at_depth(depth[used], fit.v0, m=m, k=fit.k, d1=fit.d1)
    np.testing.assert_allclose(model, speed[used], atol=1e-5)


@settings(max_examples=12)
@given(v0=st.floats(20.0, 400.0), log_k=st.floats(9.0, 12.0), d1=st.floats(0.5, 30.0))
def test_fit_of_simulation_recovers_parameters(v0, log_k, d1):
    k = math.exp(log_k)
    depth = np.linspace(0.0, 0.95 * final_depth(v0, m=M, k=k, d1=d1), 200)
    speed = speed_at_depth(depth, v0, m=M, k=k, d1=d1)
    fit = fit_trial(depth, speed, m=M, speed_err_cm_s=0.01, model="inertial+friction")
    assert fit.k == pytest.approx(k, rel=1e-5)
    assert fit.d1 == pytest.approx(d1, rel=1e-4)


def test_no_inertial_term_gives_infinite_d1_with_lower_bound():
    rng = np.random.default_rng(0)  # one seeded instance (c within 1 sigma of 0)
    depth, speed = synthetic_trial(rng, 150.0, m=M, k=K, d1=math.inf, noise_cm_s=0.5, n_samples=600)
    fit = fit_trial(depth, speed, m=M, speed_err_cm_s=0.5)
    assert fit.model == "friction" and fit.d1 == math.inf and not fit.identifiable
    assert set(fit.candidates) == {"friction", "inertial+friction"}
    assert 10.0 < fit.d1_lower < math.inf
    assert fit.interval("d1") == (fit.d1_lower, math.inf)
    assert fit.k == pytest.approx(K, rel=5 * fit.stderr["k"] / K)
    out = fit.to_dict()
    assert out["d1"] is None and out["model"] == "friction"
    json.dumps(out, allow_nan=False)


def test_estimated_errors_and_to_dict(rng):
    depth, speed = synthetic_trial(rng, 250.0, m=M, k=K, d1=D1, noise_cm_s=0.3, n_samples=800)
    fit = fit_trial(depth, speed, m=M)
    assert fit.speed_err_estimated and fit.model == "inertial+friction" and fit.identifiable
    assert abs(fit.k - K) < 4 * fit.stderr["k"] and abs(fit.d1 - D1) < 4 * fit.stderr["d1"]
    assert 0.8 < fit.redchi < 1.2
    out = json.loads(json.dumps(fit.to_dict(), allow_nan=False))
    assert set(out) >= {"k", "d1", "v0", "f0", "stderr", "covar", "chisqr", "redchi", "aic", "bic",
                        "model", "identifiable", "success", "message"}
    assert np.array(out["covar"]).shape == (3, 3) and out["var_names"] == ["ln_kappa", "c", "p0"]


def test_joint_fit_shares_parameters_and_tests_consistency(rng):
    trials = []
    for v0 in (50.0, 200.0, 380.0):
        depth, speed = synthetic_trial(rng, v0, m=M, k=K, d1=D1, noise_cm_s=0.5, n_samples=400)
        trials.append((depth, speed, 0.5))
    joint = fit_trials(trials, m=M)
    assert isinstance(joint, JointDragFit) and joint.model == "inertial+friction"
    assert abs(joint.k - K) < 4 * joint.stderr["k"] and abs(joint.d1 - D1) < 4 * joint.stderr["d1"]
    assert len(joint.v0) == 3 and len(joint.per_trial) == 3
    assert joint.consistent and joint.consistency_dof == 4
    assert joint.stderr["k"] < min(f.stderr["k"] for f in joint.per_trial)
    json.dumps(joint.to_dict(), allow_nan=False)


def test_joint_fit_flags_inconsistent_trials(rng):
    trials = [(*synthetic_trial(rng, v0, m=M, k=k, d1=D1, noise_cm_s=0.3, n_samples=400), None)
              for v0, k in ((100.0, 5e4), (300.0, 7e4))]
    joint = fit_trials(trials, m=M, model="inertial+friction")
    assert not joint.consistent and joint.consistency_pvalue < 1e-6


def test_joint_fit_includes_f0_only_when_bic_prefers_it(rng):
    f0 = 0.3 * M * 980.0
    trials = [(*synthetic_trial(rng, v0, m=M, k=K, d1=D1, noise_cm_s=0.3, n_samples=400, f0=f0), 0.3)
              for v0 in (60.0, 200.0, 350.0)]
    joint = fit_trials(trials, m=M)
    assert joint.model == "inertial+friction+f0"
    assert abs(joint.f0 - f0) < 4 * joint.stderr["f0"]


def test_joint_of_one_trial_equals_fit_trial(rng):
    depth, speed = synthetic_trial(rng, 220.0, m=M, k=K, d1=D1, noise_cm_s=0.4, n_samples=400)
    single = fit_trial(depth, speed, m=M, speed_err_cm_s=0.4)
    joint = fit_trials([(depth, speed, 0.4)], m=M)
    assert joint.model == single.model
    assert joint.k == pytest.approx(single.k, rel=1e-9)
    assert joint.d1 == pytest.approx(single.d1, rel=1e-9)
    assert joint.v0[0] == pytest.approx(single.v0, rel=1e-9)
    assert joint.consistency_dof == 0 and joint.consistent


@pytest.mark.slow
def test_uncertainty_coverage_is_honest():
    """1-sigma intervals of k and d1 cover the truth 68% (binomial 3-sigma tolerance).

    120 seeded trials (speed noise 0.1-1 cm/s, v0 0-400 cm/s, light and
    dense projectiles, 400 samples): 3 sigma of a binomial proportion at
    p = 0.683 is 0.128. The benchmark runs >= 300 trials.
    """
    rng = np.random.default_rng(20261213)
    n, hit_k, hit_d1 = 120, 0, 0
    for _ in range(n):
        v0, m, k, d1, noise = random_case(rng)
        depth, speed = synthetic_trial(rng, v0, m=m, k=k, d1=d1, noise_cm_s=noise, n_samples=400)
        fit = fit_trial(depth, speed, m=m, speed_err_cm_s=noise, model="inertial+friction")
        lo, hi = fit.interval("k")
        hit_k += lo <= k <= hi
        lo, hi = fit.interval("d1")
        hit_d1 += lo <= d1 <= hi
    tolerance = 3 * math.sqrt(0.683 * 0.317 / n)
    assert abs(hit_k / n - 0.683) <= tolerance
    assert abs(hit_d1 / n - 0.683) <= tolerance


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    (dict(depth_cm=np.ones(3), speed_cm_s=np.ones(3)), ValueError, "at least 5 samples"),
    (dict(depth_cm=np.ones(6), speed_cm_s=np.ones(5)), ValueError, "1-d of equal length"),
    (dict(depth_cm=np.r_[np.ones(5), np.nan], speed_cm_s=np.ones(6)), ValueError, "`depth_cm` must not contain NaN"),
    (dict(depth_cm=np.ones(6), speed_cm_s=np.ones(6), m=-1.0), ValueError, "`m` must be > 0"),
    (dict(depth_cm=np.ones(6), speed_cm_s=np.ones(6), speed_err_cm_s=0.0), ValueError, "`speed_err_cm_s` must be > 0"),
    (dict(depth_cm=np.ones(6), speed_cm_s=np.ones(6), model="inertial+friction+f0"), ValueError, "cannot include f0"),
    (dict(depth_cm=np.ones(6), speed_cm_s=np.ones(6), model="quadratic"), ValueError, "`model` must be one of"),
])
def test_bad_input(kwargs, error, match):
    kwargs.setdefault("m", 1.0)
    with pytest.raises(error, match=match):
        fit_trial(kwargs.pop("depth_cm"), kwargs.pop("speed_cm_s"), **kwargs)


def test_bad_joint_input():
    with pytest.raises(ValueError, match="at least one trial"):
        fit_trials([], m=1.0)
    with pytest.raises(ValueError, match="of trial 1"):
        fit_trials([(np.arange(6.0), np.ones(6), None), (np.arange(3.0), np.ones(3), None)], m=1.0)
    with pytest.raises(ValueError, match="cannot include f0"):
        fit_trials([(np.arange(6.0), np.ones(6), None)], m=1.0, model="friction+f0")


def test_integrated_autocorrelation_time_known_answers(rng):
    from fitting._fit import integrated_autocorrelation

    white = rng.normal(size=20000)
    assert integrated_autocorrelation(white) == pytest.approx(1.0, abs=0.1)
    window = 15  # moving average of 15 white samples: tau = 15
    smooth = np.convolve(rng.normal(size=20000 + window), np.ones(window) / window, mode="valid")
    assert integrated_autocorrelation(smooth) == pytest.approx(window, rel=0.15)


def test_correlated_speed_noise_inflates_the_errors(rng):
    """Smoothed (velocimetry-like) noise: errors grow by ~sqrt(tau) and stay honest."""
    window, noise = 25, 0.5
    depth, exact = synthetic_trial(rng, 250.0, m=M, k=K, d1=D1, noise_cm_s=0.0, n_samples=3000)
    kernel = np.ones(window) / math.sqrt(window)
    correlated = np.convolve(rng.normal(0, noise, 3000 + window - 1), kernel, mode="valid")
    fit = fit_trial(depth, exact + correlated, m=M, speed_err_cm_s=noise)
    white = fit_trial(depth, exact + rng.normal(0, noise, 3000), m=M, speed_err_cm_s=noise)
    assert white.noise_inflation == 1.0
    assert fit.autocorrelation_time > 10 and fit.noise_inflation > 10
    assert fit.stderr["k"] > 3 * white.stderr["k"]
    assert abs(fit.k - K) < 3 * fit.stderr["k"] and abs(fit.d1 - D1) < 3 * fit.stderr["d1"]


def test_no_motion_raises():
    depth = np.linspace(0.0, 1.0, 50)
    with pytest.raises(ValueError, match="`speed_cm_s` has 0 samples above 5 speed errors"):
        fit_trial(depth, np.zeros(50), m=70.0, speed_err_cm_s=0.5)
    with pytest.raises(ValueError, match="`speed_cm_s` of trial 0 has 0 samples"):
        fit_trials([(depth, np.zeros(50), 0.5)], m=70.0)


WOOD_M, WOOD_K, WOOD_D1 = 8.15, 20759.0, 0.9344  # the wood ball in glass beads (demo)


def _wood_like_trials(seed):
    """Three drops of the demo's wood ball whose slowest trial has a 0.4% larger d1.

    That is the demo's situation (through the camera, the 3 cm drop's d1 came
    out 5 of its errors above the others'): per-trial k agree, d1 do not.
    """
    rng = np.random.default_rng(seed)
    trials = []
    for v0, d1, noise in ((76.7, WOOD_D1 * 1.004, 0.4), (171.5, WOOD_D1, 0.8), (313.0, WOOD_D1, 1.6)):
        depth, speed = synthetic_trial(rng, v0, m=WOOD_M, k=WOOD_K, d1=d1, noise_cm_s=noise,
                                       n_samples=900)
        trials.append((depth, speed, noise))
    return trials


def _weighted_spread(values, errors):
    """Weighted mean and its error scaled by the Birge ratio (when > 1)."""
    w = 1.0 / np.asarray(errors) ** 2
    mean = float(np.sum(w * values) / np.sum(w))
    chi2 = float(np.sum(w * (np.asarray(values) - mean) ** 2))
    return mean, float(np.sum(w) ** -0.5 * max(1.0, math.sqrt(chi2 / (len(values) - 1))))


@pytest.mark.slow  # statistical: five seeded campaigns
@pytest.mark.parametrize("seed", range(5))
def test_joint_k_lies_within_the_per_trial_spread(seed):
    """Issue 15.4: the joint k is not pulled outside its parts by an unphysical f0.

    A free f0 is, across trials, a d1 that drifts with impact speed and is
    anti-correlated with k (~ -0.9); "auto" used to pick f0 < 0 here and move
    k 3-8 weighted-mean errors above every per-trial k (the demo's wood ball:
    +4.6 sigma from the truth). f0 must be a stopping force (> 0) to be chosen.
    """
    trials = _wood_like_trials(seed)
    joint = fit_trials(trials, m=WOOD_M)
    assert joint.f0 >= 0.0 and joint.model == "inertial+friction"
    mean, spread = _weighted_spread([f.k for f in joint.per_trial],
                                    [f.stderr["k"] for f in joint.per_trial])
    assert abs(joint.k - mean) <= 3.5 * spread
    # the mechanism: the same data with f0 forced in give f0 < 0 and a k far above its parts
    forced = fit_trials(trials, m=WOOD_M, model="inertial+friction+f0")
    assert forced.f0 < 0.0 and forced.k - mean > 2.5 * spread


def test_rescaled_noise_free_data_scale_v0_by_exactly_the_factor():
    """Lengths x (1 + eps): v0 x (1 + eps) (the contact speed is a length rate), d1 ~ x (1 + eps)."""
    depth = np.linspace(0.0, 0.97 * final_depth(200.0, m=M, k=K, d1=D1), 300)
    speed = speed_at_depth(depth, 200.0, m=M, k=K, d1=D1)
    base = fit_trial(depth, speed, m=M, speed_err_cm_s=0.5, model="inertial+friction")
    for factor in (1.001, 0.999):
        scaled = fit_trial(depth * factor, speed * factor, m=M, speed_err_cm_s=0.5 * factor,
                           model="inertial+friction")
        assert scaled.v0 == pytest.approx(factor * base.v0, rel=1e-6)
        assert scaled.d1 / base.d1 - 1 == pytest.approx(1.2 * (factor - 1), rel=0.05)


def test_scale_error_adds_the_refit_variance(rng):
    """stderr^2 grows by (d theta / d lambda)^2 scale_rel_err^2, the slope from explicit re-fits."""
    depth, speed = synthetic_trial(rng, 250.0, m=M, k=K, d1=D1, noise_cm_s=0.3, n_samples=800)
    base = fit_trial(depth, speed, m=M, speed_err_cm_s=0.3, model="inertial+friction")
    scale = 2e-3
    wide = fit_trial(depth, speed, m=M, speed_err_cm_s=0.3, model="inertial+friction",
                     scale_rel_err=scale)
    assert (wide.k, wide.d1, wide.v0) == (base.k, base.d1, base.v0)  # estimates unchanged
    h = 1e-3
    up = fit_trial(depth * (1 + h), speed * (1 + h), m=M, speed_err_cm_s=0.3 * (1 + h),
                   model="inertial+friction")
    down = fit_trial(depth * (1 - h), speed * (1 - h), m=M, speed_err_cm_s=0.3 * (1 - h),
                     model="inertial+friction")
    for name in ("v0", "k", "d1"):
        slope = (getattr(up, name) - getattr(down, name)) / (2 * h)
        added = wide.stderr[name] ** 2 - base.stderr[name] ** 2
        assert added == pytest.approx((slope * scale) ** 2, rel=0.02, abs=1e-6 * base.stderr[name] ** 2)
    assert math.sqrt(wide.stderr["v0"] ** 2 - base.stderr["v0"] ** 2) == pytest.approx(
        scale * base.v0, rel=0.01)


def test_joint_fit_takes_one_scale_error_per_trial(rng):
    trials = [(*synthetic_trial(rng, v0, m=M, k=K, d1=D1, noise_cm_s=0.3, n_samples=400), 0.3)
              for v0 in (100.0, 300.0)]
    plain = fit_trials(trials, m=M, model="inertial+friction")
    both = fit_trials(trials, m=M, model="inertial+friction", scale_rel_err=[0.0, 3e-3])
    assert both.k == plain.k and both.v0 == plain.v0
    # trial 1's scale moves the shared d1, which reaches trial 0's v0 only through the sharing
    assert both.stderr["v0"][1] > 2 * plain.stderr["v0"][1]
    assert (both.stderr["v0"][0] - plain.stderr["v0"][0]) < (both.stderr["v0"][1] - plain.stderr["v0"][1])
    assert both.stderr["d1"] > plain.stderr["d1"]
    assert both.per_trial[0].stderr == plain.per_trial[0].stderr
    assert both.per_trial[1].stderr["v0"] == pytest.approx(
        math.hypot(plain.per_trial[1].stderr["v0"], 3e-3 * plain.per_trial[1].v0), rel=0.02)
    with pytest.raises(ValueError, match=r"one value or one per trial \(2\), got 3"):
        fit_trials(trials, m=M, scale_rel_err=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"`scale_rel_err\[1\]` must be in \[0, 0.5\)"):
        fit_trials(trials, m=M, scale_rel_err=[0.0, -1e-3])
    with pytest.raises(ValueError, match=r"`scale_rel_err` must be in \[0, 0.5\)"):
        fit_trial(*trials[0][:2], m=M, scale_rel_err=0.7)
