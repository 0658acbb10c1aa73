"""The analysis cuts each segment with the impact its fit stored: the pipeline's segment, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from api.campaign import stored_segment
from api.core import InvalidInput
from api.pipeline import impact_segment
from api.store import TrialStore, select_trials


def test_stored_segment_equals_the_pipelines(quick_campaign):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    for trial_id in select_trials(store):
        fit = store.read_fit(trial_id)
        track = store.read_track(trial_id, fit["track_version"])
        expected, impact = impact_segment(track)
        assert impact["contact_index"] == fit["impact"]["contact_index"]
        got = stored_segment(track, fit["impact"])
        for name in ("depth_cm", "speed_cm_s", "speed_err_cm_s"):
            np.testing.assert_array_equal(got[name], expected[name])
        assert got["depth_err_cm"] == expected["depth_err_cm"]
        assert got["depth_cm"].size == fit["n_points"]


def test_stored_segment_refuses_an_impact_that_does_not_fit(quick_campaign):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_id = select_trials(store)[0]
    fit = store.read_fit(trial_id)
    track = store.read_track(trial_id, fit["track_version"])
    n_valid = int(np.count_nonzero(track["valid"]))
    with pytest.raises(InvalidInput, match="lacks contact_index, stop_index or z_contact_cm"):
        stored_segment(track, {"contact_index": 3})
    with pytest.raises(InvalidInput, match=f"does not fit the track's {n_valid} valid samples"):
        stored_segment(track, {**fit["impact"], "stop_index": n_valid + 5})
