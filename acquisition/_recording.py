"""The `Recording`: frames, their timestamps and ids, and a plain-dict meta."""

from __future__ import annotations

import copy
import operator
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

# Keys every recording's meta carries (filled with defaults when missing).
META_DEFAULTS = {
    "source": "unknown",
    "frame_rate_hz": None,
    "exposure_s": None,
    "bit_depth": None,
    "cm_per_px": None,
    "stripe_pitch_cm": None,
    "dropped_frames": 0,
    "timestamp_source": "unknown",
    "notes": [],
    "sample": {},
}


class LazyFrames:
    """A read-only (n, rows, cols) frame stack decoded from a file on demand.

    What a `Recording` holds when its frames cannot be a plain (memory-mapped)
    ndarray, e.g. packed 10/12-bit pixels: indexing reads and decodes only the
    frames asked for, ``np.asarray(frames)`` decodes them all, and
    `iter_chunks` walks the stack a block at a time (what `write_recording`
    does, so converting a 4 GB file never holds it in memory).

    Parameters
    ----------
    read : callable(start, stop) -> (stop - start, rows, cols) ndarray
        Decodes frames ``start..stop-1`` (0 <= start < stop <= n).
    n_frames : int
    frame_shape : (rows, cols) of int
    dtype : numpy dtype
        Dtype of the decoded frames (`read` must return it).
    """

    ndim = 3

    def __init__(self, read: Callable[[int, int], np.ndarray], n_frames: int,
                 frame_shape: tuple[int, int], dtype):
        self._read = read
        self.shape = (int(n_frames),) + tuple(int(v) for v in frame_shape)
        self.dtype = np.dtype(dtype)

    @property
    def size(self) -> int:
        """Number of pixels in the whole stack."""
        return int(np.prod(self.shape))

    @property
    def nbytes(self) -> int:
        """Decoded size in bytes."""
        return self.size * self.dtype.itemsize

    def __len__(self) -> int:
        return self.shape[0]

    def _read_range(self, start: int, stop: int) -> np.ndarray:
        if stop <= start:
            return np.empty((0,) + self.shape[1:], dtype=self.dtype)
        return self._read(start, stop)

    def __getitem__(self, key):
        rest = ()
        if isinstance(key, tuple):
            key, rest = (key[0], key[1:]) if key else (slice(None), ())
        if isinstance(key, slice):
            start, stop, step = key.indices(len(self))
            if step == 1:
                block = self._read_range(start, stop)
            else:
                block = self._take(np.arange(start, stop, step))
        elif key is Ellipsis:
            block = self._read_range(0, len(self))
        elif isinstance(key, (np.ndarray, list)):
            block = self._take(np.asarray(key))
        else:
            index = operator.index(key)
            if not -len(self) <= index < len(self):
                raise IndexError(f"frame index {index} out of range for {len(self)} frames")
            index %= len(self)
            block = self._read_range(index, index + 1)[0]
            return block[rest] if rest else block
        return block[(slice(None),) + rest] if rest else block

    def _take(self, indices: np.ndarray) -> np.ndarray:
        if indices.dtype == np.bool_:
            indices = np.flatnonzero(indices)
        indices = np.where(indices < 0, indices + len(self), indices).astype(np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= len(self)):
            raise IndexError(f"frame index out of range for {len(self)} frames")
        out = np.empty((indices.size,) + self.shape[1:], dtype=self.dtype)
        for k, index in enumerate(indices):
            out[k] = self._read_range(int(index), int(index) + 1)[0]
        return out

    def __array__(self, dtype=None, copy=None):
        frames = self._read_range(0, len(self))
        return frames if dtype is None else frames.astype(dtype, copy=False)

    def __iter__(self):
        for start, block in self.iter_chunks():
            yield from block

    def iter_chunks(self, chunk_frames: int = 64) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(start, frames[start:start + chunk_frames])`` over the stack."""
        return iter_frame_chunks(self, chunk_frames)

    def astype(self, dtype, copy: bool = True) -> np.ndarray:
        """All frames decoded, as an ndarray of `dtype`."""
        return np.asarray(self).astype(dtype, copy=copy)

    def __repr__(self) -> str:
        return f"LazyFrames(shape={self.shape}, dtype={self.dtype})"


def iter_frame_chunks(frames, chunk_frames: int = 64) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(start, block)`` blocks of at most `chunk_frames` frames.

    Works for an ndarray (including a memory map: each block is read from
    disk only when taken) and for `LazyFrames`.
    """
    if isinstance(chunk_frames, bool) or not isinstance(chunk_frames, (int, np.integer)) \
            or chunk_frames < 1:
        raise ValueError(f"`chunk_frames` must be an integer >= 1, got {chunk_frames!r}")
    for start in range(0, len(frames), int(chunk_frames)):
        yield start, np.asarray(frames[start:start + int(chunk_frames)])


def _check_frames(frames):
    if isinstance(frames, LazyFrames):
        return frames
    if not isinstance(frames, np.ndarray):
        raise TypeError(f"`frames` must be a numpy ndarray, got {type(frames).__name__}")
    if frames.ndim != 3:
        raise ValueError(
            f"`frames` must have shape (n, rows, cols), got ndim={frames.ndim} "
            f"shape={frames.shape}"
        )
    if not (np.issubdtype(frames.dtype, np.integer) or np.issubdtype(frames.dtype, np.floating)
            or frames.dtype == np.bool_):
        raise TypeError(f"`frames` must have an integer, float or bool dtype, got {frames.dtype}")
    return frames


def _check_timestamps(timestamps_s, n: int) -> np.ndarray:
    timestamps = np.asarray(timestamps_s, dtype=np.float64)
    if timestamps.shape != (n,):
        raise ValueError(
            f"`timestamps_s` must have shape ({n},) to match the frames, got {timestamps.shape}"
        )
    if not np.all(np.isfinite(timestamps)):
        raise ValueError("`timestamps_s` must be finite")
    return timestamps


def _check_frame_ids(frame_ids, n: int) -> np.ndarray:
    ids = np.asarray(frame_ids)
    if ids.shape != (n,):
        raise ValueError(f"`frame_ids` must have shape ({n},) to match the frames, got {ids.shape}")
    if n and not np.issubdtype(ids.dtype, np.integer):
        if not np.all(np.isfinite(ids)) or not np.all(ids == np.round(ids)):
            raise TypeError("`frame_ids` must be integers")
    ids = ids.astype(np.int64)
    if n > 1 and np.any(np.diff(ids) <= 0):
        raise ValueError("`frame_ids` must be strictly increasing")
    return ids


@dataclass(frozen=True, eq=False)
class Recording:
    """A recorded sequence of frames with per-frame time and id.

    Parameters
    ----------
    frames : (n, rows, cols) ndarray or LazyFrames, integer, float or bool dtype, counts
        Row 0 is the top of the scene; a falling rod moves toward larger rows.
        The dtype is kept as given (no copy when already an ndarray). Files
        read from camera formats give a memory-mapped ndarray view (8/16-bit
        pixels) or a `LazyFrames` stack (packed pixels); both index like an
        array and are read from disk only where indexed.
    timestamps_s : (n,) array_like of float, s
        Mid-exposure time of each frame.
    frame_ids : (n,) array_like of int
        The camera's frame counter; gaps mark dropped frames.
    meta : dict, optional
        Plain metadata: ``source``, ``frame_rate_hz``, ``exposure_s``,
        ``bit_depth``, ``cm_per_px``, ``stripe_pitch_cm``, ``dropped_frames``,
        ``timestamp_source``, ``notes`` (list of str), ``sample`` (dict of the
        projectile and medium properties) and, for synthetic recordings,
        ``truth`` (dict: ``t_s``, ``z_cm``, ``v_cm_s`` arrays and the true
        parameters). Missing standard keys are filled with defaults.

    Raises
    ------
    TypeError, ValueError
        On a wrong kind or shape of any argument.
    """

    frames: np.ndarray | LazyFrames
    timestamps_s: np.ndarray
    frame_ids: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        frames = _check_frames(self.frames)
        n = frames.shape[0]
        object.__setattr__(self, "timestamps_s", _check_timestamps(self.timestamps_s, n))
        object.__setattr__(self, "frame_ids", _check_frame_ids(self.frame_ids, n))
        if not isinstance(self.meta, dict):
            raise TypeError(f"`meta` must be a dict, got {type(self.meta).__name__}")
        meta = dict(self.meta)
        for key, default in META_DEFAULTS.items():
            meta.setdefault(key, copy.deepcopy(default))
        object.__setattr__(self, "meta", meta)

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self)

    @property
    def frame_interval_s(self) -> float:
        """Nominal frame interval [s] (1/frame_rate_hz, else median timestamp step)."""
        rate = self.meta.get("frame_rate_hz")
        if rate:
            return 1.0 / float(rate)
        if len(self) < 2:
            return float("nan")
        steps = np.diff(self.timestamps_s) / np.diff(self.frame_ids)
        return float(np.median(steps))

    def save(self, path, *, compression: str = "gzip", compression_level: int = 4) -> None:
        """Write the recording to HDF5 (see `acquisition.write_recording`)."""
        from ._hdf5 import write_recording

        write_recording(self, path, compression=compression, compression_level=compression_level)

    def __repr__(self) -> str:
        return (
            f"Recording(n_frames={len(self)}, shape={self.frames.shape[1:]}, "
            f"dtype={self.frames.dtype}, source={self.meta.get('source')!r})"
        )
