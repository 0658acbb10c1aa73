"""A small, independent generator of striped-rod frames for the tests.

The rod runs along rows (axis 1), centred in the columns; the stripes are a
square wave of pitch ``pitch_px`` integrated exactly over each pixel's area
(so sub-pixel shifts are rendered without interpolation error). Row 0 is the
top of the scene: a positive ``shift_px`` moves the pattern toward larger row
indices, i.e. a falling rod (z decreases).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

_SQRT_2PI = np.sqrt(2.0 * np.pi)


def _ramp_integral(t: np.ndarray, edge_sigma: float) -> np.ndarray:
    """Integral of a unit step at 0 (blurred by a Gaussian of ``edge_sigma``)."""
    if edge_sigma <= 0:
        return np.maximum(t, 0.0)
    u = t / edge_sigma
    return edge_sigma * (u * ndtr(u) + np.exp(-0.5 * u * u) / _SQRT_2PI)


def _edges_profile(x_edges, shift, pitch, duty, jitter, edge_sigma):
    """Pixel-area fraction of white for stripes with per-stripe edge offsets.

    ``jitter`` is (k, 2): offsets of the rising and falling edge of stripe k
    (stripe k starts at k * pitch in pattern coordinates); the pattern moves
    with ``shift``.
    """
    k = np.arange(jitter.shape[0]) - jitter.shape[0] // 2
    rising = k * pitch + jitter[:, 0] + shift
    falling = k * pitch + duty * pitch + jitter[:, 1] + shift
    cum = _ramp_integral(x_edges[:, None] - rising[None, :], edge_sigma).sum(axis=1)
    cum -= _ramp_integral(x_edges[:, None] - falling[None, :], edge_sigma).sum(axis=1)
    return np.diff(cum)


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
    edge_sigma_px: float = 0.0,
    edge_jitter_px: float = 0.0,
    illumination=None,
    frame_gain=None,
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
    edge_sigma_px : float, px
        Soft edges: the square wave blurred by a Gaussian of this sigma
        (integrated over pixels in closed form).
    edge_jitter_px : float, px
        Printing irregularity: each stripe edge is offset by a fixed normal
        deviate of this sigma (drawn once from ``rng``; moves with the rod).
    illumination : (rows,) array_like, optional
        Uneven light: multiplies the rod's profile row by row.
    frame_gain : (n,) array_like, optional
        Flicker: multiplies the rod's profile frame by frame.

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
    general = edge_sigma_px > 0 or edge_jitter_px > 0
    if general:
        reach = rows + np.abs(shifts).max() + 10 * pitch_px + 10 * edge_sigma_px
        n_stripes = 2 * int(np.ceil(reach / pitch_px)) + 2
        jitter = np.zeros((n_stripes, 2))
        if edge_jitter_px > 0:
            if rng is None:
                raise ValueError("`rng` is required when edge_jitter_px > 0")
            jitter = rng.normal(0.0, edge_jitter_px, (n_stripes, 2))
    light = np.ones(rows) if illumination is None else np.asarray(illumination, dtype=float)
    gains = np.ones(shifts.size) if frame_gain is None else np.asarray(frame_gain, dtype=float)
    for i, shift in enumerate(shifts):
        # pixel [r, r+1) sees the pattern at [r - shift, r + 1 - shift)
        if general:
            white_fraction = _edges_profile(edges, shift, pitch_px, duty, jitter, edge_sigma_px)
        else:
            cum = _square_wave_integral(edges - shift + 1000.0 * pitch_px, pitch_px, duty)
            white_fraction = np.diff(cum)
        profile = dark + (bright - dark) * white_fraction
        if illumination is not None or frame_gain is not None:
            profile = profile * light * gains[i]
        frames[i, :, rod_cols[0] : rod_cols[1]] = profile[:, None]
    if noise_sigma > 0:
        if rng is None:
            raise ValueError("`rng` is required when noise_sigma > 0")
        frames = frames + rng.normal(0.0, noise_sigma, frames.shape)
    if np.issubdtype(np.dtype(dtype), np.integer):
        info = np.iinfo(dtype)
        frames = np.clip(np.rint(frames), info.min, info.max)
    return frames.astype(dtype)
