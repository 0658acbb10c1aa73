"""Pre-trigger ring buffer, the software motion trigger and the software trigger."""

from __future__ import annotations

import numpy as np
import pytest

from acquisition import MotionTrigger, SyntheticCamera, TriggerTimeout

STEEL, BEADS = "steel_ball_2p54cm", "glass_beads"
RATE = 20_000.0


def _held_then_released(hold_frames: int, **optics):
    """A camera whose frame `hold_frames` is the release of a 1 cm drop."""
    probe = SyntheticCamera(STEEL, BEADS, free_fall_cm=1.0, frame_rate_hz=RATE)
    t_start = probe.scene.t_release_s - hold_frames / RATE
    return SyntheticCamera(STEEL, BEADS, free_fall_cm=1.0, frame_rate_hz=RATE,
                           t_start_s=t_start, rows=96, cols=16, rod_width_px=8.0, **optics)


def test_motion_trigger_fires_just_after_release_with_pre_trigger_frames():
    with _held_then_released(300, seed=2) as camera:
        camera.arm(trigger=MotionTrigger(), pre_trigger_frames=50)
        recording = camera.record(100)
    trigger = recording.meta["trigger"]
    assert trigger["mode"] == "motion" and trigger["index"] == 50
    assert len(recording) == 150
    # the rod has moved a fraction of a pixel at the trigger, never before release
    assert 300 < trigger["frame_id"] < 300 + 40
    np.testing.assert_array_equal(recording.frame_ids,
                                  np.arange(trigger["frame_id"] - 50, trigger["frame_id"] + 100))
    truth = recording.meta["truth"]
    assert truth["v_cm_s"][0] == 0.0 and truth["v_cm_s"][-1] < 0.0
    assert trigger["statistic"] > trigger["level"] > 0


def test_pre_trigger_buffer_is_short_when_the_trigger_comes_early():
    with _held_then_released(12, seed=1) as camera:
        camera.arm(trigger="motion", pre_trigger_frames=500)
        recording = camera.record(10)
    index = recording.meta["trigger"]["index"]
    assert recording.frame_ids[0] == 0 and index == recording.meta["trigger"]["frame_id"]
    assert len(recording) == index + 10


def test_motion_fires_but_flicker_and_noise_do_not(stripe_frames, rng):
    still = stripe_frames(np.zeros(40), rows=64, cols=16, noise_sigma=2.0, dtype=np.float64,
                          rng=rng)
    trigger = MotionTrigger(baseline_frames=4)
    assert not any(trigger.update(frame) for frame in still)
    assert not trigger.update(1.1 * still[0] + 5.0)  # lamp flicker: affine, not motion
    moved = stripe_frames([0.5], rows=64, cols=16, noise_sigma=2.0, dtype=np.float64, rng=rng)
    assert trigger.update(moved[0])


def test_fixed_threshold(stripe_frames):
    frames = stripe_frames([0.0, 0.0, 0.01, 1.0], rows=64, cols=16, dtype=np.float64)
    trigger = MotionTrigger(threshold=5.0, baseline_frames=2)
    assert [trigger.update(frame) for frame in frames] == [False, False, False, True]
    assert trigger.to_dict()["level"] == 5.0


def test_timeout_and_software_trigger():
    with _held_then_released(10_000) as camera:
        camera.arm(trigger="motion", timeout_frames=200)
        with pytest.raises(TriggerTimeout, match="no trigger within 200 frames"):
            camera.record(10)
        camera.arm(trigger="software", pre_trigger_frames=5)
        camera.trigger()
        recording = camera.record(7)
    assert recording.meta["trigger"] == {"mode": "software", "frame_id": 0, "timestamp_s": 0.0,
                                         "pre_trigger_frames": 5, "index": 0}
    assert len(recording) == 7


def test_bad_trigger_arguments():
    camera = SyntheticCamera(STEEL, BEADS)
    with pytest.raises(TypeError, match="`trigger` must be a MotionTrigger"):
        camera.arm(trigger="laser")
    with pytest.raises(ValueError, match="`pre_trigger_frames` must be >= 0"):
        camera.arm(trigger="motion", pre_trigger_frames=-1)
    with pytest.raises(ValueError, match="`baseline_frames` must be an integer >= 2"):
        MotionTrigger(baseline_frames=1)
    with pytest.raises(ValueError, match="`threshold` must be > 0"):
        MotionTrigger(threshold=0.0)
    with pytest.raises(RuntimeError, match="camera is not open"):
        camera.record(3)


def test_motion_trigger_on_an_image_sequence(tmp_path, stripe_frames):
    import cv2

    from acquisition import open_camera

    shifts = np.concatenate([np.zeros(30), 0.02 * np.arange(30) ** 2])  # starts moving at 30
    frames = stripe_frames(shifts, rows=64, cols=16, noise_sigma=1.0, rng=np.random.default_rng(1))
    for index, frame in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"f{index:03d}.png"), frame)
    with open_camera(f"file:{tmp_path}", frame_rate_hz=1000.0) as camera:
        camera.arm(trigger="motion", pre_trigger_frames=10)
        recording = camera.record(5)
    trigger = recording.meta["trigger"]
    assert 30 < trigger["frame_id"] <= 36 and trigger["timestamp_s"] is None
    np.testing.assert_array_equal(recording.frame_ids,
                                  np.arange(trigger["frame_id"] - 10, trigger["frame_id"] + 5))
    np.testing.assert_array_equal(recording.frames, frames[recording.frame_ids])
