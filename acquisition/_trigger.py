"""Software motion trigger: fires when a frame differs enough from a baseline."""

from __future__ import annotations

import numpy as np


class MotionTrigger:
    """Fire on the first frame that differs from the resting scene.

    The first `baseline_frames` frames after arming define the reference
    (their mean) and the noise of the statistic: the mean absolute residual
    [counts] of the frame after the best affine fit ``a * reference + b``
    (which removes lamp flicker and exposure changes: only a change of the
    pattern, i.e. motion, remains). Later frames fire the trigger when the
    statistic exceeds the level: `threshold` if given, else ``max(1.25 *
    mean, mean + n_sigma * std, min_level)`` of the baseline statistics.

    Parameters
    ----------
    threshold : float, counts, optional
        Fixed level of the mean absolute difference; auto when None.
    n_sigma : float
        Auto level: standard deviations of the baseline statistic above its mean.
    baseline_frames : int
        Frames used for the reference (>= 2).
    min_level : float, counts
        Lowest auto level.

    Raises
    ------
    ValueError
        If a parameter is out of range.
    """

    def __init__(self, threshold: float | None = None, *, n_sigma: float = 8.0,
                 baseline_frames: int = 8, min_level: float = 0.25):
        if threshold is not None and not (np.isfinite(threshold) and threshold > 0):
            raise ValueError(f"`threshold` must be > 0, got {threshold}")
        if not n_sigma > 0:
            raise ValueError(f"`n_sigma` must be > 0, got {n_sigma}")
        if int(baseline_frames) != baseline_frames or baseline_frames < 2:
            raise ValueError(f"`baseline_frames` must be an integer >= 2, got {baseline_frames}")
        if not min_level >= 0:
            raise ValueError(f"`min_level` must be >= 0, got {min_level}")
        self.threshold = threshold
        self.n_sigma = float(n_sigma)
        self.baseline_frames = int(baseline_frames)
        self.min_level = float(min_level)
        self.reset()

    def reset(self) -> None:
        """Forget the baseline (called on arming)."""
        self._baseline: list[np.ndarray] = []
        self._reference: np.ndarray | None = None
        self.level: float | None = None
        self.statistic: float | None = None

    def update(self, frame: np.ndarray) -> bool:
        """Feed one frame; return True when it fires the trigger."""
        frame = np.asarray(frame, dtype=np.float64)
        if self._reference is None:
            self._baseline.append(frame)
            if len(self._baseline) == self.baseline_frames:
                stack = np.stack(self._baseline)
                self._reference = stack.mean(axis=0)
                stats = np.array([self._residual(frame) for frame in stack])
                stats *= np.sqrt(self.baseline_frames / (self.baseline_frames - 1.0))
                if self.threshold is not None:
                    self.level = float(self.threshold)
                else:
                    mean, std = float(stats.mean()), float(stats.std())
                    self.level = max(1.25 * mean, mean + self.n_sigma * std, self.min_level)
                self._baseline = []
            return False
        self.statistic = self._residual(frame)
        return self.statistic > self.level

    def _residual(self, frame: np.ndarray) -> float:
        """Mean |frame - (a * reference + b)| with a, b fitted by least squares."""
        reference = self._reference - self._reference.mean()
        centred = frame - frame.mean()
        power = float(np.sum(reference * reference))
        gain = float(np.sum(centred * reference)) / power if power > 0 else 0.0
        return float(np.abs(centred - gain * reference).mean())

    def to_dict(self) -> dict:
        """JSON-safe settings and the level used."""
        return {
            "mode": "motion",
            "threshold": self.threshold,
            "n_sigma": self.n_sigma,
            "baseline_frames": self.baseline_frames,
            "level": self.level,
            "statistic": self.statistic,
        }
