"""Fixtures and an independent stripe-displacement estimator for acquisition tests."""

from __future__ import annotations

import numpy as np
import pytest

from acquisition import Optics

# Every effect off: area-integrated sharp stripes only, float64 counts.
IDEAL = dict(
    edge_blur_px=0.0, print_jitter_px=0.0, illumination_rows=0.0, illumination_cols=0.0,
    flicker_amplitude=0.0, flicker_rms=0.0, motion_blur=False, shot_noise=False,
    read_noise_e=0.0, bit_depth=None, drop_probability=0.0, timestamp_jitter_s=0.0,
)
SMALL = dict(rows=96, cols=16, rod_width_px=8.0)


@pytest.fixture
def ideal_optics() -> Optics:
    """Small frames with every optical/sensor effect switched off."""
    return Optics(**SMALL, **IDEAL)


@pytest.fixture
def small_optics() -> Optics:
    """Small frames with all the default effects on."""
    return Optics(**SMALL)


def fundamental_shift_px(frames: np.ndarray, pitch_px: float, column: int) -> np.ndarray:
    """Displacement (toward larger rows) of the stripes since frame 0 [px].

    Independent of the velocimetry package: the phase of the stripe
    fundamental (known pitch) along one column, Hann-windowed, unwrapped
    frame to frame (valid while frames move by < pitch/2).
    """
    profiles = np.asarray(frames[:, :, column], dtype=np.float64)
    profiles = profiles - profiles.mean(axis=1, keepdims=True)
    rows = np.arange(profiles.shape[1])
    window = np.hanning(profiles.shape[1])
    phasor = (profiles * window) @ np.exp(-2j * np.pi * rows / pitch_px)
    phase = np.unwrap(np.angle(phasor))
    return -(phase - phase[0]) * pitch_px / (2 * np.pi)
