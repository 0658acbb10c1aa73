"""Track.error_model: the record of a track's stated position-error covariance.

``track`` states none yet (its slow errors' correlation along the rod is not
measured by the estimator; see ErrorModel), so ``fitting`` falls back to its
own residual fit; the record checks its arguments and is JSON-safe.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from velocimetry import ErrorModel, track


def test_track_states_no_error_model_yet():
    d = 0.05 * np.arange(40) ** 2 / 40
    x = np.arange(256)[None, :, None] - d[:, None, None]
    frames = np.broadcast_to(100 + 60 * np.cos(2 * np.pi * x / 7.3), (40, 256, 4))
    result = track(frames, frame_interval_s=1e-4, cm_per_px=0.01)
    assert result.error_model is None
    assert result.to_dict()["error_model"] is None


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
