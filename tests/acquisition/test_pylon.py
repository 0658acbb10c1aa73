"""Basler pylon backend against pylon's own camera emulator (PYLON_CAMEMU).

The emulator plays back stripe frames rendered by the synthetic camera (its
ImageFilename feature); the SDK must deliver them unchanged and the pipeline
must recover the drop's known z(t).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import velocimetry
from acquisition import (CameraUnavailable, PylonCamera, detect_dropped_frames, open_camera,
                         synthetic_recording)

RATE_HZ = 2000.0


@pytest.fixture
def emulator(monkeypatch):
    """Two emulated cameras, visible to pypylon's next device enumeration."""
    monkeypatch.setenv("PYLON_CAMEMU", "2")


@pytest.fixture(scope="module")
def drop():
    """A synthetic 8-bit drop: 60 frames of 128 x 16 px."""
    return synthetic_recording("steel_ball_2p54cm", "glass_beads", free_fall_cm=2.0,
                               n_frames=60, rows=128, cols=16, rod_width_px=8.0, bit_depth=8)


def _image_dir(tmp_path, frames):
    folder = tmp_path / "frames"
    folder.mkdir()
    for index, frame in enumerate(frames):
        assert cv2.imwrite(str(folder / f"frame{index:05d}.png"), frame)
    return folder


def _open(folder, frames, **options):
    rows, cols = frames.shape[1:]
    return open_camera("pylon", image_file=folder, roi=(0, rows, 0, cols),
                       frame_rate_hz=RATE_HZ, exposure_s=1e-4, **options)


def test_frames_come_through_unchanged_and_track_recovers_z(emulator, tmp_path, drop):
    frames = drop.frames
    with _open(_image_dir(tmp_path, frames), frames, bit_depth=8,
               cm_per_px=drop.meta["cm_per_px"]) as camera:
        recording = camera.record(len(frames))
    np.testing.assert_array_equal(recording.frames, frames)
    assert recording.frames.dtype == np.uint8
    meta = recording.meta
    assert meta["source"] == "pylon:0815-0000"
    assert meta["camera"]["model"] == "Emulation" and meta["camera"]["pixel_format"] == "Mono8"
    assert (meta["frame_rate_hz"], meta["exposure_s"]) == pytest.approx((RATE_HZ, 1e-4))
    assert meta["roi"] == [0, 128, 0, 16] and meta["dropped_frames"] == 0
    # the emulator has no clock: nominal times from the block ids
    assert meta["timestamp_source"] == "nominal"
    np.testing.assert_allclose(recording.timestamps_s, recording.frame_ids / RATE_HZ)
    np.testing.assert_array_equal(np.diff(recording.frame_ids), 1)
    # the frames are the drop's: tracking them on the drop's clock gives its z(t)
    track = velocimetry.track(recording.frames, timestamps_s=drop.timestamps_s,
                              cm_per_px=meta["cm_per_px"])
    z_true = drop.meta["truth"]["z_cm"]
    assert track.valid.all()
    np.testing.assert_allclose(track.z_cm - track.z_cm[0], z_true - z_true[0], atol=5e-4)


def test_mono12_delivers_the_emulator_8bit_images_scaled(emulator, tmp_path, drop):
    frames = drop.frames[:6]
    with _open(_image_dir(tmp_path, frames), frames, bit_depth=12) as camera:
        recording = camera.record(6)
    assert recording.frames.dtype == np.uint16 and recording.meta["bit_depth"] == 12
    np.testing.assert_array_equal(recording.frames, frames.astype(np.uint16) * 16)


def test_motion_trigger_and_pre_trigger_ring_buffer(emulator, tmp_path, drop):
    still = np.repeat(drop.frames[:1], 15, axis=0)
    frames = np.concatenate([still, drop.frames[1:40]])
    with _open(_image_dir(tmp_path, frames), frames, bit_depth=8) as camera:
        camera.arm(trigger="motion", pre_trigger_frames=4)
        recording = camera.record(10)
    trigger = recording.meta["trigger"]
    assert trigger["mode"] == "motion" and trigger["index"] == 4
    assert len(recording) == 4 + 10
    first = int(recording.frame_ids[0])
    np.testing.assert_array_equal(recording.frames, frames[first:first + 14])
    assert trigger["frame_id"] >= 15  # the first moving frame or later, never a still one


def test_software_frame_trigger(emulator, tmp_path, drop):
    frames = drop.frames[:5]
    with _open(_image_dir(tmp_path, frames), frames, bit_depth=8,
               trigger_source="software") as camera:
        recording = camera.record(5)
        assert camera.trigger_source == "software"
    np.testing.assert_array_equal(recording.frames, frames)
    assert recording.meta["camera"]["trigger_source"] == "software"


def test_roi_is_set_on_the_sensor_and_checked(emulator):
    with open_camera("pylon", roi=(8, 40, 16, 48), bit_depth=8) as camera:
        recording = camera.record(2)
        with pytest.raises(ValueError, match=r"`roi` .* needs Width = 5000, but the camera "
                                             r"takes 1\.\.4096"):
            camera.configure(roi=(0, 10, 0, 5000))
    assert recording.frames.shape == (2, 32, 32)


def test_serial_selection_and_auto(emulator):
    with open_camera("pylon:0815-0001") as camera:
        assert camera.source == "pylon:0815-0001"
    with pytest.raises(CameraUnavailable, match="no pylon camera with serial 'nope'"):
        open_camera("pylon:nope")
    with open_camera("auto", frame_rate_hz=RATE_HZ) as camera:  # pylon before OpenCV
        assert isinstance(camera, PylonCamera) and camera.source == "pylon:0815-0000"


def test_without_emulator_auto_does_not_find_a_pylon_camera(monkeypatch):
    monkeypatch.delenv("PYLON_CAMEMU", raising=False)
    with pytest.raises(CameraUnavailable, match="no pylon camera found"):
        open_camera("pylon")


def test_camera_ticks_to_mid_exposure_seconds_and_dropped_frames():
    camera = PylonCamera(timeout_s=1.0)
    camera._tick_hz, camera.exposure_s = 125_000_000, 2e-5  # GigE: 8 ns ticks
    start = 9_876_543_210_123  # a large tick count: subtracted as integers first
    ticks = [start + k * 25_000 for k in (0, 1, 2, 4, 5)]  # 5 kHz, one frame lost
    times = np.array([camera._time_of(t) for t in ticks])
    np.testing.assert_allclose(times, np.array([0, 1, 2, 4, 5]) * 2e-4 + 1e-5, rtol=0,
                               atol=1e-15)
    dropped = detect_dropped_frames(timestamps_s=times, frame_rate_hz=5000.0)
    assert (dropped.count, dropped.gap_after.tolist()) == (1, [2])


def test_auto_moves_on_when_the_pylon_camera_refuses_a_setting(emulator):
    refused = r"refuses AcquisitionFrameRate = 1000000.0 \(for `frame_rate_hz`\)"
    with pytest.warns(RuntimeWarning, match=refused):
        camera = open_camera("auto", devices=("pylon",), frame_rate_hz=1e6, rows=32, cols=8,
                             rod_width_px=4.0)
    with camera:
        assert camera.source == "synthetic"


def test_hardware_trigger_waits_for_edges_on_the_line(emulator):
    with open_camera("pylon", trigger_source="hardware", timeout_s=0.2, bit_depth=8) as camera:
        assert camera.trigger_source == "Line1"
        assert camera._node("TriggerMode").ToString() == "On"
        assert camera._node("TriggerSource").ToString() == "Line1"
        with pytest.raises(ValueError, match="delivered no frames"):
            camera.record(3)  # no edge on Line1: every wait times out
