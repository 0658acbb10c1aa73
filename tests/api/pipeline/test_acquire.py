"""Acquisition into a trial: ``require_camera`` refuses the synthetic fallback of "auto"."""

from __future__ import annotations

import pytest

import acquisition
from api.core import TrialMeta
from api.pipeline import acquire_into_trial
from tests.api.support import drop_recording


@pytest.fixture
def no_devices(monkeypatch):
    import acquisition._open as opener

    original = opener._open_auto
    monkeypatch.setattr(opener, "_open_auto",
                        lambda options: original({**options, "devices": ()}))


def test_auto_falls_back_unless_a_camera_is_required(store, no_devices):
    meta = TrialMeta.from_recording(drop_recording()).to_dict()
    trial_id = store.create_trial(meta)
    with pytest.raises(acquisition.CameraUnavailable, match="require_camera forbids"):
        acquire_into_trial(store, trial_id, source="auto", n_frames=5, require_camera=True)
    assert store.read_trial(trial_id)["recording"] is None
    with pytest.warns(RuntimeWarning, match="falling back to the synthetic camera"):
        summary = acquire_into_trial(store, trial_id, source="auto", n_frames=5)
    assert summary["source"] == "synthetic" and store.read_trial(trial_id)["synthetic"] is True
