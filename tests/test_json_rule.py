"""One JSON rule across the layers: ``fitting.json_safe`` (used by acquisition and
api) and velocimetry's private copy (velocimetry imports no project package)
give the same answers: NaN and +-inf as None, numpy as Python."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

import fitting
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
