"""The phase estimator: the fundamental's phase (one DFT bin), errors from the track.

Each profile's Hann-windowed fundamental gives its shift modulo the pitch
(:mod:`._phase`); the pitch is refined from the two half-windows' phase
offset. For a near-integer pitch the fundamental is peak-locked by aliased
harmonics and its bias versus sub-pixel phase is removed with a fitted
square-wave template. The white noise comes from the track's third
differences (floored by a small template fit's residual error on a few
frames, which also gives the contrast for the SNR).
"""

from __future__ import annotations

import numpy as np

from . import _phase
from ._estimate import Estimate, evenly
from ._estimate_template import fit_square, fit_templates


def residual_noise_px(shift_px: np.ndarray) -> float:
    """Robust white-noise level of a smooth track from its third differences."""
    if shift_px.size < 8:
        return float("nan")
    d3 = np.diff(shift_px, 3)
    return float(1.4826 * np.median(np.abs(d3 - np.median(d3))) / np.sqrt(20.0))


def estimate_phase(profiles, index, shift, weights, pitch, harmonics, square, settings, *,
                   data, amplitude, reference_amp) -> Estimate:
    """Shifts of the frames ``index`` from the first pass's phases (refined pitch, debiased)."""
    length = profiles.shape[1]
    shift = shift.copy()
    if settings["refine_pitch"]:
        stretch = _phase.pitch_correction(data[index], pitch)
        pitch *= 1.0 + stretch
        shift[index] *= 1.0 + stretch
    sub = evenly(index, settings["template_frames"])
    if square:
        quick = dict(settings, gn_steps=1, template_frames=8, square_maxiter=30)
        refined, template = fit_square(profiles, sub, shift, weights, pitch, quick)
        shift[index] = _phase.debias(shift[index], template, length)
    else:
        quick = dict(settings, passes=2, gn_steps=2)
        refined, template = fit_templates(profiles, sub, shift.copy(), weights, pitch, harmonics, quick)
    sigma = residual_noise_px(shift[index])
    systematic = float(np.median(refined.shift_err_px))
    sigma = systematic if not np.isfinite(sigma) else max(sigma, systematic)
    err = sigma * reference_amp / amplitude[index]
    level = profiles[sub].mean(axis=1)
    contrast_sub = np.abs(refined.gain[:, 0]) * template.peak_to_peak() * level
    contrast = np.full(index.size, float(np.median(contrast_sub)))
    noise = np.full(index.size, float(np.median(refined.noise * level)))
    return Estimate(shift[index], err, contrast, noise, float(pitch), float("nan"), "phase",
                    np.searchsorted(index, sub))
