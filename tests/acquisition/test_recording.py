"""Recording checks and the HDF5 layout: bit-exact round trips, NeXus attrs, errors."""

from __future__ import annotations

import io

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from acquisition import Recording, RecordingFormatError, read_recording, write_recording

DTYPES = [np.uint8, np.uint16, np.int16, np.int32, np.uint32, np.float32, np.float64, np.bool_]


def _recording(frames, **meta):
    n = frames.shape[0]
    return Recording(frames, np.arange(n) * 5e-5, np.arange(n) * 2, meta)


@settings(max_examples=25)
@given(
    frames=hnp.arrays(
        dtype=st.sampled_from(DTYPES),
        shape=hnp.array_shapes(min_dims=3, max_dims=3, min_side=1, max_side=9),
    ),
    compression=st.sampled_from(["gzip", "lzf"]),
)
def test_hdf5_round_trip_is_bit_exact(tmp_path_factory, frames, compression):
    path = tmp_path_factory.mktemp("rt") / "rec.h5"
    recording = Recording(frames, np.linspace(0.0, 1.0, frames.shape[0]) ** 2,
                          np.arange(frames.shape[0]) * 3 + 7, {"source": "test"})
    write_recording(recording, path, compression=compression)
    back = read_recording(path)
    assert back.frames.dtype == frames.dtype
    assert back.frames.shape == frames.shape
    assert back.frames.tobytes() == frames.tobytes()  # NaN payloads included
    assert back.timestamps_s.tobytes() == recording.timestamps_s.tobytes()
    np.testing.assert_array_equal(back.frame_ids, recording.frame_ids)


def test_meta_sample_and_truth_round_trip(tmp_path):
    frames = np.arange(2 * 4 * 3, dtype=np.uint16).reshape(2, 4, 3)
    truth = {"t_s": np.array([0.0, 1e-4]), "z_cm": np.array([1.0, 0.5]), "k": 1.5e4,
             "d1": float("inf"), "contact_index": 1, "snr_definition": "contrast/noise"}
    sample = {"projectile": "steel_ball_2p54cm", "mass_g": 70.5, "length_cm": None,
              "grain_size_mm": [0.25, 0.35]}
    meta = {"source": "synthetic", "frame_rate_hz": 1e4, "exposure_s": 5e-5, "bit_depth": 12,
            "cm_per_px": 0.0035, "stripe_pitch_cm": 0.03, "dropped_frames": 0,
            "notes": ["a", "b"], "optics": {"rows": 4, "motion_blur": True}, "roi": None,
            "sample": sample, "truth": truth}
    recording = _recording(frames, **meta)
    recording.save(tmp_path / "r.h5")
    back = read_recording(tmp_path / "r.h5")
    assert back.meta["sample"] == sample
    assert back.meta["optics"] == meta["optics"]
    assert back.meta["notes"] == ["a", "b"] and back.meta["roi"] is None
    for key in ("source", "frame_rate_hz", "exposure_s", "bit_depth", "cm_per_px"):
        assert back.meta[key] == meta[key]
    np.testing.assert_array_equal(back.meta["truth"]["z_cm"], truth["z_cm"])
    assert back.meta["truth"]["k"] == 1.5e4 and back.meta["truth"]["d1"] == float("inf")
    assert back.meta["truth"]["contact_index"] == 1
    assert back.meta["truth"]["snr_definition"] == "contrast/noise"


def test_layout_units_nx_class_and_chunks(tmp_path):
    frames = np.zeros((3, 8, 5), dtype=np.uint8)
    recording = _recording(frames, source="synthetic", frame_rate_hz=2e4, cm_per_px=0.003,
                           sample={"mass_g": 10.0, "shape": "sphere"},
                           truth={"z_cm": np.zeros(3), "v0_cm_s": 100.0})
    recording.save(tmp_path / "r.h5")
    with h5py.File(tmp_path / "r.h5", "r") as h5:
        assert h5["entry"].attrs["NX_class"] == "NXentry"
        assert h5["entry/sample"].attrs["NX_class"] == "NXsample"
        assert h5["entry/instrument"].attrs["NX_class"] == "NXinstrument"
        camera = h5["entry/instrument/camera"]
        assert camera.attrs["NX_class"] == "NXdetector"
        assert camera["data"].chunks == (1, 8, 5)
        assert camera["data"].compression == "gzip"
        assert camera["data"].attrs["units"] == "counts"
        assert camera["timestamps"].attrs["units"] == "s"
        assert camera["frame_id"].attrs["units"] == "1"
        assert camera.attrs["source"] == "synthetic"
        assert camera.attrs["frame_rate_hz"] == 2e4
        assert h5["entry/sample/mass_g"].attrs["units"] == "g"
        assert h5["entry/sample"].attrs["shape"] == "sphere"
        assert h5["entry/truth"].attrs["NX_class"] == "NXcollection"
        assert h5["entry/truth/z_cm"].attrs["units"] == "cm"
        assert h5["entry/truth/v0_cm_s"].attrs["units"] == "cm/s"
        assert "software_version" in h5["entry"].attrs


def test_file_like_round_trip_and_no_temp_left(tmp_path):
    frames = np.arange(24, dtype=np.int16).reshape(2, 3, 4)
    buffer = io.BytesIO()
    write_recording(_recording(frames), buffer)
    back = read_recording(io.BytesIO(buffer.getvalue()))
    np.testing.assert_array_equal(back.frames, frames)
    _recording(frames).save(tmp_path / "x.h5")
    assert [p.name for p in tmp_path.iterdir()] == ["x.h5"]


def test_empty_frames_round_trip(tmp_path):
    recording = Recording(np.zeros((0, 4, 4), np.uint8), [], [], {})
    recording.save(tmp_path / "e.h5")
    assert read_recording(tmp_path / "e.h5").frames.shape == (0, 4, 4)


def test_read_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="recording file not found"):
        read_recording(tmp_path / "missing.h5")
    (tmp_path / "junk.h5").write_bytes(b"not an hdf5 file at all" * 10)
    with pytest.raises(RecordingFormatError, match="not a readable HDF5 file"):
        read_recording(tmp_path / "junk.h5")
    with h5py.File(tmp_path / "other.h5", "w") as h5:
        h5["images"] = np.zeros((2, 3, 3))
    with pytest.raises(RecordingFormatError, match="missing '/entry/instrument/camera/data'"):
        read_recording(tmp_path / "other.h5")
    good = tmp_path / "good.h5"
    _recording(np.ones((4, 16, 16), np.uint16)).save(good)
    blob = bytearray(good.read_bytes())
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(bytes(blob[: len(blob) // 2]))
    with pytest.raises(RecordingFormatError):
        read_recording(truncated)


def test_write_errors(tmp_path):
    with pytest.raises(TypeError, match="`recording` must be a Recording"):
        write_recording(np.zeros((1, 2, 2)), tmp_path / "a.h5")
    with pytest.raises(ValueError, match="`compression` must be 'gzip' or 'lzf'"):
        write_recording(_recording(np.zeros((1, 2, 2))), tmp_path / "a.h5", compression="zstd")


def test_recording_checks_arguments():
    with pytest.raises(TypeError, match="`frames` must be a numpy ndarray"):
        Recording([[[1]]], [0.0], [0], {})
    with pytest.raises(ValueError, match=r"`frames` must have shape \(n, rows, cols\)"):
        Recording(np.zeros((2, 2)), [0.0, 1.0], [0, 1], {})
    with pytest.raises(ValueError, match=r"`timestamps_s` must have shape \(2,\)"):
        Recording(np.zeros((2, 2, 2)), [0.0], [0, 1], {})
    with pytest.raises(ValueError, match="`timestamps_s` must be finite"):
        Recording(np.zeros((2, 2, 2)), [0.0, np.nan], [0, 1], {})
    with pytest.raises(ValueError, match="`frame_ids` must be strictly increasing"):
        Recording(np.zeros((2, 2, 2)), [0.0, 1.0], [1, 1], {})
    with pytest.raises(TypeError, match="`frame_ids` must be integers"):
        Recording(np.zeros((2, 2, 2)), [0.0, 1.0], [0, 1.5], {})
    with pytest.raises(TypeError, match="`meta` must be a dict"):
        Recording(np.zeros((1, 2, 2)), [0.0], [0], [])
    with pytest.raises(TypeError, match="integer, float or bool dtype"):
        Recording(np.zeros((1, 2, 2), dtype=complex), [0.0], [0], {})


def test_recording_defaults_and_interval():
    recording = Recording(np.zeros((3, 2, 2), np.float32), [0.0, 0.1, 0.3], [0, 1, 3], {})
    assert recording.meta["dropped_frames"] == 0 and recording.meta["sample"] == {}
    assert recording.frames.dtype == np.float32 and len(recording) == 3
    assert recording.frame_interval_s == pytest.approx(0.1)
    recording = Recording(np.zeros((3, 2, 2)), [0, 1, 2], [0, 1, 2], {"frame_rate_hz": 20.0})
    assert recording.frame_interval_s == 0.05
