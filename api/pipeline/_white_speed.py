"""The white part of a track's stated error model, checked against the track's own third differences by speed."""

from __future__ import annotations

import numpy as np

SPEED_CLASSES_PX = (0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0)
"""Lower edges (px per frame) of the speed classes of :func:`white_by_speed` (the last is open)."""
_MIN_WINDOWS = 32  # third differences a speed class needs for its own factor
_CHI2_1_MEDIAN = 0.45493642311957283  # median of chi^2 with 1 degree of freedom


def white_by_speed(z_px: np.ndarray, white_px: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Factor (>= 1, per sample) on the stated white error of samples moving faster than 1 px per frame.

    Parameters
    ----------
    z_px : (n,) ndarray of float, px
        The track's valid positions, in time order.
    white_px : (n,) ndarray of float, px
        Their stated white (frame-to-frame independent) errors, > 0.
    t_s : (n,) ndarray of float, s
        Their times (an invalid or dropped frame leaves a gap, which no
        third difference straddles).

    Notes
    -----
    velocimetry calibrates the white part with one factor per track, which
    its many slow frames set. With an irregular print (the stripes' edge
    jitter) the error of a fast frame is not that: a frame moving a few px
    sees a part of the print its neighbours do not, and what the rod map
    and its warp correction leave of the print changes from frame to frame.
    Measured against the truth on the demo's constant-coefficient drops
    (64x16 px, 20 kHz, 27 per seed, seeds 0-4), the errors' third
    differences over the stated were 0.6-0.8 in variance below 1 px per
    frame, ~0.9 at 1-2, 1.3-1.4 at 2-3, 1.7-2.1 at 3-4 and 3-4 at 4-5 px
    per frame; with a perfectly periodic print 0.9-1.1 at every speed. Those
    fast frames are the ones before and after the contact, from which the
    fits take v0 and d1. So the track's own third differences (4
    consecutive samples evenly spaced in time) are compared with the stated
    white errors in classes of speed (``SPEED_CLASSES_PX``): each class with
    at least 32 windows gets the mean ratio of the windows within 5 sigma of
    its median's scale (the impact's jump in acceleration makes a few
    outliers), a class with fewer its slower neighbour's, and the samples
    moving faster than 1 px per frame get its square root where it exceeds
    1 (the slow samples keep the track's calibration). The true motion's
    third difference is far below the noise except at the impact.
    """
    z = np.asarray(z_px, dtype=float)
    white = np.asarray(white_px, dtype=float)
    t = np.asarray(t_s, dtype=float)
    n = z.size
    factor = np.ones(n)
    if n < _MIN_WINDOWS + 3 or not (np.all(np.isfinite(z)) and np.all(np.isfinite(white))
                                    and np.all(white > 0)):
        return factor
    dt = np.diff(t)
    frame_s = float(np.min(dt)) if dt.size else 0.0
    if not frame_s > 0:
        return factor
    even = np.abs(dt - frame_s) <= 1e-6 * frame_s  # consecutive frames (no invalid or dropped one)
    start = np.flatnonzero(even[:-2] & even[1:-1] & even[2:])
    if start.size < _MIN_WINDOWS:
        return factor
    third = z[start + 3] - 3.0 * z[start + 2] + 3.0 * z[start + 1] - z[start]
    w2 = white**2
    stated = w2[start + 3] + 9.0 * w2[start + 2] + 9.0 * w2[start + 1] + w2[start]
    edges = np.asarray(SPEED_CLASSES_PX)
    window_class = np.digitize(np.abs(z[start + 3] - z[start]) / 3.0, edges) - 1
    ratio = np.ones(edges.size)
    for k in range(1, edges.size):  # class 0 (below 1 px per frame) keeps the calibration
        q = third[window_class == k] ** 2 / stated[window_class == k]
        typical = float(np.median(q)) / _CHI2_1_MEDIAN if q.size >= _MIN_WINDOWS else 0.0
        ratio[k] = float(np.mean(q[q < 25.0 * typical])) if typical > 0 else ratio[k - 1]
    speed = np.abs(np.gradient(z, t)) * frame_s  # px per frame
    return np.sqrt(np.maximum(ratio[np.digitize(speed, edges) - 1], 1.0))
