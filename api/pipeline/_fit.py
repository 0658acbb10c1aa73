"""Fits of the force law (paper Eq. 2) to tracks: of a file's track, of stored trials.

``fit_segment`` is the one implementation (locate the impact, take the
segment, ``fitting.fit_trial``); ``fit_stored_trial`` stores its result as a
new fit version, ``fit_stored_trials`` fits k and d1 shared over trials.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

import fitting
from api.core import InvalidInput, TrialMeta, json_safe, software_version

from ._segment import impact_segment

_TRACK_FIELDS = ("t_s", "z_cm", "v_cm_s", "a_cm_s2", "z_err_cm", "v_err_cm_s", "a_err_cm_s2",
                 "valid")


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
    segment, impact = impact_segment(track if isinstance(track, Mapping) else track_as_dict(track),
                                     g=g)
    fit = fitting.fit_trial(segment["depth_cm"], segment["speed_cm_s"], m=float(mass_g),
                            speed_err_cm_s=segment["speed_err_cm_s"], model=model, g=g,
                            depth_err_cm=segment.get("depth_err_cm"))
    return fit, segment, impact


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
    result, segment, impact = fit_segment(track, mass_g=mass_g, model=model, g=g)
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
