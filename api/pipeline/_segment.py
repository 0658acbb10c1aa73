"""The impact segment of a track: depth and speed between contact and stop."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

import fitting
import velocimetry
from api.core import InvalidInput, json_safe

from ._white_speed import white_by_speed

_SPEED_ORDER = 3
"""Local-polynomial order of the fit's speeds. On a symmetric window the
derivative of a cubic equals the quartic's, whose curvature bias is far below
the noise, unlike the track's own quadratic ``v_cm_s`` (see ``impact_segment``)."""
_DEFAULT_WINDOW = 21


def _filter_window(track: Mapping) -> int:
    """The track's local-polynomial window (samples): ``sg_window`` of its settings."""
    settings = track.get("settings") if isinstance(track, Mapping) else None
    window = settings.get("sg_window") if isinstance(settings, Mapping) else None
    try:
        window = int(window)
    except (TypeError, ValueError):
        return _DEFAULT_WINDOW
    return window if window >= 5 else _DEFAULT_WINDOW


def _fit_speeds(t_s, z_cm, z_err_cm, window: int):
    """Downward speed and its error from z by a cubic local polynomial (``window`` samples).

    ``z_err_cm`` includes the reference frame's error (common to every
    sample, so absent from derivatives; zero at the reference): with equal
    per-frame errors each frame's own error is ``z_err / sqrt(2)``. Returns
    ``(speed_cm_s, speed_err_cm_s or None)``.
    """
    err = _weights_err(z_err_cm)
    window = min(window, t_s.size)
    _, dz_dt, _, _, dz_dt_err, _ = velocimetry.local_polynomial(
        t_s, z_cm, err, window=window, order=min(_SPEED_ORDER, window - 1))
    return -dz_dt, (None if err is None else dz_dt_err)


def _weights_err(z_err_cm):
    """Each frame's own position error (``z_err / sqrt(2)``, bad values the median), or None."""
    good = np.isfinite(z_err_cm) & (z_err_cm > 0)
    if not good.any():
        return None
    return np.where(good, z_err_cm, np.median(z_err_cm[good])) / math.sqrt(2.0)


def track_scale_error(track: Mapping) -> float:
    """The track's relative length-scale error (``Track.scale_rel_err``), 0 when not known.

    velocimetry reports it when it derived ``cm_per_px`` from the stripe
    pitch (the pitch estimate's error, common to every sample); 0 when the
    scale was given, NaN from estimators (and old track files) that do not
    measure it, which is taken as 0 here: the fits then carry no scale term,
    as before.
    """
    value = track.get("scale_rel_err") if isinstance(track, Mapping) else None
    try:
        value = float(value)
    except (TypeError, ValueError):
        return 0.0
    return value if math.isfinite(value) and value > 0 else 0.0


def _track_cm_per_px(track: Mapping) -> float | None:
    """The track's scale [cm/px] (``cm_per_px``, else its settings'), None when not known."""
    settings = track.get("settings") if isinstance(track, Mapping) else None
    for value in (track.get("cm_per_px") if isinstance(track, Mapping) else None,
                  settings.get("cm_per_px") if isinstance(settings, Mapping) else None):
        try:
            value = float(value)
        except (TypeError, ValueError):
            continue
        if math.isfinite(value) and value > 0:
            return value
    return None


def track_noise_model(track: Mapping) -> fitting.TrackNoise | None:
    """The track's stated position-error model (``Track.error_model``) as a ``fitting.TrackNoise``.

    Over the track's valid samples, the parts correlated along the rod on
    its positions ``z_cm``; None when the track states none (older track
    files, user-supplied tracks, ``track(state_error_model=False)``). When the track's scale
    is known (``cm_per_px``, or its settings'), the white part of the
    samples moving faster than 1 px per frame is scaled to the track's own
    third differences at that speed (:func:`white_by_speed`: velocimetry's
    one calibration factor per track understated the fast frames' white
    error up to 2x in rms with the demo's irregular print, the frames the
    fits take v0 and d1 from).
    """
    model = track.get("error_model") if isinstance(track, Mapping) else None
    if model is None:
        return None
    get = model.get if isinstance(model, Mapping) else (lambda name: getattr(model, name))
    valid = np.asarray(track["valid"], dtype=bool) & np.isfinite(np.asarray(track["z_cm"], float))
    white = np.asarray([math.nan if v is None else v for v in get("white_err_cm")], dtype=float)
    if white.shape != valid.shape:
        raise InvalidInput(f"the track's error model has {white.size} samples, the track {valid.size}")
    white = white[valid]
    if not np.all(np.isfinite(white)):
        raise InvalidInput("the track's error model has no white error for some valid samples")
    cm_per_px = _track_cm_per_px(track)
    if cm_per_px is not None and np.all(white > 0):
        # the fast frames' white part, checked against the track's own third differences
        white = white * white_by_speed(np.asarray(track["z_cm"], dtype=float)[valid] / cm_per_px,
                                       white / cm_per_px, np.asarray(track["t_s"], dtype=float)[valid])
    variances = tuple(float(v) for v in get("corr_var_cm2") or ())
    lengths = tuple(float(v) for v in get("corr_length_cm") or ())
    try:
        return fitting.TrackNoise(1.0, white, np.asarray(track["z_cm"], dtype=float)[valid], variances,
                                  lengths, ("position",) * len(variances))
    except ValueError as error:
        raise InvalidInput(f"the track's error model is not usable: {error}") from None


def impact_segment(track: Mapping, *, g: float = fitting.G_CM_S2,
                   noise_model: fitting.TrackNoise | None = None) -> tuple[dict, dict]:
    """Depth and speed after contact and before stop from a stored track.

    Returns ``(segment, impact)``: ``segment`` has depth_cm, speed_cm_s and
    speed_err_cm_s (or None) arrays, scale_rel_err (:func:`track_scale_error`,
    for ``fit_trial(scale_rel_err=...)``) and depth_err_cm (the contact position's
    1-sigma error, or None: pass it as ``fit_trial(depth_err_cm=...)`` or as
    the fourth element of a ``fit_trials`` tuple), indices and noise (the
    ``fitting.SegmentNoise`` of the track's position-noise model, or None:
    ``fit_trial(segment_noise=...)``, the fifth element of a ``fit_trials``
    tuple); ``impact`` the JSON-safe Impact fields.

    The speeds are re-derived from ``z_cm`` with a cubic local polynomial on
    the track's window (``settings["sg_window"]``, default 21): the track's
    quadratic ``v_cm_s`` is biased where the deceleration changes fast
    (measured: up to ~25 speed errors right after contact on synthetic
    drops, a coherent ~1-sigma bias of k and d1). Samples whose window
    straddles the contact or the stop (the acceleration jumps there) are left
    out, half a window on each side. On 48 synthetic-camera drops this took
    the k and 1/d1 pulls from mean +0.9 and -1.1 (1-sigma coverage 0.46 and
    0.21) to mean ~0 and std ~1.

    ``noise_model`` is the covariance of the track's position errors as its
    maker states it (a ``fitting.TrackNoise`` over the track's *valid*
    samples; default :func:`track_noise_model`, the track's own
    ``error_model``): the contact's error and the segment's ``noise`` then
    use it instead of a model fitted to the contact fit's residuals
    (``fitting.locate_impact(noise_model=...)``), which remains the fallback
    for tracks that state none.
    """
    valid = np.asarray(track["valid"], dtype=bool) & np.isfinite(np.asarray(track["z_cm"], float))
    if valid.sum() < 5:
        raise InvalidInput(f"the track has {int(valid.sum())} valid samples; at least 5 are needed")
    t_s = np.asarray(track["t_s"], dtype=float)[valid]
    z_cm = np.asarray(track["z_cm"], dtype=float)[valid]
    z_err = np.asarray(track["z_err_cm"], dtype=float)[valid]
    z_err_arg = z_err if np.all(np.isfinite(z_err)) and np.all(z_err > 0) else None
    scale_rel_err = track_scale_error(track)
    if noise_model is None:
        noise_model = track_noise_model(track)
    if noise_model is not None and noise_model.size != t_s.size:
        raise InvalidInput(f"the noise model describes {noise_model.size} samples, the track has "
                           f"{t_s.size} valid samples")
    located = fitting.locate_impact(t_s, z_cm, z_err_cm=z_err_arg, g=g,
                                    scale_rel_err=scale_rel_err, noise_model=noise_model)
    impact = json_safe(located)
    segment = {**cut_segment(track, impact), "scale_rel_err": scale_rel_err, "noise": None}
    if getattr(located, "position_noise", None) is not None:
        # how the segment's depths and speeds derive from the positions, with the track's
        # position-noise model: the fit propagates it (fit_trial(segment_noise=...))
        segment["noise"] = fitting.segment_noise(
            located, t_s, segment["indices"], window=min(_filter_window(track), t_s.size),
            order=_SPEED_ORDER, z_err_cm=_weights_err(z_err))
    return segment, impact


def z_from_surface(track: Mapping, impact: Mapping | None) -> tuple[np.ndarray, str]:
    """The track's z [cm] from the surface once the contact is located, and its origin.

    ``velocimetry`` measures z from the first frame; with a located contact
    (``impact["z_contact_cm"]``, e.g. a fit's ``impact`` of this track) z is
    shifted so that z = 0 at the surface and z < 0 below it (the paper's
    Eq. 1 axis). Returns ``(z_cm, "surface")``, or the unshifted z and
    ``"first_frame"`` while the contact is not known.
    """
    z_cm = np.asarray(track["z_cm"], dtype=float)
    contact = None if not impact else impact.get("z_contact_cm")
    if contact is None or not math.isfinite(float(contact)):
        return z_cm, "first_frame"
    return z_cm - float(contact), "surface"


def cut_segment(track: Mapping, impact: Mapping) -> dict:
    """Depth and speed between contact and stop, cut from a track with a located ``impact``.

    The one cut of :func:`impact_segment`, usable with the ``impact`` a fit
    stored (the campaign analysis and the figures cut again without locating
    the impact a second time): the valid samples, cubic local-polynomial
    speeds on the track's window, half a window left out at contact and at
    the stop.

    Parameters
    ----------
    track : mapping
        ``t_s``, ``z_cm``, ``z_err_cm``, ``valid`` arrays and ``settings``.
    impact : mapping
        ``contact_index`` and ``stop_index`` (counting the valid samples),
        ``z_contact_cm`` [cm], ``z_contact_err_cm`` [cm] (or None),
        ``stopped``.

    Returns
    -------
    dict
        ``depth_cm``, ``speed_cm_s``, ``speed_err_cm_s`` (or None) arrays,
        ``depth_err_cm`` (or None) and ``indices`` (each sample's index among
        the track's valid samples).

    Raises
    ------
    InvalidInput
        If the impact lacks its indices, they do not fit the track, or fewer
        than 3 samples lie between contact and stop.
    """
    try:
        contact = int(impact["contact_index"])
        stop_index = int(impact["stop_index"])
        z_contact = float(impact["z_contact_cm"])
    except (KeyError, TypeError, ValueError) as error:
        raise InvalidInput(f"the `impact` lacks contact_index, stop_index or z_contact_cm "
                           f"({error})") from None
    valid = np.asarray(track["valid"], dtype=bool) & np.isfinite(np.asarray(track["z_cm"], float))
    t_s = np.asarray(track["t_s"], dtype=float)[valid]
    z_cm = np.asarray(track["z_cm"], dtype=float)[valid]
    z_err = np.asarray(track["z_err_cm"], dtype=float)[valid]
    if not 0 <= contact < stop_index <= t_s.size:
        raise InvalidInput(f"the impact (samples {contact}-{stop_index}) does not fit the "
                           f"track's {t_s.size} valid samples")
    window = _filter_window(track)
    speed_all, speed_err_all = _fit_speeds(t_s, z_cm, z_err, window)
    half = window // 2
    start = contact + half
    stop = stop_index - (half if impact.get("stopped") else 0)
    if stop - start < 8:  # too short to trim: keep the whole segment
        start, stop = contact, stop_index
    depth_cm = z_contact - z_cm[start:stop]
    speed_cm_s = speed_all[start:stop]
    keep = np.isfinite(depth_cm) & np.isfinite(speed_cm_s)
    speed_err = None if speed_err_all is None else speed_err_all[start:stop]
    if speed_err is not None and not (np.all(np.isfinite(speed_err[keep]))
                                      and np.all(speed_err[keep] > 0)):
        speed_err = None
    depth_err = impact.get("z_contact_err_cm")
    depth_err = None if depth_err is None else float(depth_err)
    segment = {
        "depth_cm": depth_cm[keep],
        "speed_cm_s": speed_cm_s[keep],
        "speed_err_cm_s": None if speed_err is None else speed_err[keep],
        "depth_err_cm": depth_err if depth_err is not None and math.isfinite(depth_err)
        and depth_err > 0 else None,
        "indices": np.arange(start, stop)[keep],  # of the valid samples
    }
    if segment["depth_cm"].size < 3:
        raise InvalidInput(
            f"only {segment['depth_cm'].size} samples between contact and stop; cannot fit")
    return segment
