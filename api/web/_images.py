"""A stored recording as pictures: one frame, and the kymograph (column profile vs time).

Recordings are immutable once stored, so the frames read for one picture are
kept for the next (a small cache keyed by the file's path, size and mtime):
scrubbing through frames reads the file once.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

@dataclass(frozen=True)
class FrameStack:
    """A recording's frames with the grey levels that map to black and white."""

    frames: np.ndarray
    timestamps_s: np.ndarray
    black: float
    white: float


_CACHE_SIZE = 2
_cache: OrderedDict[tuple, FrameStack] = OrderedDict()
_cache_lock = threading.Lock()


def _levels(frames: np.ndarray) -> tuple[float, float]:
    """0.5 and 99.5 percentiles of up to 64 frames spread over the recording."""
    pick = np.linspace(0, frames.shape[0] - 1, min(64, frames.shape[0])).astype(int)
    sample = np.asarray(frames[pick], dtype=float)
    black, white = np.nanpercentile(sample, [0.5, 99.5])
    if not white > black:
        white = black + 1.0
    return float(black), float(white)


def frame_stack(path: Path, read_recording) -> FrameStack:
    """The frames of the recording at ``path`` (cached; ``read_recording(path)`` on a miss)."""
    stat = path.stat()
    key = (str(path), stat.st_size, stat.st_mtime_ns)
    with _cache_lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    recording = read_recording(path)
    frames = np.asarray(recording.frames)
    stack = FrameStack(frames, np.asarray(recording.timestamps_s, dtype=float), *_levels(frames))
    with _cache_lock:
        _cache[key] = stack
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return stack


def _to_png(image: np.ndarray, black: float, white: float) -> bytes:
    scaled = (np.asarray(image, dtype=float) - black) * (255.0 / (white - black))
    grey = np.clip(np.nan_to_num(scaled, nan=0.0), 0, 255).astype(np.uint8)
    ok, encoded = cv2.imencode(".png", grey)
    if not ok:  # pragma: no cover - cv2 encodes any 2-d uint8 image
        raise RuntimeError("PNG encoding failed")
    return encoded.tobytes()


def frame_png(stack: FrameStack, index: int) -> bytes:
    """Frame ``index`` as an 8-bit grey PNG (rows, cols), levels of the whole recording."""
    n = stack.frames.shape[0]
    if not 0 <= index < n:
        raise IndexError(f"`index` must be in [0, {n - 1}], got {index}")
    return _to_png(stack.frames[index], stack.black, stack.white)


def kymograph_every(n_frames: int, max_columns: int) -> int:
    """Keep every n-th frame so the kymograph has at most ``max_columns`` columns."""
    return max(1, math.ceil(n_frames / max_columns))


def kymograph_png(stack: FrameStack, max_columns: int) -> tuple[bytes, int]:
    """The column profile (mean over the middle half of the columns) against time.

    Rows of the image are the frame rows (position along the rod axis), its
    columns are time, every ``every``-th frame. Returns ``(png, every)``.
    """
    frames = stack.frames
    n, _, cols = frames.shape
    every = kymograph_every(n, max_columns)
    lo, hi = cols // 4, max(cols // 4 + 1, cols - cols // 4)
    profile = np.asarray(frames[::every, :, lo:hi], dtype=float).mean(axis=2)  # (time, rows)
    black, white = np.nanpercentile(profile, [0.5, 99.5])
    if not white > black:
        white = black + 1.0
    return _to_png(profile.T, float(black), float(white)), every
