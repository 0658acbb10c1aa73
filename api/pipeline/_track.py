"""Stripe PIV on a recording: the one call of ``velocimetry.track`` in the application.

``track_recording`` tracks any recording (a file's or a stored trial's) with
its calibration; ``process_trial`` does it for a stored trial and stores the
result as a new track version.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

import velocimetry
from api.core import CALIBRATION_KEYS, InvalidInput, TrialMeta, json_safe, software_version

from ._verdicts import Verdict, track_verdict

ProgressCallback = Callable[[float], None]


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


def track_recording(recording, settings: dict | None = None, *,
                    calibration: dict | None = None, progress: ProgressCallback | None = None):
    """``velocimetry.track`` on a recording with its calibration.

    Parameters
    ----------
    recording : acquisition.Recording
    settings : dict, optional
        ``preset``, ``roi`` and any ``velocimetry.track`` override.
    calibration : dict, optional
        ``{"cm_per_px": ...}`` or ``{"stripe_pitch_cm": ...}``; default the
        recording's own (:func:`recording_calibration`).
    progress : callable(float), optional
        Passed to ``velocimetry.track`` (fraction of frames done).

    The track states its error model (``state_error_model=True``: white
    plus parts correlated along the rod, each from the run's own
    estimation), which the fit then uses for the contact's error and its
    propagation (bench_fitting.py table 5: pulls of v0, k and d1 0.87-1.12
    over 96 drops, against 0.74-1.32 with a noise model fitted to each
    track's residuals).
    """
    if calibration is None:
        calibration = recording_calibration(recording, {})
    return velocimetry.track(
        recording.frames,
        timestamps_s=np.asarray(recording.timestamps_s, dtype=float),
        progress=progress,
        **calibration,
        **{"state_error_model": True, **dict(settings or {})},
    )


def judge_track(track, recording, trial_meta: Mapping | None = None,
                calibration: Mapping | None = None) -> Verdict:
    """The verdict on a track of ``recording`` (a ``velocimetry.Track`` or its dict).

    The trial's metadata (``trial_meta``) give the drop height and g, and
    fill the calibration the recording lacks; ``calibration`` is the scale
    the track was made with.
    """
    record = TrialMeta.from_dict(trial_meta or {})
    meta = record.camera.fill(dict(getattr(recording, "meta", {}) or {}))
    meta.update({key: value for key, value in (calibration or {}).items() if value is not None})
    arrays = track if isinstance(track, Mapping) else {
        "t_s": track.t_s, "v_cm_s": track.v_cm_s, "valid": track.valid,
        "quality": getattr(track, "quality", {}), "cm_per_px": getattr(track, "cm_per_px", None)}
    free_fall = record.free_fall_cm
    if free_fall is None:
        free_fall = (meta.get("sample") or {}).get("free_fall_cm")
    return track_verdict(arrays, recording_meta=meta, free_fall_cm=free_fall, g=record.g_cm_s2)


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
        The new track version; its verdict (:func:`judge_track`) is stored
        with it (``read_track(...)["verdict"]``).
    """
    settings = dict(settings or {})
    _report(progress, 0.0)
    trial = store.read_trial(trial_id)
    recording = store.read_recording(trial_id)
    _report(progress, 0.05)
    calibration = recording_calibration(recording, trial["meta"])
    result = track_recording(recording, settings, calibration=calibration,
                             progress=None if progress is None else (
                                 lambda done: progress(0.05 + 0.9 * done)))
    _report(progress, 0.95)
    provenance = {
        "software_version": software_version(),
        "step": "process_trial",
        "requested_settings": json_safe(settings),
        "calibration": calibration,
        "recording_source": (getattr(recording, "meta", {}) or {}).get("source"),
        "meta_version": trial.get("meta_version", 1),
    }
    verdict = judge_track(result, recording, trial["meta"], calibration)
    version = store.add_track(trial_id, result, provenance, verdict=verdict.to_dict())
    _report(progress, 1.0)
    return version
