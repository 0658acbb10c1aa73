"""Dropped-frame detection from frame ids and timestamps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acquisition import detect_dropped_frames


def test_known_gaps_from_ids():
    result = detect_dropped_frames([0, 1, 4, 5, 9], [0.0, 1.0, 4.0, 5.0, 9.0])
    assert result.count == 5 and result.method == "frame_ids"
    assert result.gap_after.tolist() == [1, 3] and result.gap_sizes.tolist() == [2, 3]


def test_known_gaps_from_timestamps_when_ids_are_plain_indices():
    times = np.array([0, 1, 2, 5, 6, 8]) * 1e-4
    result = detect_dropped_frames(np.arange(6), times, frame_rate_hz=1e4)
    assert result.count == 3 and result.method == "timestamps"
    assert result.gap_after.tolist() == [2, 4] and result.gap_sizes.tolist() == [2, 1]
    # median interval when no rate is given
    assert detect_dropped_frames(timestamps_s=times).count == 3


def test_jitter_below_tolerance_is_no_gap():
    rng = np.random.default_rng(3)
    times = np.arange(200) * 1e-4 + rng.normal(0, 1e-6, 200)
    assert detect_dropped_frames(timestamps_s=times, frame_rate_hz=1e4).count == 0


@settings(max_examples=40)
@given(st.lists(st.integers(1, 5), min_size=1, max_size=50))
def test_count_equals_missing_ids(steps):
    ids = np.concatenate([[0], np.cumsum(steps)])
    result = detect_dropped_frames(ids, ids * 5e-5, frame_rate_hz=2e4)
    assert result.count == ids[-1] + 1 - ids.size
    assert detect_dropped_frames(timestamps_s=ids * 5e-5, frame_rate_hz=2e4).count == result.count


def test_extremes_and_errors():
    assert detect_dropped_frames([7]).count == 0
    assert detect_dropped_frames([]).method == "none"
    with pytest.raises(ValueError, match="give `frame_ids` or `timestamps_s`"):
        detect_dropped_frames()
    with pytest.raises(ValueError, match="`frame_ids` must be strictly increasing"):
        detect_dropped_frames([0, 2, 2])
    with pytest.raises(ValueError, match="`frame_rate_hz` must be > 0"):
        detect_dropped_frames([0, 1], frame_rate_hz=-1.0)
    with pytest.raises(ValueError, match="same shape"):
        detect_dropped_frames([0, 1], [0.0])
    assert detect_dropped_frames([0, 1, 3]).to_dict() == {
        "count": 1, "gap_after": [1], "gap_sizes": [1], "method": "frame_ids"}
