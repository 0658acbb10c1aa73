"""Frames to per-frame pattern shifts (px) with errors, validity and quality."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import _phase, _rodmap, _square, _template
from ._errors import NoStripes
from ._pitch import stripe_pitch_px
from ._profiles import column_profiles, find_rod, flatten

_SNR_DEFINITION = "peak-to-peak stripe contrast / per-pixel noise sigma (single frame, before column averaging)"


@dataclass(frozen=True)
class Measurement:
    """Shifts toward larger rows relative to the first valid frame."""

    shift_px: np.ndarray  # NaN where invalid
    shift_err_px: np.ndarray  # independent per-frame 1-sigma (NaN where invalid)
    valid: np.ndarray
    pitch_px: float
    roi: tuple[int, int, int, int]
    harmonics: int
    reference_index: int
    quality: dict = field(default_factory=dict)


def _evenly(index: np.ndarray, count: int) -> np.ndarray:
    if index.size <= count:
        return index
    return index[np.unique(np.linspace(0, index.size - 1, count).round().astype(int))]


def _pixel_noise(frames, roi, picks) -> float:
    """Per-pixel noise sigma from differences of neighbouring rod columns.

    Stripes run across the rod, so neighbouring columns see the same profile
    up to a gain and offset (uneven light); what the profile does not
    explain in their difference is pixel noise (times sqrt 2). Print
    irregularities, common to all columns, do not count as noise.
    """
    r0, r1, c0, c1 = roi
    if c1 - c0 < 2:
        return float("nan")
    block = frames[picks, r0:r1, c0:c1].astype(float)
    profile = block.mean(axis=2)
    diff = np.diff(block, axis=2)  # (m, rows, ncols-1)
    p = profile - profile.mean(axis=1, keepdims=True)
    d = diff - diff.mean(axis=1, keepdims=True)
    slope = np.einsum("mr,mrc->mc", p, d) / np.maximum(np.einsum("mr,mr->m", p, p)[:, None], 1e-300)
    resid = d - slope[:, None, :] * p[:, :, None]
    dof = max(resid.shape[1] - 2, 1)
    return float(np.sqrt(np.sum(resid**2) / (resid.shape[0] * resid.shape[2] * dof) / 2.0))


def _residual_noise_px(shift_px: np.ndarray, t_s: np.ndarray) -> float:
    """Robust white-noise level of a smooth track from its third differences."""
    if shift_px.size < 8:
        return float("nan")
    # divided third differences rescaled to unit spacing (exact for uniform t)
    d3 = np.diff(shift_px, 3)
    return float(1.4826 * np.median(np.abs(d3 - np.median(d3))) / np.sqrt(20.0))


def resolvable_harmonics(length: int, pitch_px: float) -> int:
    """Harmonics a single profile's sampling of the period pins down.

    With a (near) integer pitch the rows sample only a few phases of the
    period, and a template with more harmonics could absorb any
    one-pixel-periodic warp of the positions (peak locking); the template is
    then kept below the sampling's phase resolution.
    """
    phases = np.sort(np.mod(np.arange(length), pitch_px) / pitch_px)
    gap = max(float(np.max(np.diff(phases))), 1.0 - phases[-1] + phases[0])
    return max(1, int(np.ceil(0.5 / gap)) - 1)


def _spikes(shift_px, t_s, err_px, threshold, floor_px) -> np.ndarray:
    """Isolated spikes: a sample far from the line through its neighbours."""
    n = shift_px.size
    flag = np.zeros(n, dtype=bool)
    if n < 3:
        return flag
    t0, t1, t2 = t_s[:-2], t_s[1:-1], t_s[2:]
    frac = (t1 - t0) / (t2 - t0)
    interp = shift_px[:-2] + frac * (shift_px[2:] - shift_px[:-2])
    sigma = np.sqrt(err_px[1:-1] ** 2 + ((1 - frac) * err_px[:-2]) ** 2 + (frac * err_px[2:]) ** 2)
    sigma = np.maximum(sigma, floor_px)
    with np.errstate(invalid="ignore", divide="ignore"):
        score = np.abs(shift_px[1:-1] - interp) / sigma
    score = np.nan_to_num(score, nan=0.0)
    full = np.concatenate([[0.0], score, [0.0]])
    peak = (full >= np.roll(full, 1)) & (full >= np.roll(full, -1))
    flag = peak & (full > threshold)
    return flag


_ALIAS_RISK_PITCH = 0.3  # "any": initial shift per frame (pitch) that warns of aliasing


def _motion_checks(shift_px, err_px, t_s, valid, pitch, settings) -> dict:
    """Per-frame speed in pitches and the steps against the declared direction.

    Returns JSON-safe quality entries: initial_step_pitch (mean shift per
    frame interval over the first ``predictor_lag`` steps), max_step_pitch,
    aliasing_risk ("any" only: the initial shift exceeds _ALIAS_RISK_PITCH,
    so the same frames fit a motion of shift - pitch per frame as well) and
    direction_violations (+ indices: the later frame of each step that goes
    against "down"/"up" by more than outlier_sigma x its error, at least
    outlier_floor_px).
    """
    index = np.flatnonzero(valid)
    out = {"initial_step_pitch": 0.0, "max_step_pitch": 0.0, "aliasing_risk": False,
           "direction_violations": 0, "direction_violation_indices": []}
    if index.size < 2:
        return out
    step = np.diff(shift_px[index])
    dt = np.diff(t_s[index])
    per_frame = step * (np.median(dt) / dt) / pitch
    lag = settings["predictor_lag"]
    out["initial_step_pitch"] = float(np.mean(per_frame[:lag]))
    out["max_step_pitch"] = float(np.max(np.abs(per_frame)))
    direction = settings["direction"]
    if direction == "any":
        out["aliasing_risk"] = bool(abs(out["initial_step_pitch"]) > _ALIAS_RISK_PITCH)
        return out
    sign = 1.0 if direction == "down" else -1.0
    limit = np.maximum(settings["outlier_sigma"] * np.hypot(err_px[index][1:], err_px[index][:-1]),
                       settings["outlier_floor_px"])
    against = index[1:][sign * step < -limit]
    out["direction_violations"] = int(against.size)
    out["direction_violation_indices"] = [int(i) for i in against[:100]]
    return out


def _fit_templates(profiles, index, shift, weights, pitch, harmonics, settings):
    """Template passes, coarse to fine, on the frames ``index``."""
    order = settings["illumination_order"]
    level = profiles[index].mean(axis=1, keepdims=True)
    data = profiles[index] / np.where(level != 0, level, 1.0)
    d = shift[index].copy()
    passes = settings["passes"]
    schedule = [min(harmonics, 3)] + [harmonics] * (passes - 1) if passes > 1 else [harmonics]
    refined = None
    for h_pass in schedule:
        sub = _evenly(np.arange(index.size), settings["template_frames"])
        if refined is None:
            y, w = flatten(profiles[index[sub]], pitch)[0], weights
        else:
            y, g2 = _template.unlit(data[sub], refined.offset[sub], refined.gain[sub])
            w = weights[None, :] * g2
        template = _template.fit_template(y, d[sub], w, pitch, h_pass)
        refined = _template.refine(
            data, d, weights, template, steps=settings["gn_steps"], illumination_order=order, start=refined
        )
        d = refined.shift_px
    return refined, template


def _fit_square(profiles, index, shift, weights, pitch, settings):
    """Parametric square-wave template fitted on a subset, then every frame refined."""
    order = settings["illumination_order"]
    level = profiles[index].mean(axis=1, keepdims=True)
    data = profiles[index] / np.where(level != 0, level, 1.0)
    sub = _evenly(np.arange(index.size), min(settings["template_frames"], 32))
    template, _, _ = _square.fit_square_template(
        data[sub], shift[index][sub], weights, pitch, illumination_order=order,
        maxiter=settings.get("square_maxiter", 80),
    )
    # the phase estimate refers to the fundamental; the template is centred on it
    refined = _template.refine(
        data, shift[index], weights, template, steps=settings["gn_steps"] + 1, illumination_order=order
    )
    return refined, template


def measure(frames: np.ndarray, t_s: np.ndarray, roi, settings: dict) -> Measurement:
    """Run the displacement pipeline with resolved ``settings`` (see PRESETS)."""
    n = frames.shape[0]
    notes: list[str] = []
    if roi is None:
        roi = find_rod(frames, threshold=settings["rod_threshold"])
    ncols = roi[3] - roi[2]
    profiles = column_profiles(frames, roi)
    length = profiles.shape[1]
    if settings["pitch_px"] is not None:
        pitch = float(settings["pitch_px"])
    else:
        picks = _evenly(np.arange(n), settings["pitch_frames"])
        pitch = stripe_pitch_px(profiles[picks])

    saturated = np.zeros(n, dtype=bool)
    if frames.dtype.kind in "ui":
        top = np.iinfo(frames.dtype).max
        saturated = (profiles >= top).mean(axis=1) > 0.5
    if settings["flatten"]:
        data, ok = flatten(profiles, pitch)
    else:
        data = profiles - profiles.mean(axis=1, keepdims=True)
        ok = np.ones(n, dtype=bool)
    phasors = _phase.fundamental(data, pitch, np.hanning(length))
    amplitude = np.abs(phasors)
    reference_amp = np.median(amplitude[ok]) if ok.any() else 0.0
    blank = ~ok | (amplitude < settings["blank_fraction"] * reference_amp) | saturated
    valid = ~blank
    if valid.sum() < 2:
        raise NoStripes(f"`frames`: only {int(valid.sum())} frame(s) show the stripes; need 2")
    if blank.any():
        notes.append(f"{int(blank.sum())} blank, saturated or stripe-less frame(s) marked invalid")

    wrapped = _phase.wrapped_shift_px(phasors, pitch)
    shift = _phase.unwrap_by_prediction(
        wrapped, t_s, valid, pitch, lag=settings["predictor_lag"],
        direction=settings["direction"], margin=settings["direction_margin"],
    )

    harmonics = min(int(np.floor(settings["harmonic_cutoff"] * pitch)), resolvable_harmonics(length, pitch))
    harmonics = max(1, harmonics)
    weights = _template.tukey(length, 0.0 if settings["taper_px"] is None else settings["taper_px"])
    index = np.flatnonzero(valid)
    estimator = settings["estimator"]
    wanted = max(1, int(np.floor(settings["harmonic_cutoff"] * pitch)))
    if estimator == "template" and harmonics < wanted:
        estimator = "square-template"
        notes.append(
            f"pitch {pitch:.4f} px samples few phases of the period (near-integer or simple-fraction "
            "pitch): a learned template would be degenerate (peak locking), so a printed-square-wave "
            "template (duty, soft edges) was fitted"
        )
    if estimator == "square-template":
        refined, template = _fit_square(profiles, index, shift, weights, pitch, settings)
        shift[index] = refined.shift_px
        err = np.full(n, np.nan)
        err[index] = refined.shift_err_px
    elif estimator == "template":
        refined, template = _fit_templates(profiles, index, shift, weights, pitch, harmonics, settings)
        shift[index] = refined.shift_px
        err = np.full(n, np.nan)
        err[index] = refined.shift_err_px
    if estimator != "phase" and settings["rod_map_passes"]:
        level = profiles[index].mean(axis=1, keepdims=True)
        data_n = profiles[index] / np.where(level != 0, level, 1.0)
        for _ in range(settings["rod_map_passes"]):
            template = _rodmap.rod_map(data_n, refined, template)
            refined = _template.refine(
                data_n, refined.shift_px, weights, template, steps=settings["gn_steps"],
                illumination_order=settings["illumination_order"], start=refined,
            )
        shift[index] = refined.shift_px
        err[index] = refined.shift_err_px
    if estimator != "phase" and settings["refine_pitch"] and refined.stretch[1] > 0:
        # the frames' common stretch against the template = the pitch error
        stretch = refined.stretch[0] / refined.stretch[1]
        pitch *= 1.0 + stretch
        shift[index] = refined.shift_px * (1.0 + stretch)
        refined = dataclasses.replace(refined, shift_px=shift[index])
    if estimator == "phase" and settings["refine_pitch"]:
        stretch = _phase.pitch_correction(data[index], pitch)
        pitch *= 1.0 + stretch
        shift[index] *= 1.0 + stretch
    if estimator == "phase":
        # SNR from a small template fit on a few frames (same definition)
        sub = _evenly(index, settings["template_frames"])
        if harmonics < wanted:
            # near-integer pitch: the fundamental's phase is peak-locked by
            # aliased harmonics; its bias versus sub-pixel phase is computed
            # from a fitted square-wave template and removed
            quick = dict(settings, gn_steps=1, template_frames=8, square_maxiter=30)
            refined, template = _fit_square(profiles, sub, shift, weights, pitch, quick)
            shift[index] = _phase.debias(shift[index], template, length)
        else:
            quick = dict(settings, passes=2, gn_steps=2)
            refined, template = _fit_templates(profiles, sub, shift.copy(), weights, pitch, harmonics, quick)
        # white noise from the track's third differences; the template
        # residual also sees the print's irregularities (slow, systematic)
        sigma = _residual_noise_px(shift[index], t_s[index])
        systematic = float(np.median(refined.shift_err_px))
        sigma = systematic if not np.isfinite(sigma) else max(sigma, systematic)
        err = np.full(n, np.nan)
        err[index] = sigma * reference_amp / amplitude[index]
    frames_used = index if estimator != "phase" else sub
    level = float(np.median(profiles[frames_used].mean(axis=1)))
    contrast = np.abs(refined.gain[:, 0]) * template.peak_to_peak() * level  # grey levels
    sigma_pixel = _pixel_noise(frames, roi, _evenly(frames_used, 16))
    if not np.isfinite(sigma_pixel) or sigma_pixel <= 0:
        sigma_pixel = float(np.median(refined.noise)) * level * np.sqrt(ncols)
    snr_frames = contrast / sigma_pixel

    # isolated spikes (glitches, gross errors) become invalid
    index = np.flatnonzero(valid)
    spikes = _spikes(shift[index], t_s[index], err[index], settings["outlier_sigma"], settings["outlier_floor_px"])
    outliers = index[spikes]
    if outliers.size:
        valid[outliers] = False
        notes.append(f"{outliers.size} outlier frame(s) marked invalid")
    shift[~valid] = np.nan
    err[~valid] = np.nan
    reference = int(np.flatnonzero(valid)[0])
    shift = shift - shift[reference]

    motion = _motion_checks(shift, err, t_s, valid, pitch, settings)
    if motion["aliasing_risk"]:
        notes.append(
            f"aliasing risk: the rod starts at {motion['initial_step_pitch']:+.2f} pitch per frame with "
            "direction='any'; a motion one pitch per frame faster in the other direction fits the "
            "frames equally well; declare direction='down' or 'up'"
        )
    if motion["direction_violations"]:
        notes.append(
            f"{motion['direction_violations']} step(s) against direction={settings['direction']!r} "
            f"beyond the noise (frames {motion['direction_violation_indices'][:10]})"
        )
    snr = float(np.median(snr_frames)) if np.size(snr_frames) else float("nan")
    low_snr = not snr >= settings["low_snr"]
    if low_snr:
        notes.append(f"very low SNR: estimated {snr:.2f} (< {settings['low_snr']})")
    for note in notes:
        warnings.warn(note, RuntimeWarning, stacklevel=3)
    quality = {
        "snr": snr,
        "snr_definition": _SNR_DEFINITION,
        "low_snr": bool(low_snr),
        "position_noise_px": float(np.nanmedian(err)),
        "pixel_noise": float(sigma_pixel),
        "pitch_px": pitch,
        "n_frames": int(n),
        "n_valid": int(valid.sum()),
        "blank_frames": int(blank.sum()),
        "saturated_frames": int(saturated.sum()),
        "outliers": int(outliers.size),
        "outlier_indices": [int(i) for i in outliers[:100]],
        "invalid_indices": [int(i) for i in np.flatnonzero(~valid)[:100]],
        "reference_index": reference,
        "estimator": estimator,
        "direction": settings["direction"],
        **motion,
        "warnings": notes,
    }
    return Measurement(shift, err, valid, pitch, tuple(int(v) for v in roi), harmonics, reference, quality)
