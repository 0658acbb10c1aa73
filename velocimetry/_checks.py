"""Argument checks shared by the public functions (run before any work)."""

from __future__ import annotations

import math
import numbers

import numpy as np


def check_frames(frames, *, min_frames: int = 2) -> np.ndarray:
    """Return ``frames`` as an ndarray after checking shape, dtype and finiteness."""
    if not isinstance(frames, np.ndarray):
        if isinstance(frames, (str, bytes, dict)) or frames is None:
            raise TypeError(f"`frames` must be an (n, rows, cols) array, got {type(frames).__name__}")
        frames = np.asarray(frames)
    kind = frames.dtype.kind
    if kind not in "uif":
        raise TypeError(
            f"`frames` must have an integer or float dtype, got {frames.dtype}"
        )
    if frames.ndim != 3:
        raise ValueError(
            f"`frames` must be 3-D (n, rows, cols) with the rod along rows, got shape {frames.shape}"
        )
    n, rows, cols = frames.shape
    if n < min_frames:
        raise ValueError(
            f"`frames` must hold at least {min_frames} frames to measure motion, got {n}"
        )
    if rows < 8 or cols < 1:
        raise ValueError(f"`frames` must have at least 8 rows and 1 column, got shape {frames.shape}")
    if kind == "f" and not np.isfinite(frames).all():
        bad = int(np.count_nonzero(~np.isfinite(frames)))
        raise ValueError(f"`frames` must be finite: {bad} NaN or inf pixels")
    return frames


def check_positive(name: str, value) -> float:
    """A finite float > 0, or a ValueError/TypeError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a real number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"`{name}` must be finite and > 0, got {value}")
    return value


def check_times(n: int, frame_interval_s, timestamps_s) -> np.ndarray:
    """The (n,) sample times in s from exactly one of the two arguments."""
    if (frame_interval_s is None) == (timestamps_s is None):
        raise ValueError(
            "give exactly one of `frame_interval_s` and `timestamps_s` "
            f"(got {'both' if frame_interval_s is not None else 'neither'})"
        )
    if frame_interval_s is not None:
        dt = check_positive("frame_interval_s", frame_interval_s)
        return np.arange(n, dtype=float) * dt
    t_s = np.asarray(timestamps_s, dtype=float)
    if t_s.shape != (n,):
        raise ValueError(f"`timestamps_s` must have shape ({n},) (one per frame), got {t_s.shape}")
    if not np.isfinite(t_s).all():
        raise ValueError("`timestamps_s` must be finite")
    if np.any(np.diff(t_s) <= 0):
        raise ValueError("`timestamps_s` must be strictly increasing")
    return t_s


def check_calibration(cm_per_px, stripe_pitch_cm) -> tuple[float | None, float | None]:
    """Exactly one of ``cm_per_px`` and ``stripe_pitch_cm``, checked."""
    if (cm_per_px is None) == (stripe_pitch_cm is None):
        raise ValueError(
            "give exactly one of `cm_per_px` and `stripe_pitch_cm` "
            f"(got {'both' if cm_per_px is not None else 'neither'})"
        )
    if cm_per_px is not None:
        return check_positive("cm_per_px", cm_per_px), None
    return None, check_positive("stripe_pitch_cm", stripe_pitch_cm)


def check_roi(roi, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """``roi`` as (row_start, row_stop, col_start, col_stop) inside ``shape``.

    A pair (col_start, col_stop) selects columns over all rows.
    """
    rows, cols = shape
    try:
        values = tuple(roi)
    except TypeError:
        raise TypeError(f"`roi` must be a tuple of ints, got {type(roi).__name__}") from None
    if len(values) == 2:
        values = (0, rows) + values
    if len(values) != 4 or not all(
        isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in values
    ):
        raise TypeError(
            "`roi` must be (row_start, row_stop, col_start, col_stop) or (col_start, col_stop) ints, "
            f"got {roi!r}"
        )
    r0, r1, c0, c1 = (int(v) for v in values)
    if not (0 <= r0 < r1 <= rows and 0 <= c0 < c1 <= cols):
        raise ValueError(f"`roi` {roi!r} must lie inside the frame (rows={rows}, cols={cols})")
    if r1 - r0 < 8:
        raise ValueError(f"`roi` must span at least 8 rows, got {r1 - r0}")
    return r0, r1, c0, c1
