"""OpenCV and file backends on files written in the test; open_camera and "auto"."""

from __future__ import annotations

import warnings

import cv2
import h5py
import numpy as np
import pytest
import tifffile

from acquisition import (
    CameraUnavailable,
    FileCamera,
    OpenCVCamera,
    RecordingFormatError,
    SyntheticCamera,
    open_camera,
    synthetic_recording,
)
from acquisition._opencv import plausible_timestamps

FPS = 250.0


@pytest.fixture
def striped(stripe_frames):
    """Twelve 8-bit frames of stripes moving 0.7 px per frame (64 x 24)."""
    return stripe_frames(np.arange(12) * 0.7, rows=64, cols=24, pitch_px=7.3)


@pytest.fixture
def video_path(tmp_path, striped):
    """A lossless FFV1 grey video of the striped frames (checked to be supported)."""
    path = tmp_path / "drop.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), FPS,
                             (striped.shape[2], striped.shape[1]), isColor=False)
    assert writer.isOpened(), "this cv2 build cannot write FFV1"
    for frame in striped:
        writer.write(frame)
    writer.release()
    return path


def test_opencv_reads_a_lossless_video_exactly(video_path, striped):
    with open_camera(f"opencv:{video_path}", cm_per_px=0.004,
                     projectile="steel_ball_2p54cm", medium="glass_beads") as camera:
        recording = camera.record()
    np.testing.assert_array_equal(recording.frames, striped)
    assert recording.frames.dtype == np.uint8
    np.testing.assert_allclose(recording.timestamps_s, np.arange(12) / FPS, atol=1e-9)
    assert recording.meta["timestamp_source"] == "camera"
    assert recording.meta["frame_rate_hz"] == FPS
    np.testing.assert_array_equal(recording.frame_ids, np.arange(12))
    assert recording.meta["cm_per_px"] == 0.004 and recording.meta["dropped_frames"] == 0
    assert recording.meta["sample"]["projectile"] == "steel_ball_2p54cm"
    assert recording.meta["source"] == f"opencv:{video_path}"


def test_file_backend_reads_video_in_blocks(video_path, striped):
    with open_camera(f"file:{video_path}") as camera:
        first = camera.record(5)
        rest = camera.record()
    np.testing.assert_array_equal(np.concatenate([first.frames, rest.frames]), striped)
    np.testing.assert_array_equal(rest.frame_ids, np.arange(5, 12))
    assert first.meta["file_kind"] == "video"


class _StuckClock:
    """A VideoCapture proxy whose CAP_PROP_POS_MSEC is stuck at zero (as on V4L)."""

    def __init__(self, capture):
        self._capture = capture

    def get(self, prop):
        return 0.0 if prop == cv2.CAP_PROP_POS_MSEC else self._capture.get(prop)

    def __getattr__(self, name):
        return getattr(self._capture, name)


def test_opencv_falls_back_to_the_nominal_rate(video_path):
    camera = OpenCVCamera(video_path, frame_rate_hz=1000.0)
    with camera:
        camera._capture = _StuckClock(camera._capture)
        recording = camera.record(6)
    assert recording.meta["timestamp_source"] == "nominal"
    np.testing.assert_allclose(recording.timestamps_s, np.arange(6) / 1000.0)
    assert any("nominal frame rate used" in note for note in recording.meta["notes"])


def test_plausible_timestamps():
    assert plausible_timestamps(np.arange(5) * 1e-3, 1000.0)
    assert not plausible_timestamps(np.zeros(5), 1000.0)  # stuck
    assert not plausible_timestamps([0.0, 2e-3, 1e-3], 1000.0)  # not monotonic
    assert not plausible_timestamps(np.arange(5) * 1.0, 1000.0)  # 1000x too slow
    assert not plausible_timestamps([0.0], 1000.0)
    assert plausible_timestamps(np.arange(5) * 7.0, None)


def test_opencv_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="video file not found"):
        open_camera(f"opencv:{tmp_path / 'none.avi'}")
    junk = tmp_path / "junk.avi"
    junk.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(RecordingFormatError, match="cannot decode video file|no frame"):
        with open_camera(f"opencv:{junk}") as camera:
            camera.record(2)
    with pytest.raises(CameraUnavailable, match="no camera answers at OpenCV index 57"):
        open_camera("opencv:57")
    with pytest.raises(TypeError, match="`target` must be a device index or a path"):
        OpenCVCamera(1.5)


@pytest.mark.parametrize("suffix", [".png", ".tif"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_image_sequence(tmp_path, striped, suffix, dtype):
    frames = striped.astype(dtype) * (257 if dtype == np.uint16 else 1)
    folder = tmp_path / "seq"
    folder.mkdir()
    for i, frame in enumerate(frames):  # frame_2 sorts before frame_10 (natural order)
        name = folder / f"frame_{i}{suffix}"
        if suffix == ".png":
            assert cv2.imwrite(str(name), frame)
        else:
            tifffile.imwrite(name, frame)
    (folder / "notes.txt").write_text("ignored")
    with open_camera(f"file:{folder}", frame_rate_hz=FPS, cm_per_px=0.003) as camera:
        recording = camera.record()
    assert recording.frames.dtype == dtype
    np.testing.assert_array_equal(recording.frames, frames)
    np.testing.assert_allclose(recording.timestamps_s, np.arange(12) / FPS)
    assert recording.meta["timestamp_source"] == "nominal"
    assert recording.meta["bit_depth"] == 8 * np.dtype(dtype).itemsize
    assert recording.meta["cm_per_px"] == 0.003


def test_colour_png_becomes_grey(tmp_path):
    grey = np.tile(np.arange(0, 240, 10, dtype=np.uint8), (8, 1))
    cv2.imwrite(str(tmp_path / "c.png"), np.dstack([grey, grey, grey]))
    with open_camera(f"file:{tmp_path / 'c.png'}", frame_rate_hz=1.0) as camera:
        recording = camera.record()
    np.testing.assert_array_equal(recording.frames[0], grey)


def test_multipage_tiff(tmp_path, striped):
    path = tmp_path / "stack.tiff"
    tifffile.imwrite(path, striped.astype(np.uint16))
    with open_camera(f"file:{path}", frame_rate_hz=FPS) as camera:
        recording = camera.record()
    np.testing.assert_array_equal(recording.frames, striped)
    assert recording.meta["file_kind"] == "tiff"


def test_generic_hdf5_dataset_with_timestamps(tmp_path, striped):
    path = tmp_path / "other.h5"
    times = np.arange(12) * 1e-4
    times[7:] += 2e-4  # two frames lost
    with h5py.File(path, "w") as h5:
        h5["scan/images"] = striped
        h5["scan/time"] = times
    with open_camera(f"file:{path}", dataset="scan/images", timestamps_dataset="scan/time",
                     frame_rate_hz=1e4) as camera:
        recording = camera.record()
    np.testing.assert_array_equal(recording.frames, striped)
    np.testing.assert_array_equal(recording.timestamps_s, times)
    assert recording.meta["timestamp_source"] == "file"
    assert recording.meta["dropped_frames"] == 2
    with pytest.raises(RecordingFormatError, match="no dataset 'scan/nothing'"):
        open_camera(f"file:{path}", dataset="scan/nothing")
    with pytest.raises(RecordingFormatError, match="pass `dataset`"):
        open_camera(f"file:{path}")


def test_our_hdf5_through_the_file_backend_keeps_truth(tmp_path):
    original = synthetic_recording("steel_ball_2p54cm", "glass_beads", free_fall_cm=3.0,
                                   n_frames=60, rows=32, cols=8, rod_width_px=4.0)
    original.save(tmp_path / "syn.h5")
    with open_camera(f"file:{tmp_path / 'syn.h5'}") as camera:
        head = camera.record(20)
        tail = camera.record()
    np.testing.assert_array_equal(tail.frames, original.frames[20:])
    np.testing.assert_array_equal(tail.meta["truth"]["z_cm"], original.meta["truth"]["z_cm"][20:])
    assert head.meta["recorded_source"] == "synthetic"
    assert head.meta["source"] == f"file:{tmp_path / 'syn.h5'}"
    assert head.meta["cm_per_px"] == original.meta["cm_per_px"]
    assert head.meta["sample"] == original.meta["sample"]
    assert head.meta["timestamp_source"] == original.meta["timestamp_source"]  # kept


def test_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file or directory"):
        open_camera(f"file:{tmp_path / 'absent'}")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingFormatError, match="no PNG or TIFF images in directory"):
        open_camera(f"file:{tmp_path / 'empty'}")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "0.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(RecordingFormatError, match="cannot read image .*0.png"):
        with open_camera(f"file:{bad}", frame_rate_hz=1.0) as camera:
            camera.record()
    (tmp_path / "bad.tif").write_bytes(b"II*\x00garbage")
    with pytest.raises(RecordingFormatError, match="cannot read TIFF"):
        open_camera(f"file:{tmp_path / 'bad.tif'}")
    (tmp_path / "data.xyz").write_text("1 2 3")
    with pytest.raises(RecordingFormatError, match="unsupported file type '.xyz'"):
        open_camera(f"file:{tmp_path / 'data.xyz'}")
    good = tmp_path / "good"
    good.mkdir()
    cv2.imwrite(str(good / "0.png"), np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="carries no timestamps: pass `frame_rate_hz`"):
        with open_camera(f"file:{good}") as camera:
            camera.record()
    with pytest.raises(TypeError, match="`path` must be a str or path"):
        FileCamera(3)


def test_open_camera_sources_and_errors():
    camera = open_camera("synthetic", projectile="steel_ball_2p54cm", medium="glass_beads",
                         rows=32, cols=8, rod_width_px=4.0)
    assert isinstance(camera, SyntheticCamera) and camera.is_open
    camera.close()
    assert not camera.is_open
    with pytest.raises(ValueError, match="unknown camera source 'gopro'"):
        open_camera("gopro")
    with pytest.raises(ValueError, match="unknown camera source 'opencv:'"):
        open_camera("opencv:")
    with pytest.raises(TypeError, match="does not take option.*rows"):
        open_camera("opencv:0", rows=5)
    with pytest.raises(TypeError, match="`source` must be a str"):
        open_camera(0)


def test_auto_falls_back_to_synthetic_and_says_so():
    with pytest.warns(RuntimeWarning, match="falling back to the synthetic camera"):
        camera = open_camera("auto", devices=(57,), projectile="steel_ball_2p54cm",
                             medium="glass_beads", free_fall_cm=2.0, rows=32, cols=8,
                             rod_width_px=4.0)
    with camera:
        recording = camera.record(5)
    assert recording.meta["source"] == "synthetic"
    assert recording.meta["fallback"]["requested"] == "auto"
    assert "OpenCV index 57" in recording.meta["fallback"]["reason"]
    assert any(note.startswith("auto: no real camera") for note in recording.meta["notes"])
    assert "truth" in recording.meta


def test_auto_uses_a_real_camera_when_one_opens(monkeypatch, video_path):
    # stand in for device 0 with the video file (a real camera that answers)
    original = OpenCVCamera.__init__

    def as_video(self, target, **options):
        original(self, video_path, **options)

    monkeypatch.setattr(OpenCVCamera, "__init__", as_video)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        camera = open_camera("auto", projectile="steel_ball_2p54cm", medium="glass_beads",
                             rows=32)
    with camera:
        recording = camera.record(3)
    assert recording.meta["source"].startswith("opencv:") and "fallback" not in recording.meta
    assert recording.meta["sample"]["medium"] == "glass_beads"


def test_auto_with_no_options_records_the_reference_drop():
    with pytest.warns(RuntimeWarning, match="falling back"):
        camera = open_camera("auto", devices=())
    with camera:
        recording = camera.record(2)
    assert recording.frames.shape == (2, 512, 48) and recording.frames.dtype == np.uint16
    assert recording.meta["sample"]["projectile"] == "steel_ball_2p54cm"
    assert recording.meta["fallback"]["reason"] == "no devices to try"


def test_auto_fallback_takes_the_scene_from_a_sample_dict():
    sample = {"projectile": "hollow_pp_ball", "medium": "rice", "free_fall_cm": 3.0,
              "mass_g": 4.4}
    with pytest.warns(RuntimeWarning, match="falling back"):
        camera = open_camera("auto", devices=(), sample=sample, frame_rate_hz=5000.0,
                             cm_per_px=0.004, rows=32, cols=8, rod_width_px=4.0)
    with camera:
        recording = camera.record(3)
    assert recording.meta["sample"]["projectile"] == "hollow_pp_ball"
    assert recording.meta["sample"]["medium"] == "rice"
    assert recording.meta["truth"]["v0_cm_s"] == pytest.approx(np.sqrt(2 * 980.0 * 3.0))
    assert recording.meta["cm_per_px"] == 0.004 and recording.meta["frame_rate_hz"] == 5000.0


def test_to_mono_handles_grey_colour_and_raw_yuyv(striped):
    from acquisition._opencv import to_mono

    frame = striped[3]
    mono, converted = to_mono(frame)
    assert mono is frame and not converted
    grey, converted = to_mono(np.dstack([frame, frame, frame]))
    assert converted and np.array_equal(grey, frame)
    yuyv = np.dstack([frame, np.full_like(frame, 128)])
    uyvy = np.dstack([np.full_like(frame, 128), frame])
    assert np.array_equal(to_mono(yuyv)[0], frame) and np.array_equal(to_mono(uyvy)[0], frame)
    with pytest.raises(RecordingFormatError, match="unsupported frame shape"):
        to_mono(np.zeros((2, 2, 5), np.uint8))
