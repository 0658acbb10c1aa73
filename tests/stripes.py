"""A small, independent generator of striped-rod frames for the tests.

The rod runs along rows (axis 1), centred in the columns; the stripes are a
square wave of pitch ``pitch_px`` integrated exactly over each pixel's area
(so sub-pixel shifts are rendered without interpolation error). Row 0 is the
top of the scene: a positive ``shift_px`` moves the pattern toward larger row
indices, i.e. a falling rod (z decreases).
"""

from __future__ import annotations

import numpy as np


def _square_wave_integral(x: np.ndarray, pitch: float, duty: float) -> np.ndarray:
    """Integral from 0 to x of a 0/1 square wave that is 1 on [0, duty*pitch)."""
    periods = np.floor(x / pitch)
    rem = x - periods * pitch
    return periods * duty * pitch + np.minimum(rem, duty * pitch)


def render_stripes(
    shifts_px,
    *,
    rows: int = 512,
    cols: int = 48,
    pitch_px: float = 8.0,
    duty: float = 0.5,
    rod_cols: tuple[int, int] | None = None,
    background: float = 10.0,
    dark: float = 40.0,
    bright: float = 200.0,
    noise_sigma: float = 0.0,
    dtype=np.uint8,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Render frames whose stripes are displaced by ``shifts_px`` rows.

    Parameters
    ----------
    shifts_px : (n,) array_like of float, px
        Displacement of the pattern in each frame, toward larger row index.
    noise_sigma : float, grey levels
        Standard deviation of additive Gaussian noise (needs ``rng``).
    dtype : numpy dtype
        Integer dtypes are rounded and clipped to their range.

    Returns
    -------
    frames : (n, rows, cols) ndarray of ``dtype``
    """
    shifts = np.atleast_1d(np.asarray(shifts_px, dtype=float))
    if rod_cols is None:
        width = max(cols // 2, 1)
        start = (cols - width) // 2
        rod_cols = (start, start + width)
    edges = np.arange(rows + 1, dtype=float)
    frames = np.full((shifts.size, rows, cols), background, dtype=float)
    for i, shift in enumerate(shifts):
        # pixel [r, r+1) sees the pattern at [r - shift, r + 1 - shift)
        cum = _square_wave_integral(edges - shift + 1000.0 * pitch_px, pitch_px, duty)
        white_fraction = np.diff(cum)
        profile = dark + (bright - dark) * white_fraction
        frames[i, :, rod_cols[0] : rod_cols[1]] = profile[:, None]
    if noise_sigma > 0:
        if rng is None:
            raise ValueError("`rng` is required when noise_sigma > 0")
        frames = frames + rng.normal(0.0, noise_sigma, frames.shape)
    if np.issubdtype(np.dtype(dtype), np.integer):
        info = np.iinfo(dtype)
        frames = np.clip(np.rint(frames), info.min, info.max)
    return frames.astype(dtype)
