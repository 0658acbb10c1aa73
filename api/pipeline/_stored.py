"""Processing and fitting of stored trials (used by jobs, demo and reprocess).

``process_trial`` runs ``velocimetry.track`` on a trial's recording with the
recording's own calibration and stores a new track version;
``fit_stored_trial`` segments a stored track with ``fitting.locate_impact``
and fits the Katsuragi-Durian force law (Eq. 1) to depth and speed between
contact and stop, storing a new fit version.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

import fitting
import velocimetry
from api.core import CALIBRATION_KEYS, InvalidInput, TrialMeta, json_safe, software_version

ProgressCallback = Callable[[float], None]

_TRACK_KEYWORDS = ("preset", "roi")


def _report(progress: ProgressCallback | None, fraction: float) -> None:
    if progress is not None:
        progress(float(fraction))


def recording_calibration(recording, trial_meta: Mapping) -> dict:
    """``velocimetry.track``'s scale keywords: the recording's own, else the trial's camera.

    Returns ``{"cm_per_px": ...}`` (an explicit scale wins) or
    ``{"stripe_pitch_cm": ...}``; InvalidInput when neither is known.
    """
    filled = TrialMeta.from_dict(trial_meta).camera.fill(dict(recording.meta or {}))
    out = {key: float(filled[key]) for key in CALIBRATION_KEYS if filled.get(key) is not None}
    if not out:
        raise InvalidInput(
            "the recording and the trial have neither `cm_per_px` nor `stripe_pitch_cm`;"
            " set camera.cm_per_px or camera.stripe_pitch_cm on the trial"
        )
    if "cm_per_px" in out:  # an explicit scale wins; the pitch is then redundant
        out.pop("stripe_pitch_cm", None)
    return out


def process_trial(store, trial_id: str, settings: dict | None = None,
                  progress: ProgressCallback | None = None) -> int:
    """Track a stored trial's recording and store the result as a new version.

    Parameters
    ----------
    store : TrialStore
    trial_id : str
    settings : dict, optional
        ``preset`` ("fast", "balanced", "accurate"), ``roi`` and any
        ``velocimetry.track`` override, field by field.
    progress : callable(float), optional
        Called with the fraction done (0-1).

    Returns
    -------
    version : int
        The new track version.
    """
    settings = dict(settings or {})
    _report(progress, 0.0)
    trial = store.read_trial(trial_id)
    recording = store.read_recording(trial_id)
    _report(progress, 0.2)
    calibration = recording_calibration(recording, trial["meta"])
    keywords = {key: settings.pop(key) for key in _TRACK_KEYWORDS if key in settings}
    result = velocimetry.track(
        recording.frames,
        timestamps_s=np.asarray(recording.timestamps_s, dtype=float),
        **calibration,
        **keywords,
        **settings,
    )
    _report(progress, 0.9)
    provenance = {
        "software_version": software_version(),
        "step": "process_trial",
        "requested_settings": json_safe({**keywords, **settings}),
        "calibration": calibration,
        "recording_source": (getattr(recording, "meta", {}) or {}).get("source"),
    }
    version = store.add_track(trial_id, result, provenance)
    _report(progress, 1.0)
    return version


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
    good = np.isfinite(z_err_cm) & (z_err_cm > 0)
    err = None
    if good.any():
        err = np.where(good, z_err_cm, np.median(z_err_cm[good])) / math.sqrt(2.0)
    window = min(window, t_s.size)
    _, dz_dt, _, _, dz_dt_err, _ = velocimetry.local_polynomial(
        t_s, z_cm, err, window=window, order=min(_SPEED_ORDER, window - 1))
    return -dz_dt, (None if err is None else dz_dt_err)


def impact_segment(track: Mapping, *, g: float = fitting.G_CM_S2) -> tuple[dict, dict]:
    """Depth and speed after contact and before stop from a stored track.

    Returns ``(segment, impact)``: ``segment`` has depth_cm, speed_cm_s and
    speed_err_cm_s (or None) arrays and depth_err_cm (the contact position's
    1-sigma error, or None: pass it as ``fit_trial(depth_err_cm=...)`` or as
    the fourth element of a ``fit_trials`` tuple); ``impact`` the JSON-safe
    Impact fields.

    The speeds are re-derived from ``z_cm`` with a cubic local polynomial on
    the track's window (``settings["sg_window"]``, default 21): the track's
    quadratic ``v_cm_s`` is biased where the deceleration changes fast
    (measured: up to ~25 speed errors right after contact on synthetic
    drops, a coherent ~1-sigma bias of k and d1). Samples whose window
    straddles the contact or the stop (the acceleration jumps there) are left
    out, half a window on each side. On 48 synthetic-camera drops this took
    the k and 1/d1 pulls from mean +0.9 and -1.1 (1-sigma coverage 0.46 and
    0.21) to mean ~0 and std ~1.
    """
    valid = np.asarray(track["valid"], dtype=bool) & np.isfinite(np.asarray(track["z_cm"], float))
    if valid.sum() < 5:
        raise InvalidInput(f"the track has {int(valid.sum())} valid samples; at least 5 are needed")
    t_s = np.asarray(track["t_s"], dtype=float)[valid]
    z_cm = np.asarray(track["z_cm"], dtype=float)[valid]
    z_err = np.asarray(track["z_err_cm"], dtype=float)[valid]
    z_err_arg = z_err if np.all(np.isfinite(z_err)) and np.all(z_err > 0) else None
    impact = fitting.locate_impact(t_s, z_cm, z_err_cm=z_err_arg, g=g)
    window = _filter_window(track)
    speed_all, speed_err_all = _fit_speeds(t_s, z_cm, z_err, window)
    half = window // 2
    start = int(impact.contact_index) + half
    stop = int(impact.stop_index) - (half if impact.stopped else 0)
    if stop - start < 8:  # too short to trim: keep the whole segment
        start, stop = int(impact.contact_index), int(impact.stop_index)
    depth_cm = float(impact.z_contact_cm) - z_cm[start:stop]
    speed_cm_s = speed_all[start:stop]
    keep = np.isfinite(depth_cm) & np.isfinite(speed_cm_s)
    speed_err = None if speed_err_all is None else speed_err_all[start:stop]
    if speed_err is not None and not (np.all(np.isfinite(speed_err[keep]))
                                      and np.all(speed_err[keep] > 0)):
        speed_err = None
    depth_err = float(impact.z_contact_err_cm)
    segment = {
        "depth_cm": depth_cm[keep],
        "speed_cm_s": speed_cm_s[keep],
        "speed_err_cm_s": None if speed_err is None else speed_err[keep],
        "depth_err_cm": depth_err if math.isfinite(depth_err) and depth_err > 0 else None,
    }
    if segment["depth_cm"].size < 3:
        raise InvalidInput(
            f"only {segment['depth_cm'].size} samples between contact and stop; cannot fit"
        )
    return segment, json_safe(impact)


def _mass_and_gravity(store, trial_id: str) -> tuple[float, float]:
    """The trial's projectile mass [g] and g [cm/s^2] (InvalidInput without a projectile)."""
    meta = TrialMeta.from_dict(store.read_trial(trial_id)["meta"])
    if meta.projectile is None or not meta.projectile.mass_g > 0:
        raise InvalidInput(f"trial {trial_id!r} has no projectile mass `projectile.mass_g`")
    return float(meta.projectile.mass_g), float(meta.g_cm_s2)


def fit_stored_trial(store, trial_id: str, track_version: int | None = None,
                     model: str = "auto") -> int:
    """Fit the force law to a stored track (latest by default); store a new fit version.

    The projectile mass is the trial's ``projectile.mass_g`` [g]; gravity its
    ``g_cm_s2`` (default ``fitting.G_CM_S2``). The stored fit is
    ``DragFit.to_dict()`` plus ``impact`` (``locate_impact``'s fields),
    ``track_version``, ``mass_g`` and ``n_points``.
    """
    mass_g, g = _mass_and_gravity(store, trial_id)
    track = store.read_track(trial_id, track_version)
    segment, impact = impact_segment(track, g=g)
    result = fitting.fit_trial(
        segment["depth_cm"], segment["speed_cm_s"], m=float(mass_g),
        speed_err_cm_s=segment["speed_err_cm_s"], model=model, g=g,
        depth_err_cm=segment["depth_err_cm"],
    )
    fit = dict(result.to_dict())
    fit.update({
        "impact": impact,
        "track_version": int(track["version"]),
        "mass_g": float(mass_g),
        "g_cm_s2": g,
        "n_points": int(segment["depth_cm"].size),
    })
    provenance = {"software_version": software_version(), "step": "fit_stored_trial",
                  "model": model, "track_version": int(track["version"])}
    return store.add_fit(trial_id, fit, provenance)


def fit_stored_trials(store, trial_ids: list[str], *, track_versions: Mapping | None = None,
                      model: str = "auto") -> dict:
    """Joint fit (shared k, d1; v0 per trial) over stored trials of one projectile.

    Returns ``JointDragFit.to_dict()`` plus trial_ids, track_versions, mass_g.
    """
    track_versions = dict(track_versions or {})
    masses, segments, versions = set(), [], []
    g_values = set()
    for trial_id in trial_ids:
        mass_g, g = _mass_and_gravity(store, trial_id)
        masses.add(round(mass_g, 9))
        g_values.add(g)
        track = store.read_track(trial_id, track_versions.get(trial_id))
        segment, _ = impact_segment(track, g=g)
        segments.append((segment["depth_cm"], segment["speed_cm_s"], segment["speed_err_cm_s"],
                         segment["depth_err_cm"]))
        versions.append(int(track["version"]))
    if len(masses) != 1 or len(g_values) != 1:
        raise InvalidInput("`trial_ids` must share one projectile mass and one g for a joint fit")
    mass_g, g = masses.pop(), g_values.pop()
    result = fitting.fit_trials(segments, m=mass_g, model=model, g=g)
    out = dict(result.to_dict())
    out.update({"trial_ids": list(trial_ids), "track_versions": versions, "mass_g": mass_g,
                "g_cm_s2": g})
    return json_safe(out)
