"""The record every shift estimator returns, and helpers they share."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Estimate:
    """Per-frame shifts of the measured frames, from one estimator.

    Attributes
    ----------
    shift_px, shift_err_px : (m,) ndarray, px
        Shift toward larger rows of each measured frame (same origin as the
        first pass) and its independent 1-sigma error.
    contrast : (m,) ndarray, grey levels
        Peak-to-peak stripe contrast each frame shows (for the SNR).
    noise : (m,) ndarray
        Residual rms of each profile (grey levels, or relative for the
        template estimators).
    pitch_px : float, px
        The stripe pitch after the estimator's refinement.
    scale_rel_err : float
        1-sigma relative error of ``pitch_px`` (NaN when not estimated).
    estimator : str
        What ran: "phase", "template", "square-template" or "rodmap".
    frames_used : (k,) ndarray of int
        Positions (in the measured frames) of the frames its model was learned on.
    notes : list of str
        Warnings to pass on.
    slow_err_px : (m,) ndarray or None, px
        A slowly varying error common to neighbouring frames (not in the
        track's third differences), added to ``shift_err_px`` after the
        errors are calibrated to the track's white noise.
    map_err_px : (m,) ndarray or None, px
        A second slow error: from the noise of the learned map each frame
        was registered to (frames that see the same part of the map share
        it, so it is common to the frames that fix the origin), in the
        units of ``shift_err_px`` before calibration.
    walk_err_px : (m,) ndarray or None, px
        The warp correction's noise as a random walk of the frames' stretch
        noise along the track from the first frame, before calibration
        (``measure`` states it only in views shorter than
        ``FINE_MAP_VIEW_PX``: in a long view the stretches are not
        independent of the map, and the correction does not walk).
    """

    shift_px: np.ndarray
    shift_err_px: np.ndarray
    contrast: np.ndarray
    noise: np.ndarray
    pitch_px: float
    scale_rel_err: float
    estimator: str
    frames_used: np.ndarray
    notes: list = field(default_factory=list)
    slow_err_px: np.ndarray | None = None
    map_err_px: np.ndarray | None = None
    walk_err_px: np.ndarray | None = None
    map_knots_per_px: int | None = None  # the irregularity map's resolution used (rod map)


def evenly(index: np.ndarray, count: int) -> np.ndarray:
    """Up to ``count`` evenly spaced entries of ``index``."""
    if index.size <= count:
        return index
    return index[np.unique(np.linspace(0, index.size - 1, count).round().astype(int))]


def normalised(profiles: np.ndarray) -> np.ndarray:
    """Profiles divided by their mean level."""
    level = profiles.mean(axis=1, keepdims=True)
    return profiles / np.where(level != 0, level, 1.0)
