"""Processing and fitting of recording files outside a store (``process``/``fit``)."""

from __future__ import annotations

import numpy as np

import fitting
import velocimetry

from ._stored import impact_segment, recording_calibration

_TRACK_FIELDS = ("t_s", "z_cm", "v_cm_s", "a_cm_s2", "z_err_cm", "v_err_cm_s", "a_err_cm_s2",
                 "valid")


def track_recording(recording, settings: dict | None = None, *, cm_per_px: float | None = None):
    """``velocimetry.track`` on a recording with its own calibration (or ``cm_per_px``)."""

    calibration = {"cm_per_px": float(cm_per_px)} if cm_per_px else recording_calibration(recording, {})
    return velocimetry.track(
        recording.frames,
        timestamps_s=np.asarray(recording.timestamps_s, dtype=float),
        **calibration,
        **dict(settings or {}),
    )


def track_as_dict(track) -> dict:
    """The arrays of a ``velocimetry.Track`` in the store's ``read_track`` layout."""
    return {name: np.asarray(getattr(track, name)) for name in _TRACK_FIELDS}


def recording_mass_g(recording) -> float | None:
    """The projectile mass [g] from a recording's sample metadata, if known."""
    sample = recording.meta.get("sample") or {}
    mass = sample.get("mass_g")
    return None if mass is None else float(mass)


def fit_segment(track, *, mass_g: float, model: str = "auto", g: float | None = None):
    """Locate the impact in a track and fit the force law; returns (DragFit, segment, impact)."""

    g = fitting.G_CM_S2 if g is None else float(g)
    segment, impact = impact_segment(track_as_dict(track) if not isinstance(track, dict) else track,
                                     g=g)
    fit = fitting.fit_trial(segment["depth_cm"], segment["speed_cm_s"], m=float(mass_g),
                            speed_err_cm_s=segment["speed_err_cm_s"], model=model, g=g,
                            depth_err_cm=segment.get("depth_err_cm"))
    return fit, segment, impact
