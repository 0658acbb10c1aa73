"""One JSON rule across the layers: ``fitting.json_safe`` (used by acquisition and
api) and velocimetry's private copy (velocimetry imports no project package)
give the same answers: NaN and +-inf as None, numpy as Python; and what leaves the
application (``api.core.json_flagged``): the same nulls, each flagged in a ``nonfinite``
map, plus the one fit vocabulary (``api.core.fit_json``)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

import fitting
from api.core import NONFINITE_KEY, fit_json, json_flagged, read_fit_json, restore_nonfinite
from api.core import json_safe as api_json_safe
from velocimetry import _track

CASES = [
    (float("nan"), None),
    (float("inf"), None),
    (-math.inf, None),
    (np.float32(1.5), 1.5),
    (np.int64(7), 7),
    (np.bool_(True), True),
    ({"d1": np.inf, 3: [np.nan, 2.0]}, {"d1": None, "3": [None, 2.0]}),
    ((1, np.float64(-0.0)), [1, -0.0]),
    ("text", "text"),
    (None, None),
]


@pytest.mark.parametrize(("value", "expected"), CASES)
def test_every_layer_applies_the_same_rule(value, expected):
    assert fitting.json_safe(value) == expected
    assert api_json_safe(value) == expected
    assert _track._json_safe(value) == expected


def test_arrays_and_records():
    @dataclass(frozen=True)
    class Record:
        depth_cm: float
        speeds: np.ndarray

    out = fitting.json_safe(Record(math.inf, np.array([1.0, np.nan])))
    assert out == {"depth_cm": None, "speeds": [1.0, None]}
    assert json.loads(json.dumps(out, allow_nan=False)) == out


def test_api_uses_fittings_rule():
    assert api_json_safe is fitting.json_safe


# --- what leaves the application: the same nulls, each flagged beside it ---

FLAG_CASES = [
    ({"d1_cm": math.inf, "k_g_s2": 2.0}, {"d1_cm": None, "k_g_s2": 2.0,
                                           "nonfinite": {"d1_cm": "inf"}}),
    ({"x": -np.inf, "y": np.float32("nan")}, {"x": None, "y": None,
                                              "nonfinite": {"x": "-inf", "y": "nan"}}),
    ({"v0_cm_s": [1.0, np.inf, np.nan]}, {"v0_cm_s": [1.0, None, None],
                                          "nonfinite": {"v0_cm_s": {"1": "inf", "2": "nan"}}}),
    ({"z_cm": np.array([0.5, np.nan])}, {"z_cm": [0.5, None], "nonfinite": {"z_cm": {"1": "nan"}}}),
    ({"stderr": {"d1_cm": np.inf}, "model": "friction"},
     {"stderr": {"d1_cm": None, "nonfinite": {"d1_cm": "inf"}}, "model": "friction"}),
    ({"per_trial": [{"d1_cm": math.inf}, {"d1_cm": 3.0}]},
     {"per_trial": [{"d1_cm": None, "nonfinite": {"d1_cm": "inf"}}, {"d1_cm": 3.0}]}),
    ({"grid": [[1.0, np.nan]]}, {"grid": [[1.0, None]], "nonfinite": {"grid": {"0": {"1": "nan"}}}}),
    ({"k_g_s2": 1.0, "note": None, "ok": True}, {"k_g_s2": 1.0, "note": None, "ok": True}),
    (math.inf, None),  # no object to carry the flag
]


@pytest.mark.parametrize(("value", "expected"), FLAG_CASES)
def test_every_nonfinite_number_is_flagged_beside_its_null(value, expected):
    flagged = json_flagged(value)
    assert flagged == expected
    assert json.loads(json.dumps(flagged, allow_nan=False)) == expected
    assert api_json_safe(value) == _unflagged(expected)  # the same nulls as json_safe


def _unflagged(value):
    if isinstance(value, dict):
        return {k: _unflagged(v) for k, v in value.items() if k != NONFINITE_KEY}
    if isinstance(value, list):
        return [_unflagged(v) for v in value]
    return value


def test_flags_survive_a_round_trip_through_json_and_restore_the_numbers():
    document = {"d1_cm": math.inf, "v0_cm_s": [1.0, -math.inf], "stderr": {"d1_cm": math.nan}}
    text = json.dumps(json_flagged(document), allow_nan=False)
    read_back = json.loads(text)
    assert json_flagged(read_back) == read_back  # flagging again keeps the flags of the nulls
    restored = restore_nonfinite(read_back)
    assert restored["d1_cm"] == math.inf and restored["v0_cm_s"] == [1.0, -math.inf]
    assert math.isnan(restored["stderr"]["d1_cm"])
    assert restore_nonfinite({"note": None}) == {"note": None}  # an unflagged null stays None


def test_one_fit_vocabulary_with_units_in_the_names():
    d = np.linspace(0.0, 5.0, 40)
    fit = fitting.fit_trial(d, fitting.speed_at_depth(d, 300.0, m=66.0, k=2.0e4, d1=8.0), m=66.0)
    out = fit_json(fit)
    assert (out["k_g_s2"], out["d1_cm"], out["v0_cm_s"], out["f0_dyn"]) == (fit.k, fit.d1, fit.v0,
                                                                           fit.f0)
    assert out["stderr"]["k_g_s2"] == fit.stderr["k"] and out["stderr"]["d1_cm"] == fit.stderr["d1"]
    assert not {"k", "d1", "v0", "f0"} & (set(out) | set(out["stderr"]))
    old = {"k": 1.0, "d1": None, "v0": 2.0, "f0": 0.0, "stderr": {"k": 0.1}, "model": "m"}
    assert read_fit_json(old) == {"k_g_s2": 1.0, "d1_cm": None, "v0_cm_s": 2.0, "f0_dyn": 0.0,
                                  "stderr": {"k_g_s2": 0.1}, "model": "m"}
    assert read_fit_json(read_fit_json(old)) == read_fit_json(old)
