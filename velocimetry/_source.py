"""Frames from memory, from a sliceable array-like (HDF5 dataset, memmap) or an iterator.

Everything `track` does with the frames themselves is done here, chunk by
chunk: the rod's columns are found from a few frames, each chunk is
reduced to its column profiles, and a few frames are kept for the pixel
noise. The rest of the pipeline works on the (n, rows) profiles, so a
recording larger than memory is processed with one chunk of frames in
memory at a time; the profiles are float32 for integer frames of up to 16
bits and when they would exceed `FLOAT32_ABOVE` values (64 M: ~128,000
frames of 512 rows), float64 otherwise, whatever the source, so chunked and
in-memory inputs give identical results.
"""

from __future__ import annotations

import itertools

import numpy as np

from ._checks import check_frames, check_roi
from ._profiles import column_profiles, find_rod

CHUNK_FRAMES = 2048
FLOAT32_ABOVE = 2**26
_SAMPLE_FRAMES = 16
HEAD_FRAMES = 16  # the first frames, kept whatever the chunking (see `head`)


class FrameSource:
    """The frames' shape, dtype, random access to a few frames, chunks of frames.

    Parameters
    ----------
    frames : ndarray, array-like or iterable
        (n, rows, cols) ndarray; any object with ``shape``, ``dtype`` and
        slicing along the first axis (h5py Dataset, memmap, zarr); or an
        iterable of (rows, cols) frames (read once, in order).
    """

    def __init__(self, frames, *, chunk_frames: int = CHUNK_FRAMES):
        self.chunk_frames = int(chunk_frames)
        self._stash = None
        if isinstance(frames, np.ndarray) or not (hasattr(frames, "shape") and hasattr(frames, "dtype")
                                                   and hasattr(frames, "__getitem__")):
            if isinstance(frames, np.ndarray) or not _is_stream(frames):
                frames = check_frames(frames)
        if _is_stream(frames):
            self._iterator = iter(frames)
            first = [np.asarray(f) for f in itertools.islice(self._iterator, self.chunk_frames)]
            if not first:
                raise ValueError("`frames` must hold at least 2 frames to measure motion, got 0")
            self._stash = check_frames(np.stack(first), min_frames=1)
            self._head = self._stash[:HEAD_FRAMES].copy()
            self.frames = None
            self.n = None
            self.dtype = self._stash.dtype
            self.rows, self.cols = self._stash.shape[1:]
        else:
            self.frames = frames
            shape = tuple(int(v) for v in frames.shape)
            dtype = np.dtype(frames.dtype)
            if dtype.kind not in "uif":
                raise TypeError(f"`frames` must have an integer or float dtype, got {dtype}")
            if len(shape) != 3:
                raise ValueError(
                    f"`frames` must be 3-D (n, rows, cols) with the rod along rows, got shape {shape}")
            if shape[0] < 2:
                raise ValueError(f"`frames` must hold at least 2 frames to measure motion, got {shape[0]}")
            if shape[1] < 8 or shape[2] < 1:
                raise ValueError(f"`frames` must have at least 8 rows and 1 column, got shape {shape}")
            self.n, self.rows, self.cols = shape
            self.dtype = dtype

    @property
    def streamed(self) -> bool:
        return self.frames is None

    def take(self, indices) -> np.ndarray:
        """Frames at ``indices`` (for a stream: from the first chunk, evenly)."""
        indices = np.asarray(indices, dtype=int)
        if self.streamed:
            count = min(indices.size, self._stash.shape[0])
            picks = np.unique(np.linspace(0, self._stash.shape[0] - 1, count).round().astype(int))
            return self._stash[picks]
        if isinstance(self.frames, np.ndarray):
            return self.frames[indices]
        return np.stack([np.asarray(self.frames[int(i)]) for i in indices])

    def head(self) -> np.ndarray:
        """The first ``HEAD_FRAMES`` frames (fewer if the recording is shorter): the same frames
        whatever the source and its chunking, so what is measured on them (the pixel noise that
        enters the errors) is identical between the in-memory and the chunked paths."""
        if self.streamed:
            return self._head
        return self.take(np.arange(min(self.n, HEAD_FRAMES)))

    def find_roi(self, roi, threshold: float):
        """The checked ``roi``, or the rod found on 16 frames spread over the recording."""
        if roi is not None:
            return check_roi(roi, (self.rows, self.cols))
        if self.streamed:
            return find_rod(self._stash, threshold=threshold)
        picks = np.unique(np.linspace(0, self.n - 1, min(self.n, _SAMPLE_FRAMES)).round().astype(int))
        return find_rod(self.take(picks), threshold=threshold)

    def profiles(self, roi, progress=None, *, share: float = 1.0) -> np.ndarray:
        """Column profiles of all frames, chunk by chunk (see the module's dtype rule)."""
        rows = roi[1] - roi[0]
        if self.streamed:
            return self._stream_profiles(roi, progress, share)
        out = np.empty((self.n, rows), dtype=self.profile_dtype(self.n * rows))
        for start in range(0, self.n, self.chunk_frames):
            chunk = check_frames(np.asarray(self.frames[start : start + self.chunk_frames]), min_frames=1)
            column_profiles(chunk, roi, out=out[start : start + chunk.shape[0]])
            if progress is not None:
                progress(share * min(1.0, (start + chunk.shape[0]) / self.n))
        return out

    def profile_dtype(self, values: int):
        """float32 for integer frames of up to 16 bits (a mean of integers: float32 holds it to
        6e-8, far below their quantisation noise; half the memory traffic of every later pass)
        and for more than `FLOAT32_ABOVE` values; float64 otherwise."""
        small_int = self.dtype.kind in "ui" and self.dtype.itemsize <= 2
        return np.float32 if small_int or values > FLOAT32_ABOVE else np.float64

    def _stream_profiles(self, roi, progress, share):
        parts = [column_profiles(self._stash, roi)]
        count = self._stash.shape[0]
        while True:
            block = [np.asarray(f) for f in itertools.islice(self._iterator, self.chunk_frames)]
            if not block:
                break
            chunk = check_frames(np.stack(block), min_frames=1)
            if chunk.shape[1:] != (self.rows, self.cols) or chunk.dtype != self.dtype:
                raise ValueError("`frames`: every frame must have the first frame's shape and dtype")
            if self._head.shape[0] < HEAD_FRAMES:
                self._head = np.concatenate([self._head, chunk[: HEAD_FRAMES - self._head.shape[0]]])
            parts.append(column_profiles(chunk, roi))
            count += chunk.shape[0]
            if progress is not None:  # the length is unknown: approach the share slowly
                progress(share * count / (count + self.chunk_frames))
        self.n = count
        if count < 2:
            raise ValueError(f"`frames` must hold at least 2 frames to measure motion, got {count}")
        dtype = self.profile_dtype(count * parts[0].shape[1])
        out = np.concatenate([p.astype(dtype, copy=False) for p in parts])
        if progress is not None:
            progress(share)
        return out


def _is_stream(frames) -> bool:
    """An iterable that is not an array (a generator, a list of frames is an array)."""
    if isinstance(frames, (np.ndarray, list, tuple, str, bytes, dict)) or frames is None:
        return False
    return hasattr(frames, "__iter__") and not hasattr(frames, "shape")
