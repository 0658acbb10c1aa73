"""track() on recordings read in chunks (array-likes, HDF5, streams) and its progress callback."""

from __future__ import annotations

import warnings

import h5py
import numpy as np
import pytest

from tests.stripes import render_stripes
from velocimetry import track

ROWS, COLS, ROD = 256, 16, (4, 12)


class SliceOnly:
    """An array-like that only supports slicing along frames, and records the largest read."""

    def __init__(self, frames):
        self._frames = frames
        self.shape = frames.shape
        self.dtype = frames.dtype
        self.largest = 0

    def __getitem__(self, key):
        part = self._frames[key]
        self.largest = max(self.largest, part.shape[0] if part.ndim == 3 else 1)
        return part


@pytest.fixture
def frames(rng):
    n = 300
    shifts = 0.3 * np.arange(n) + 0.002 * np.arange(n) ** 2  # accelerating fall
    return render_stripes(shifts, rows=ROWS, cols=COLS, rod_cols=ROD, pitch_px=8.37, dark=80, bright=160,
                          noise_sigma=2.0, rng=rng, edge_jitter_px=0.1, dtype=np.uint8)


def _track(frames, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return track(frames, frame_interval_s=1e-4, cm_per_px=0.01, **kw)


def _same(a, b):
    for name in ("z_cm", "z_err_cm", "v_cm_s", "v_err_cm_s", "a_cm_s2", "valid"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.quality["pitch_px"] == b.quality["pitch_px"]
    assert a.scale_rel_err == b.scale_rel_err or (np.isnan(a.scale_rel_err) and np.isnan(b.scale_rel_err))


@pytest.mark.parametrize("preset", ["fast", "accurate"])
def test_array_like_in_chunks_equals_in_memory(frames, preset):
    reference = _track(frames, preset=preset)
    source = SliceOnly(frames)
    chunked = _track(source, preset=preset, chunk_frames=64)
    _same(reference, chunked)
    assert source.largest <= 64  # never more than one chunk of frames in memory
    assert reference.quality["snr"] == chunked.quality["snr"]


def test_hdf5_dataset_equals_in_memory(frames, tmp_path):
    path = tmp_path / "frames.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("data", data=frames, chunks=(32, ROWS, COLS))
    reference = _track(frames, preset="balanced")
    with h5py.File(path, "r") as f:
        chunked = _track(f["data"], preset="balanced", chunk_frames=50)
    _same(reference, chunked)


def test_frame_iterator_equals_in_memory_for_a_given_roi(frames):
    roi = (0, ROWS, ROD[0], ROD[1])
    reference = _track(frames, preset="balanced", roi=roi)
    streamed = _track((frame for frame in frames), preset="balanced", roi=roi, chunk_frames=40)
    _same(reference, streamed)
    np.testing.assert_array_equal(streamed.t_s, reference.t_s)


def test_stated_error_model_of_a_stream_equals_in_memory(frames):
    roi = (0, ROWS, ROD[0], ROD[1])
    reference = _track(frames, preset="fast", roi=roi, state_error_model=True)
    streamed = _track((frame for frame in frames), preset="fast", roi=roi, chunk_frames=7, state_error_model=True)
    _same(reference, streamed)
    a, b = reference.error_model, streamed.error_model
    np.testing.assert_array_equal(a.white_err_cm, b.white_err_cm)
    assert a.corr_var_cm2 == b.corr_var_cm2 and a.corr_length_cm == b.corr_length_cm  # same pixel-noise frames


def test_progress_is_monotonic_and_ends_at_one(frames):
    calls = []
    _track(SliceOnly(frames), preset="balanced", chunk_frames=32, progress=calls.append)
    assert len(calls) > 10  # chunks and estimator iterations report
    assert all(0.0 <= c <= 1.0 for c in calls)
    assert all(b >= a for a, b in zip(calls, calls[1:]))
    assert calls[0] == 0.0 and calls[-1] == 1.0


def test_stream_progress_is_monotonic(frames):
    calls = []
    _track(iter(list(frames)), preset="fast", chunk_frames=32, progress=calls.append)
    assert all(b >= a for a, b in zip(calls, calls[1:])) and calls[-1] == 1.0


def test_bad_progress_and_chunk_are_rejected(frames):
    with pytest.raises(TypeError, match="`progress` must be callable"):
        track(frames, frame_interval_s=1e-4, cm_per_px=0.01, progress=3)
    with pytest.raises(ValueError, match="`chunk_frames` must be an integer >= 1"):
        track(frames, frame_interval_s=1e-4, cm_per_px=0.01, chunk_frames=0)


def test_stream_needs_times(frames):
    with pytest.raises(ValueError, match="give exactly one of `frame_interval_s` and `timestamps_s`"):
        track(iter(list(frames)), cm_per_px=0.01)
    with pytest.raises(ValueError, match=r"`timestamps_s` must have shape \(300,\)"):
        track(iter(list(frames)), timestamps_s=np.arange(10.0), cm_per_px=0.01)
