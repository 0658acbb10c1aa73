"""Dropped-frame detection from frame ids and timestamps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DroppedFrames:
    """Where frames went missing in a recording.

    Attributes
    ----------
    count : int
        Total number of missing frames.
    gap_after : (g,) ndarray of int
        Index (into the recording) of the last frame before each gap.
    gap_sizes : (g,) ndarray of int
        Number of frames missing in each gap.
    method : str
        ``"frame_ids"``, ``"timestamps"`` or ``"none"`` (fewer than 2 frames).
    """

    count: int
    gap_after: np.ndarray
    gap_sizes: np.ndarray
    method: str

    def to_dict(self) -> dict:
        """JSON-safe summary."""
        return {
            "count": int(self.count),
            "gap_after": self.gap_after.tolist(),
            "gap_sizes": self.gap_sizes.tolist(),
            "method": self.method,
        }


def detect_dropped_frames(frame_ids=None, timestamps_s=None, *, frame_rate_hz=None,
                          tolerance: float = 0.5) -> DroppedFrames:
    """Find missing frames from gaps in the frame counter or in the timestamps.

    Frame ids are trusted when they are given and not just ``0..n-1`` with
    timestamps contradicting them; otherwise each timestamp step is divided by
    the nominal interval (``1/frame_rate_hz``, else the median step) and the
    excess over one frame, rounded, is counted as missing.

    Parameters
    ----------
    frame_ids : (n,) array_like of int, optional
    timestamps_s : (n,) array_like of float, s, optional
    frame_rate_hz : float, Hz, optional
        Nominal rate; defaults to the median timestamp step.
    tolerance : float
        A timestamp step counts as a gap when it exceeds ``1 + tolerance``
        nominal intervals (default 0.5, i.e. 1.5 intervals).

    Returns
    -------
    DroppedFrames

    Raises
    ------
    ValueError
        If neither input is given, shapes differ, ids are not increasing, or
        `frame_rate_hz` is not > 0.

    Examples
    --------
    >>> detect_dropped_frames([0, 1, 4, 5]).count
    2
    >>> detect_dropped_frames(timestamps_s=[0.0, 1e-4, 4e-4], frame_rate_hz=1e4).count
    2
    """
    if frame_ids is None and timestamps_s is None:
        raise ValueError("give `frame_ids` or `timestamps_s` (or both)")
    if frame_rate_hz is not None and not (np.isfinite(frame_rate_hz) and frame_rate_hz > 0):
        raise ValueError(f"`frame_rate_hz` must be > 0, got {frame_rate_hz}")
    if not tolerance > 0:
        raise ValueError(f"`tolerance` must be > 0, got {tolerance}")
    ids = None if frame_ids is None else np.asarray(frame_ids, dtype=np.int64)
    times = None if timestamps_s is None else np.asarray(timestamps_s, dtype=float)
    if ids is not None and times is not None and ids.shape != times.shape:
        raise ValueError(
            f"`frame_ids` and `timestamps_s` must have the same shape, got {ids.shape} "
            f"and {times.shape}"
        )
    n = (ids if ids is not None else times).size
    empty = np.zeros(0, dtype=np.int64)
    if n < 2:
        return DroppedFrames(0, empty, empty, "none")
    if ids is not None:
        steps = np.diff(ids)
        if np.any(steps <= 0):
            raise ValueError("`frame_ids` must be strictly increasing")
        id_gaps = steps - 1
        trivial = bool(np.all(steps == 1))
        if not trivial or times is None:
            where = np.flatnonzero(id_gaps > 0)
            return DroppedFrames(int(id_gaps.sum()), where, id_gaps[where], "frame_ids")
    dt = np.diff(times)
    nominal = 1.0 / frame_rate_hz if frame_rate_hz else float(np.median(dt))
    if not nominal > 0:
        return DroppedFrames(0, empty, empty, "timestamps")
    ratio = dt / nominal
    gaps = np.where(ratio > 1.0 + tolerance, np.rint(ratio) - 1, 0).astype(np.int64)
    where = np.flatnonzero(gaps > 0)
    return DroppedFrames(int(gaps.sum()), where, gaps[where], "timestamps")
