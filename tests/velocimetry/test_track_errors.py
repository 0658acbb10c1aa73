"""Track.error_model: the track's stated position-error covariance.

The rod-map estimator states it (``track(state_error_model=True)``, the
default; None with ``state_error_model=False``): a white part per frame plus slow parts
correlated along the rod (the print the map does not hold and the map's own
noise over half the view, the warp correction's walk in this short view, the unidentified peak
locking, the origin). Checked against the truth on the demo's 64x16 px
drops (acquisition's synthetic camera, bench_fitting table 5's scenes): the
mean square difference of two frames' errors by the distance the rod moved
between them, and z_err's honesty. The record checks its arguments and is
JSON-safe.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.velocimetry.demo_drops import track_demo_drop
from velocimetry import ErrorModel, track


def test_a_track_states_its_error_model_unless_told_not_to():
    d = 0.05 * np.arange(40) ** 2 / 40
    x = np.arange(256)[None, :, None] - d[:, None, None]
    frames = np.broadcast_to(100 + 60 * np.cos(2 * np.pi * x / 7.3), (40, 256, 4))
    plain = track(frames, frame_interval_s=1e-4, cm_per_px=0.01, state_error_model=False)
    assert plain.error_model is None and plain.to_dict()["error_model"] is None
    result = track(frames, frame_interval_s=1e-4, cm_per_px=0.01)  # the default states it
    assert result.quality["map_knots_per_px"] == plain.quality["map_knots_per_px"] == 1  # a 40-frame creep
    np.testing.assert_array_equal(result.z_cm, plain.z_cm)
    np.testing.assert_array_equal(result.z_err_cm, plain.z_err_cm)
    model = result.error_model
    assert isinstance(model, ErrorModel)
    assert model.white_err_cm.shape == result.z_cm.shape
    ok = result.valid
    assert np.all(model.white_err_cm[ok] <= result.z_err_cm[ok] * (1 + 1e-12))
    assert np.all(np.isnan(model.white_err_cm[~ok]))
    assert result.to_dict()["error_model"] == json.loads(json.dumps(model.to_dict(), allow_nan=False))


def _demo_drop(projectile, free_fall_cm, seed):
    rec, result = track_demo_drop(projectile, free_fall_cm, seed)
    z_true = np.asarray(rec.meta["truth"]["z_cm"], dtype=float)
    c = result.cm_per_px
    ok = result.valid
    error = (result.z_cm - (z_true - z_true[0]))[ok] / c
    position = -(z_true - z_true[0])[ok] / c
    model = result.error_model
    parts = [(var / c**2, length / c) for var, length in zip(model.corr_var_cm2, model.corr_length_cm)]
    return error, position, model.white_err_cm[ok] / c, parts, result.z_err_cm[ok] / c


def test_stated_slow_errors_match_the_truth_along_the_rod():
    """Before the print's part was stated (and at 2 knots/px in this 64-row view), the actual
    differences were 2-6.5x the stated in variance at 10-300 frames (bench_fitting table 5c)."""
    drops = [_demo_drop("steel_ball_2p54cm", 15.0, 7001), _demo_drop("tungsten_carbide_ball", 3.0, 7010),
             _demo_drop("steel_ball_1p27cm", 50.0, 7022)]
    for distance in (30.0, 100.0, 300.0):
        actual = stated = count = 0.0
        for error, position, white, parts, _ in drops:
            moving = np.flatnonzero(np.abs(np.gradient(position)) > 0.2)
            j = np.searchsorted(position, position[moving] + distance)
            keep = j < position.size
            i, j = moving[keep], j[keep]
            keep = np.abs(position[j] - position[i] - distance) <= 0.2 * distance
            i, j = i[keep], j[keep]
            actual += np.sum((error[j] - error[i]) ** 2) / 2
            stated += np.sum((white[i] ** 2 + white[j] ** 2) / 2) + i.size * sum(
                var * -math.expm1(-distance / length) for var, length in parts)
            count += i.size
        # measured 0.99 / 0.77 / 0.72 at 30 / 100 / 300 px on these three drops (1.1-1.35 before the
        # warp correction's bins followed the view: _estimate_rodmap.warp_bin)
        assert 0.6 < actual / stated < 1.7, distance
    errors = np.concatenate([d[0] for d in drops])
    z_err = np.concatenate([d[4] for d in drops])
    # each drop is one draw of its slow errors (the walk's is common to most of its frames), so three
    # drops bound z_err loosely; over bench_fitting table 5's 96 drops the RMS ratio is 1.01 and the
    # coverage 0.62 (0.55 when z_err left the print's part to the error model)
    assert 0.55 < np.sqrt(np.mean(errors**2) / np.mean(z_err**2)) < 1.3
    assert 0.55 < np.mean(np.abs(errors) <= z_err) < 0.95


def test_error_model_is_json_safe_and_keeps_its_values():
    model = ErrorModel(np.array([1e-5, np.nan, 2e-5]), (1e-10, 4e-11), (0.1, 2.0))
    out = json.loads(json.dumps(model.to_dict(), allow_nan=False))
    assert out == {"white_err_cm": [1e-5, None, 2e-5], "corr_var_cm2": [1e-10, 4e-11],
                   "corr_length_cm": [0.1, 2.0]}
    assert isinstance(model.corr_var_cm2, tuple) and math.isnan(model.white_err_cm[1])


@pytest.mark.parametrize(("args", "message"), [
    ((np.ones((2, 2)),), "`white_err_cm` must be 1-d"),
    ((np.array([-1.0]),), "`white_err_cm` must be >= 0 and finite"),
    ((np.array([np.inf]),), "`white_err_cm` must be >= 0 and finite"),
    ((np.ones(3), (1.0,), ()), "must have equal lengths, got 1 and 0"),
    ((np.ones(3), (-1.0,), (1.0,)), "`corr_var_cm2` must be finite and >= 0"),
    ((np.ones(3), (1.0,), (0.0,)), "`corr_length_cm` must be finite and > 0"),
])
def test_error_model_checks_its_arguments(args, message):
    with pytest.raises(ValueError, match=message):
        ErrorModel(*args)


def test_state_error_model_must_be_a_bool():
    frames = np.broadcast_to(100 + 60 * np.cos(2 * np.pi * np.arange(64)[None, :, None] / 7.3), (8, 64, 4))
    with pytest.raises(TypeError, match="`state_error_model` must be a bool"):
        track(frames, frame_interval_s=1e-4, cm_per_px=0.01, state_error_model=1)
