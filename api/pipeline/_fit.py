"""Fits of the force law (paper Eq. 2) to tracks: of a file's track, of stored trials.

``fit_segment`` is the one implementation (locate the impact, take the
segment, ``fitting.fit_trial``); ``fit_stored_trial`` stores its result as a
new fit version, ``fit_stored_trials`` fits k and d1 shared over trials.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

import fitting
from api.core import InvalidInput, TrialMeta, fit_json, json_flagged, software_version

from ._segment import impact_segment
from ._verdicts import Verdict, fit_verdict

_TRACK_FIELDS = ("t_s", "z_cm", "v_cm_s", "a_cm_s2", "z_err_cm", "v_err_cm_s", "a_err_cm_s2",
                 "valid", "scale_rel_err")


def track_as_dict(track) -> dict:
    """The arrays of a ``velocimetry.Track`` in the store's ``read_track`` layout (and its error model and scale)."""
    return {**{name: np.asarray(getattr(track, name, np.nan)) for name in _TRACK_FIELDS},
            "error_model": getattr(track, "error_model", None),
            "cm_per_px": getattr(track, "cm_per_px", None)}


def recording_mass_g(recording) -> float | None:
    """The projectile mass [g] from a recording's sample metadata, if known."""
    sample = recording.meta.get("sample") or {}
    mass = sample.get("mass_g")
    return None if mass is None else float(mass)


def fit_segment(track, *, mass_g: float, model: str = "auto", g: float | None = None,
                noise_model: fitting.TrackNoise | None = None):
    """Locate the impact in a track and fit the force law; returns (DragFit, segment, impact).

    ``noise_model``: the track's stated position-error covariance over its
    valid samples, as for :func:`impact_segment`.
    """

    g = fitting.G_CM_S2 if g is None else float(g)
    segment, impact = impact_segment(track if isinstance(track, Mapping) else track_as_dict(track),
                                     g=g, noise_model=noise_model)
    fit = fitting.fit_trial(segment["depth_cm"], segment["speed_cm_s"], m=float(mass_g),
                            speed_err_cm_s=segment["speed_err_cm_s"], model=model, g=g,
                            depth_err_cm=segment.get("depth_err_cm"),
                            scale_rel_err=segment.get("scale_rel_err", 0.0),
                            segment_noise=segment.get("noise"))
    return fit, segment, impact


def judged_fit(track, *, mass_g: float, model: str = "auto", g: float | None = None,
               recording_meta: Mapping | None = None, free_fall_cm: float | None = None,
               track_verdict: Mapping | None = None) -> tuple[dict, dict]:
    """:func:`fit_segment` and its verdict: ``(fit, segment)``.

    ``fit`` is ``DragFit.to_dict()`` plus ``impact``, ``n_points``,
    ``mass_g``, ``g_cm_s2``, ``status`` and ``reasons`` (the fit's own
    verdict merged with ``track_verdict``, the verdict of the track it was
    made from: a fit of a failed track is failed).
    """
    g = fitting.G_CM_S2 if g is None else float(g)
    arrays = track if isinstance(track, Mapping) else {
        **track_as_dict(track), "quality": getattr(track, "quality", {}),
        "cm_per_px": getattr(track, "cm_per_px", None)}
    result, segment, impact = fit_segment(arrays, mass_g=mass_g, model=model, g=g)
    fit = dict(result.to_dict())
    n_points = int(segment["depth_cm"].size)
    verdict = fit_verdict(fit, track=arrays, impact=impact, n_points=n_points,
                          recording_meta=recording_meta, free_fall_cm=free_fall_cm, g=g)
    if track_verdict:
        verdict = Verdict(tuple(track_verdict.get("reasons") or ())) + verdict
    fit.update({"impact": impact, "n_points": n_points, "mass_g": float(mass_g), "g_cm_s2": g,
                **verdict.to_dict()})
    return fit, segment


def _recording_meta(trial: Mapping) -> dict:
    """What the index knows of a trial's recording, with the trial's camera filling gaps."""
    record = TrialMeta.from_dict(trial["meta"])
    meta = record.camera.fill(dict(trial.get("recording") or {}))
    if meta.get("source") is None:
        meta["source"] = record.source or record.camera.source
    return meta


def _mass_and_gravity(store, trial_id: str) -> tuple[float, float]:
    """The trial's projectile mass [g] and g [cm/s^2] (InvalidInput without a projectile)."""
    meta = TrialMeta.from_dict(store.read_trial(trial_id)["meta"])
    if meta.projectile is None or not meta.projectile.mass_g > 0:
        raise InvalidInput(
            f"trial {trial_id!r} has no projectile (unknown): give one with `impactlab trials "
            f"edit {trial_id} --projectile SLUG` or PATCH /api/v1/trials/{trial_id} before "
            "fitting")
    return float(meta.projectile.mass_g), float(meta.g_cm_s2)


def _same_fit(store, trial_id: str, track_version: int, model: str,
              meta_version: int | None) -> int | None:
    """The latest stored fit made from the same track version, model and metadata version."""
    for summary in reversed(store.track_summaries(trial_id, "fits")):
        if (summary.get("track_version") == track_version and summary.get("model_requested",
                                                                           "auto") == model
                and summary.get("meta_version") == meta_version):
            return int(summary["version"])
    return None


def fit_stored_trial(store, trial_id: str, track_version: int | None = None,
                     model: str = "auto", *, reuse: bool = True) -> int:
    """Fit the force law to a stored track (latest by default); store a new fit version.

    The projectile mass is the trial's ``projectile.mass_g`` [g]; gravity its
    ``g_cm_s2`` (default ``fitting.G_CM_S2``). The stored fit is
    :func:`judged_fit`'s (``DragFit.to_dict()``, ``impact``, ``n_points``,
    ``mass_g``, ``status``, ``reasons``) plus ``track_version``,
    ``model_requested`` and ``meta_version`` (the trial metadata version it
    used). With ``reuse`` (default), a stored fit of the same track version,
    model and metadata version is returned instead of writing an identical
    new version.
    """
    trial = store.read_trial(trial_id)
    mass_g, g = _mass_and_gravity(store, trial_id)
    track = store.read_track(trial_id, track_version)
    meta_version = trial.get("meta_version", 1)
    if reuse:
        same = _same_fit(store, trial_id, int(track["version"]), model, meta_version)
        if same is not None:
            return same
    record = TrialMeta.from_dict(trial["meta"])
    fit, _ = judged_fit(track, mass_g=mass_g, model=model, g=g,
                        recording_meta=_recording_meta(trial), free_fall_cm=record.free_fall_cm,
                        track_verdict=track.get("verdict"))
    fit.update({"track_version": int(track["version"]), "model_requested": model,
                "meta_version": meta_version})
    provenance = {"software_version": software_version(), "step": "fit_stored_trial",
                  "model": model, "track_version": int(track["version"]),
                  "meta_version": meta_version}
    return store.add_fit(trial_id, fit, provenance)


def fit_stored_trials(store, trial_ids: list[str], *, track_versions: Mapping | None = None,
                      model: str = "auto") -> dict:
    """Joint fit (shared k, d1; v0 per trial) over stored trials of one projectile.

    Returns the joint fit as fit JSON (``api.core.fit_json`` of ``JointDragFit.to_dict()``:
    k_g_s2, d1_cm, v0_cm_s, ...; non-finite numbers flagged) plus trial_ids,
    track_versions, mass_g, g_cm_s2.
    """
    track_versions = dict(track_versions or {})
    masses, segments, versions, scale_errors = set(), [], [], []
    g_values = set()
    for trial_id in trial_ids:
        mass_g, g = _mass_and_gravity(store, trial_id)
        masses.add(round(mass_g, 9))
        g_values.add(g)
        track = store.read_track(trial_id, track_versions.get(trial_id))
        segment, _ = impact_segment(track, g=g)
        segments.append((segment["depth_cm"], segment["speed_cm_s"], segment["speed_err_cm_s"],
                         segment["depth_err_cm"], segment.get("noise")))
        scale_errors.append(segment.get("scale_rel_err", 0.0))
        versions.append(int(track["version"]))
    if len(masses) != 1 or len(g_values) != 1:
        raise InvalidInput("`trial_ids` must share one projectile mass and one g for a joint fit")
    mass_g, g = masses.pop(), g_values.pop()
    result = fitting.fit_trials(segments, m=mass_g, model=model, g=g, scale_rel_err=scale_errors)
    out = dict(result.to_dict())
    out.update({"trial_ids": list(trial_ids), "track_versions": versions, "mass_g": mass_g,
                "g_cm_s2": g})
    return json_flagged(fit_json(out))
