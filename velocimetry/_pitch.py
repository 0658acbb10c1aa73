"""The stripe pitch (spatial period) in px, estimated to a small fraction of a ppm."""

from __future__ import annotations

import functools

import numpy as np
from scipy import optimize

from ._checks import check_frames, check_roi
from ._errors import NoStripes
from ._profiles import column_profiles, find_rod

_MAX_PROFILES = 64


def _as_profiles(profile_or_frames, roi) -> np.ndarray:
    data = np.asarray(profile_or_frames)
    if data.dtype.kind not in "uif":
        raise TypeError(
            f"`profile_or_frames` must be an integer or float array, got dtype {data.dtype}"
        )
    if data.ndim == 3:
        frames = check_frames(data, min_frames=1)
        picks = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), _MAX_PROFILES)).round().astype(int))
        frames = frames[picks]
        roi = find_rod(frames) if roi is None else check_roi(roi, frames.shape[1:])
        return column_profiles(frames, roi)
    if data.ndim == 1:
        data = data[None]
    if data.ndim != 2:
        raise ValueError(
            "`profile_or_frames` must be a (rows,) profile, (n, rows) profiles or (n, rows, cols) frames, "
            f"got shape {data.shape}"
        )
    if not np.isfinite(data).all():
        raise ValueError("`profile_or_frames` must be finite")
    if data.shape[1] < 16:
        raise ValueError(f"`profile_or_frames` needs at least 16 samples along the rod, got {data.shape[1]}")
    return data.astype(float)


def _detrended(profiles: np.ndarray, max_px: float, *, projector=False) -> np.ndarray:
    """Remove the slow illumination trend (a low-order polynomial along the rod).

    ``projector``: the least-squares trend from a cached projector of the basis (equal to
    ``lstsq``'s to rounding, without its SVD per call).
    """
    length = profiles.shape[1]
    degree = int(np.clip(length / (2.0 * max_px), 1, 6))
    if projector:
        basis, pinv = _trend_basis(length, degree)
        coef = pinv @ profiles.T
    else:
        basis = np.polynomial.legendre.legvander(np.linspace(-1, 1, length), degree)
        coef, *_ = np.linalg.lstsq(basis, profiles.T, rcond=None)
    trend = (basis @ coef).T
    if (trend > 0).all():
        return profiles / trend - 1.0
    return profiles - trend


@functools.lru_cache(maxsize=8)
def _trend_basis(length: int, degree: int):
    basis = np.polynomial.legendre.legvander(np.linspace(-1, 1, length), degree)
    return basis, np.linalg.pinv(basis)


def stripe_power(profiles: np.ndarray, freq: float, window: np.ndarray, x: np.ndarray) -> float:
    """Summed |windowed DFT|^2 of the profiles at ``freq`` cycles/px."""
    theta = 2.0 * np.pi * freq * x
    parts = profiles @ np.stack([window * np.cos(theta), window * np.sin(theta)], axis=1)  # real: no complex copy
    return float(np.sum(parts**2))


def stripe_pitch_px(profile_or_frames, *, roi=None, min_px: float = 2.5, max_px: float | None = None) -> float:
    """Estimate the stripe pitch (spatial period along the rod) in px.

    The peak of the summed, Hann-windowed, zero-padded periodogram of the
    detrended profiles, refined by maximising
    ``sum_i |sum_x w(x) P_i(x) exp(-2 pi i x / p)|^2`` over ``p``.

    Parameters
    ----------
    profile_or_frames : (rows,), (n, rows) or (n, rows, cols) array_like
        One column-averaged profile, several, or frames (then the rod is found
        with :func:`find_rod` unless ``roi`` is given; up to 64 frames are used).
    roi : tuple of int, optional
        Region for frames, as in :func:`track`.
    min_px, max_px : float, px
        Search range; ``max_px`` defaults to a quarter of the profile length.

    Returns
    -------
    pitch_px : float, px

    Raises
    ------
    NoStripes
        If no periodic component stands out.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(512)
    >>> profile = 100 + 50 * np.cos(2 * np.pi * x / 8.37)
    >>> round(stripe_pitch_px(profile), 6)
    8.37
    """
    profiles = _as_profiles(profile_or_frames, roi)
    length = profiles.shape[1]
    if max_px is None:
        max_px = length / 4.0
    if not 2.0 <= min_px < max_px:
        raise ValueError(f"need 2 <= `min_px` < `max_px`, got {min_px} and {max_px}")
    flat = _detrended(profiles, max_px)
    flat = flat - flat.mean(axis=1, keepdims=True)
    x = np.arange(length) - (length - 1) / 2.0
    window = np.hanning(length)
    pad = 8 * int(2 ** np.ceil(np.log2(length)))
    power = (np.abs(np.fft.rfft(flat * window, n=pad, axis=1)) ** 2).sum(axis=0)
    freqs = np.fft.rfftfreq(pad)
    band = (freqs >= 1.0 / max_px) & (freqs <= 1.0 / min_px)
    if not band.any() or not power[band].max() > 0:
        raise NoStripes("`profile_or_frames` show no periodic stripe pattern")
    in_band = np.flatnonzero(band)
    k = int(in_band[np.argmax(power[band])])
    outside = np.median(power[band])
    if power[k] < 10.0 * outside:
        raise NoStripes(
            "`profile_or_frames` show no clear stripe period (periodogram peak "
            f"{power[k] / max(outside, 1e-300):.1f}x the median)"
        )
    step = freqs[1] - freqs[0]
    result = optimize.minimize_scalar(
        lambda f: -stripe_power(flat, f, window, x),
        bounds=(freqs[k] - 1.5 * step, freqs[k] + 1.5 * step),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return float(1.0 / result.x)


def refine_pitch_px(profiles: np.ndarray, pitch_px: float, *, max_px: float | None = None) -> float:
    """The pitch (px) of ``profiles`` near a known ``pitch_px``: :func:`stripe_pitch_px`'s
    maximisation of the summed fundamental power, bracketed around ``pitch_px`` (within the
    1.5 bins of the 8x zero-padded periodogram that bracket its peak there), without the
    periodogram itself (most of its cost). ``profiles`` (n, rows), as checked by it.
    """
    profiles = np.asarray(profiles, dtype=float)
    length = profiles.shape[1]
    if max_px is None:
        max_px = length / 4.0
    flat = _detrended(profiles, max_px, projector=True)
    flat = flat - flat.mean(axis=1, keepdims=True)
    x = np.arange(length) - (length - 1) / 2.0
    window = np.hanning(length)
    step = 1.0 / (8 * int(2 ** np.ceil(np.log2(length))))
    centre = 1.0 / pitch_px
    result = optimize.minimize_scalar(
        lambda f: -stripe_power(flat, f, window, x),
        bounds=(centre - 1.5 * step, centre + 1.5 * step),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return float(1.0 / result.x)
