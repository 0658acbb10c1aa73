"""Verdicts on tracks and fits: ``ok``, ``warning`` or ``failed``, with the reasons.

A number is not a result until something has checked that it can be one.
:func:`track_verdict` judges a velocimetry track against its recording (the
shift per frame against the stripe pitch, the measured speed against the
free fall the metadata promise, the number of samples, the source);
:func:`fit_verdict` judges a force-law fit (convergence, identifiability,
the number of samples, the pre-contact acceleration against -g, the source).

Each reason is ``{"code", "severity", "message"}``; the status is the worst
severity (``failed`` > ``warning``; ``info`` reasons leave the status
``ok``). Codes:

    not_converged            the fit's optimiser did not converge (failed)
    poor_fit                 reduced chi-square far above 1 (warning)
    unidentifiable           k, d1 not separately determined (warning)
    too_few_samples          too few valid samples (warning; failed below 5)
    aliasing_risk            shift per frame close to or above the stripe pitch
    frame_rate_implausible   the measured speed disagrees with the free fall
    free_fall_not_g          pre-contact acceleration far from -g within its error
    synthetic_source         the recording comes from the synthetic camera (warning)
    timestamps_not_increasing  repeated or backward timestamps (failed)

Thresholds are module constants, stated with their reason.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

import fitting

STATUSES = ("ok", "warning", "failed")
"""The statuses, from best to worst."""

ALIAS_FAIL_PITCH = 1.0
"""Shift per frame [pitches] at and above which the one-pitch ambiguity cannot be
resolved even with the declared one-way direction (velocimetry's ``direction``)."""
ALIAS_WARN_PITCH = 0.5
"""Shift per frame [pitches] above which only the declared direction resolves it."""
SPEED_RATIO_LIMITS = (0.5, 2.0)
"""Measured peak speed over the free-fall speed sqrt(2 g H) outside which the
frame rate (or the scale) is implausible for the motion."""
FREE_FALL_SIGMA = 5.0
"""Pre-contact acceleration farther than this many standard errors from -g ..."""
FREE_FALL_REL = 0.05
"""... and farther than this fraction of g is flagged (warning) ..."""
FREE_FALL_FAIL_REL = 0.25
"""... and failed beyond this fraction of g, unless the force law fits poorly (``poor_fit``):
then the contact itself may be mislocated (a gradual shallow-penetration onset has no
acceleration jump to find; measured on the demo's light 50 cm drops: located late, the
pre-contact fit then holds early penetration, -233 +/- 94 cm/s^2), and it is a warning."""
MIN_FREE_FALL_SAMPLES = 8
"""Fewest pre-contact samples for the acceleration check."""
MIN_SAMPLES_WARN = 20
"""Fewer valid track samples (or fitted points) than this is a warning."""
MIN_SAMPLES_FAIL = 5
"""Fewer than this is a failure."""
POOR_FIT_REDCHI = 100.0
"""Reduced chi-square above which a converged fit is still a poor description."""


@dataclass(frozen=True)
class Verdict:
    """A status (``ok``, ``warning``, ``failed``) and the reasons for it."""

    reasons: tuple = field(default_factory=tuple)

    @property
    def status(self) -> str:
        """The worst severity among the reasons (``info`` counts as ``ok``)."""
        worst = 0
        for reason in self.reasons:
            if reason["severity"] in STATUSES:
                worst = max(worst, STATUSES.index(reason["severity"]))
        return STATUSES[worst]

    def to_dict(self) -> dict:
        """``{"status": ..., "reasons": [{"code", "severity", "message"}, ...]}``."""
        return {"status": self.status, "reasons": [dict(reason) for reason in self.reasons]}

    def __add__(self, other: Verdict) -> Verdict:
        seen, merged = set(), []
        for reason in (*self.reasons, *other.reasons):
            key = (reason["code"], reason["message"])
            if key not in seen:
                seen.add(key)
                merged.append(reason)
        return Verdict(tuple(merged))


def _reason(code: str, severity: str, message: str) -> dict:
    return {"code": code, "severity": severity, "message": message}


def worst_status(statuses) -> str:
    """The worst of several statuses (``ok`` for none; unknown ones are ignored)."""
    ranks = [STATUSES.index(s) for s in statuses if s in STATUSES]
    return STATUSES[max(ranks)] if ranks else "ok"


def _finite(value) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def free_fall_speed_cm_s(free_fall_cm, g: float = fitting.G_CM_S2) -> float | None:
    """The impact speed sqrt(2 g H) [cm/s] of a drop from ``free_fall_cm``, if known."""
    height = _finite(free_fall_cm)
    return None if height is None or height <= 0 else math.sqrt(2.0 * float(g) * height)


def is_synthetic(recording_meta: Mapping | None) -> bool:
    """Whether a recording's metadata say it came from the synthetic camera."""
    source = str((recording_meta or {}).get("source") or "")
    return source == "synthetic" or source.startswith("synthetic")


def _source_reasons(recording_meta: Mapping | None) -> list[dict]:
    if not is_synthetic(recording_meta):
        return []
    return [_reason("synthetic_source", "warning",
                    "the recording comes from the synthetic camera, not a measurement")]


def _frame_interval_s(t_s: np.ndarray) -> float | None:
    steps = np.diff(t_s[np.isfinite(t_s)])
    steps = steps[steps > 0]
    return float(np.median(steps)) if steps.size else None


def track_verdict(track: Mapping, *, recording_meta: Mapping | None = None,
                  free_fall_cm: float | None = None, g: float = fitting.G_CM_S2) -> Verdict:
    """Judge a velocimetry track (the store's ``read_track`` layout or a Track's dict).

    Parameters
    ----------
    track : mapping
        ``t_s`` [s], ``v_cm_s`` [cm/s], ``valid`` and optionally ``quality``
        (velocimetry's: ``max_step_pitch``, ``pitch_px``, ``warnings``) and
        ``cm_per_px``.
    recording_meta : mapping, optional
        The recording's metadata (``source``, ``frame_rate_hz``,
        ``stripe_pitch_cm``, ``cm_per_px``).
    free_fall_cm : float, optional
        The drop height above the surface [cm]: the speed the rod must reach,
        sqrt(2 g H), checks the frame rate and the aliasing that the measured
        shifts cannot reveal once they wrap.
    g : float
        Gravity [cm/s^2].
    """
    meta = dict(recording_meta or {})
    quality = dict(track.get("quality") or {})
    reasons = _source_reasons(meta)
    valid = np.asarray(track["valid"], dtype=bool)
    t_s = np.asarray(track["t_s"], dtype=float)
    n_valid = int(valid.sum())
    if n_valid < MIN_SAMPLES_FAIL:
        reasons.append(_reason("too_few_samples", "failed",
                               f"{n_valid} valid samples of {valid.size}; at least "
                               f"{MIN_SAMPLES_FAIL} are needed"))
    elif n_valid < MIN_SAMPLES_WARN:
        reasons.append(_reason("too_few_samples", "warning",
                               f"only {n_valid} valid samples of {valid.size}"))
    finite_t = t_s[np.isfinite(t_s)]
    backward = int(np.sum(np.diff(finite_t) <= 0))
    if backward:
        reasons.append(_reason("timestamps_not_increasing", "failed",
                               f"{backward} timestamp step(s) are zero or backward: the frame "
                               "times are wrong (a container's rounding, or merged files)"))
    dt = _frame_interval_s(t_s)
    rate = _finite(meta.get("frame_rate_hz")) or (1.0 / dt if dt else None)
    pitch_cm = _finite(meta.get("stripe_pitch_cm"))
    cm_per_px = _finite(track.get("cm_per_px")) or _finite(meta.get("cm_per_px"))
    if pitch_cm is None and _finite(quality.get("pitch_px")) and cm_per_px:
        pitch_cm = float(quality["pitch_px"]) * cm_per_px
    expected = free_fall_speed_cm_s(free_fall_cm, g)
    measured_step = _finite(quality.get("max_step_pitch"))
    expected_step = (expected * dt / pitch_cm) if (expected and dt and pitch_cm) else None
    step = max(s for s in (measured_step, expected_step, 0.0) if s is not None)
    rate_text = f"{rate:g} Hz" if rate else "the recorded rate"
    if step >= ALIAS_FAIL_PITCH:
        which = ("the free fall from the drop height" if expected_step == step
                 else "the measured shifts")
        needed = (rate * step / ALIAS_WARN_PITCH) if rate else None
        reasons.append(_reason(
            "aliasing_risk", "failed",
            f"the rod moves {step:.3g} stripe pitches per frame at {rate_text} (from {which}); "
            f"above {ALIAS_FAIL_PITCH:g} pitch per frame the stripes alias and the speed is "
            "wrong" + (f"; record at >= {needed:.3g} Hz" if needed else "")))
    elif step > ALIAS_WARN_PITCH:
        reasons.append(_reason(
            "aliasing_risk", "warning",
            f"the rod moves {step:.3g} stripe pitches per frame at {rate_text}: only the "
            "declared direction of motion resolves the one-pitch ambiguity"))
    v = np.asarray(track.get("v_cm_s", np.full(valid.shape, np.nan)), dtype=float)
    speeds = np.abs(v[valid & np.isfinite(v)])
    if expected and speeds.size and step < ALIAS_FAIL_PITCH:
        peak = float(np.max(speeds))
        ratio = peak / expected
        low, high = SPEED_RATIO_LIMITS
        if not low <= ratio <= high:
            implied = (f"; if the scale is right, the capture rate was ~{rate / ratio:.3g} Hz"
                       if rate else "")
            reasons.append(_reason(
                "frame_rate_implausible", "failed",
                f"peak speed {peak:.3g} cm/s against {expected:.3g} cm/s of a free fall from "
                f"{float(free_fall_cm):g} cm: the frame rate {rate_text} (or the scale) is "
                f"implausible for the motion{implied} (a video's playback rate is not the "
                "capture rate)"))
    for text in quality.get("warnings") or []:
        if "aliasing" in str(text):
            reasons.append(_reason("aliasing_risk", "warning", str(text)))
    return Verdict(tuple(reasons))


@dataclass(frozen=True)
class FreeFallCheck:
    """The pre-contact acceleration [cm/s^2] from a quadratic fit of z(t)."""

    a_cm_s2: float
    a_err_cm_s2: float
    n_samples: int


def free_fall_acceleration(track: Mapping, impact: Mapping) -> FreeFallCheck | None:
    """Fit z = z0 + v t + a t^2 / 2 to the valid samples between release and contact.

    ``impact`` is ``locate_impact``'s JSON (``contact_index`` counts valid
    samples, ``t_release_s`` the end of any rest). The error is the
    weighted least-squares one, scaled up by sqrt(redchi) when the scatter
    exceeds the stated errors. None with fewer than MIN_FREE_FALL_SAMPLES.
    """
    valid = np.asarray(track["valid"], dtype=bool) & np.isfinite(np.asarray(track["z_cm"], float))
    t_s = np.asarray(track["t_s"], dtype=float)[valid]
    z_cm = np.asarray(track["z_cm"], dtype=float)[valid]
    z_err = np.asarray(track.get("z_err_cm", np.full(valid.shape, np.nan)), dtype=float)[valid]
    contact = impact.get("contact_index")
    if contact is None:
        return None
    keep = np.arange(t_s.size) < max(int(contact) - 2, 0)
    release = _finite(impact.get("t_release_s"))
    if release is not None:
        keep &= t_s > release
    if keep.sum() < MIN_FREE_FALL_SAMPLES:
        return None
    t, z = t_s[keep], z_cm[keep]
    err = z_err[keep]
    good = np.isfinite(err) & (err > 0)
    err = np.where(good, err, np.median(err[good]) if good.any() else 1.0)
    t0 = t.mean()
    design = np.column_stack([np.ones_like(t), t - t0, 0.5 * (t - t0) ** 2])
    weights = 1.0 / err
    coef, *_ = np.linalg.lstsq(design * weights[:, None], z * weights, rcond=None)
    residual = (z - design @ coef) / err
    dof = max(t.size - 3, 1)
    redchi = float(residual @ residual) / dof
    covar = np.linalg.pinv((design * weights[:, None]).T @ (design * weights[:, None]))
    a_err = math.sqrt(max(covar[2, 2], 0.0) * max(redchi, 1.0))
    return FreeFallCheck(float(coef[2]), a_err, int(t.size))


def _free_fall_reasons(check: FreeFallCheck | None, *, g: float, impact: Mapping,
                       free_fall_cm, frame_rate_hz, cm_per_px, poor_fit: bool = False) -> list[dict]:
    if check is None:
        return [_reason("free_fall_unchecked", "info",
                        "too few samples before contact to check the free fall against -g")]
    a, err = check.a_cm_s2, check.a_err_cm_s2
    off = abs(a + g)
    if off <= FREE_FALL_SIGMA * err or off <= FREE_FALL_REL * g:
        return []
    severity = "failed" if off > FREE_FALL_FAIL_REL * g and not poor_fit else "warning"
    text = (f"the pre-contact acceleration is {a:.4g} +/- {err:.2g} cm/s^2, not -g = {-g:g}: "
            + ("the force law fits poorly, so the contact may be mislocated (a drag that grows "
               "gradually, as while a light projectile is not yet immersed, has no jump to find), "
               "or a wrong frame rate or calibration" if poor_fit else
               "wrong frame rate or calibration"))
    ratio_a = -a / g  # = c r^2 (scale factor c, claimed/true frame-rate ratio r)
    expected = free_fall_speed_cm_s(free_fall_cm, g)
    v0 = _finite(impact.get("v0_cm_s"))
    rate = _finite(frame_rate_hz)
    scale = _finite(cm_per_px)
    if ratio_a > 0 and expected and v0 and v0 > 0:
        ratio_v = v0 / expected  # = c r
        r, c = ratio_a / ratio_v, ratio_v ** 2 / ratio_a
        if abs(math.log(r)) >= abs(math.log(c)):
            text += ("; the impact speed against the drop height points to the frame rate"
                     + (f": about {rate / r:.4g} Hz, not {rate:g} Hz" if rate else
                        f" (off by a factor {1 / r:.3g})"))
        else:
            text += ("; the impact speed against the drop height points to the calibration"
                     + (f": about {scale / c:.4g} cm/px, not {scale:g}" if scale else
                        f" (scale off by a factor {1 / c:.3g})"))
    elif ratio_a > 0:
        hints = []
        if rate:
            hints.append(f"{rate / math.sqrt(ratio_a):.4g} Hz if the calibration is right")
        if scale:
            hints.append(f"{scale / ratio_a:.4g} cm/px if the frame rate is right")
        if hints:
            text += "; it would be -g at " + " or ".join(hints)
    return [_reason("free_fall_not_g", severity, text)]


def fit_verdict(fit: Mapping, *, track: Mapping | None = None, impact: Mapping | None = None,
                n_points: int | None = None, recording_meta: Mapping | None = None,
                free_fall_cm: float | None = None, g: float = fitting.G_CM_S2) -> Verdict:
    """Judge a force-law fit (``DragFit.to_dict()``) and the free fall before it.

    Parameters
    ----------
    fit : mapping
        ``success``, ``message``, ``identifiable``, ``redchi``.
    track, impact : mapping, optional
        The track fitted and ``locate_impact``'s JSON, for the free-fall check.
    n_points : int, optional
        Samples fitted.
    recording_meta : mapping, optional
        ``source``, ``frame_rate_hz``, ``cm_per_px`` of the recording.
    free_fall_cm : float, optional
        Drop height [cm], which tells a wrong frame rate from a wrong scale.
    g : float
        Gravity [cm/s^2].
    """
    meta = dict(recording_meta or {})
    reasons = _source_reasons(meta)
    if not fit.get("success", True):
        reasons.append(_reason("not_converged", "failed",
                               f"the fit did not converge: {fit.get('message') or 'no message'}"))
    redchi = _finite(fit.get("redchi"))
    poor_fit = bool(fit.get("success", True) and redchi is not None and redchi > POOR_FIT_REDCHI)
    if poor_fit:
        reasons.append(_reason("poor_fit", "warning",
                               f"reduced chi-square {redchi:.3g}: the force law does not "
                               "describe these data within their errors"))
    if fit.get("identifiable") is False:
        reasons.append(_reason("unidentifiable", "warning",
                               "k and d1 are not separately determined by these data"))
    if n_points is not None:
        if n_points < MIN_SAMPLES_FAIL:
            reasons.append(_reason("too_few_samples", "failed",
                                   f"{n_points} samples between contact and stop"))
        elif n_points < MIN_SAMPLES_WARN:
            reasons.append(_reason("too_few_samples", "warning",
                                   f"only {n_points} samples between contact and stop"))
    if track is not None and impact is not None:
        reasons += _free_fall_reasons(
            free_fall_acceleration(track, impact), g=g, impact=impact,
            free_fall_cm=free_fall_cm, frame_rate_hz=meta.get("frame_rate_hz"),
            cm_per_px=track.get("cm_per_px") or meta.get("cm_per_px"), poor_fit=poor_fit)
    return Verdict(tuple(reasons))
