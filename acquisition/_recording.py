"""The `Recording`: frames, their timestamps and ids, and a plain-dict meta."""

from __future__ import annotations

import copy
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


def _check_frames(frames) -> np.ndarray:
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
    frames : (n, rows, cols) ndarray, integer, float or bool dtype, counts
        Row 0 is the top of the scene; a falling rod moves toward larger rows.
        The dtype is kept as given (no copy when already an ndarray).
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

    frames: np.ndarray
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
