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


def test_streamed_acquisition_stores_what_the_in_memory_recording_stored(store, monkeypatch):
    """Frames go to disk 64 at a time; the stored recording is the one Camera.record (the
    previous, all-in-memory path) gave: same frames, timestamps, frame ids and metadata."""
    import numpy as np

    from api.store import FrameSpool
    from tests.api.support import BEADS, STEEL

    meta = TrialMeta.from_recording(drop_recording()).to_dict()
    streamed, in_memory = store.create_trial(meta), store.create_trial(meta)
    blocks = []
    append = FrameSpool.append
    monkeypatch.setattr(FrameSpool, "append",
                        lambda self, block: (blocks.append(len(block)), append(self, block)))
    acquire_into_trial(store, streamed, n_frames=150, rows=40, cols=12, seed=3)
    assert blocks == [64, 64, 22]  # never more than one block of frames in memory
    assert list((store.data_dir / "uploads").iterdir()) == []  # the spool is gone

    # what acquire_into_trial stored before frames were streamed
    record = TrialMeta.from_dict(meta)
    old = acquisition.synthetic_recording(STEEL, BEADS, free_fall_cm=record.free_fall_cm,
                                          n_frames=150, frame_rate_hz=20000.0, seed=3,
                                          rows=40, cols=12)
    old_meta = record.camera.fill(old.meta)
    old_meta["sample"] = {**record.sample(), **(old_meta.get("sample") or {})}
    store.put_recording(in_memory, acquisition.Recording(old.frames, old.timestamps_s,
                                                         old.frame_ids, old_meta))
    new, before = store.read_recording(streamed), store.read_recording(in_memory)
    np.testing.assert_array_equal(np.asarray(new.frames), np.asarray(before.frames))
    assert np.asarray(new.frames).dtype == np.asarray(before.frames).dtype
    np.testing.assert_array_equal(new.timestamps_s, before.timestamps_s)
    np.testing.assert_array_equal(new.frame_ids, before.frame_ids)
    from api.core import json_safe

    def own(meta):  # the truth holds arrays; the trial id is each trial's
        return {k: v for k, v in json_safe(meta).items() if k not in ("trial_id", "created")}

    assert own(new.meta) == own(before.meta) and new.meta["trial_id"] == streamed
    summary = {k: v for k, v in store.read_trial(streamed)["recording"].items() if k != "size_bytes"}
    assert summary == {k: v for k, v in store.read_trial(in_memory)["recording"].items()
                       if k != "size_bytes"}


def test_a_spool_refuses_a_change_of_frame_size(store):
    import numpy as np

    from api.store import FrameSpool

    with FrameSpool(store.data_dir) as spool:
        spool.append(np.zeros((2, 4, 3), np.uint16))
        with pytest.raises(ValueError, match=r"a block of frames \(5, 3\) uint16 after frames "
                                             r"\(4, 3\) uint16"):
            spool.append(np.zeros((1, 5, 3), np.uint16))
        with pytest.raises(ValueError, match="`block` must be an"):
            spool.append(np.zeros((4, 3), np.uint16))
        np.testing.assert_array_equal(np.asarray(spool.frames()), np.zeros((2, 4, 3)))
        path = spool.path
    assert not path.exists()
