"""Acquisition runs into a trial: the synthetic camera or a configured camera."""

from __future__ import annotations

import acquisition
from api.core import CALIBRATION_KEYS, InvalidInput, TrialMeta


def camera_options(meta: dict, frame_rate_hz: float) -> dict:
    """Keywords of ``acquisition.open_camera`` for a real (or "auto") camera."""
    record = TrialMeta.from_dict(meta)
    options: dict = {"frame_rate_hz": float(frame_rate_hz)}
    try:  # the materials let "auto" fall back to a physics-true synthetic drop
        options["projectile"] = record.projectile.to_fitting()
        options["medium"] = record.medium.to_fitting()
        options["free_fall_cm"] = float(record.free_fall_cm)
    except (AttributeError, TypeError, ValueError):
        options = {"frame_rate_hz": float(frame_rate_hz), "sample": record.sample()}
    for key in CALIBRATION_KEYS:
        if getattr(record.camera, key) is not None:
            options[key] = float(getattr(record.camera, key))
    return options


def probe_camera(source: str, meta: dict, frame_rate_hz: float) -> None:
    """Open and close a real camera now, so a missing one is a 503 before any job."""
    if source.startswith(("opencv:", "pylon")):
        with acquisition.open_camera(source, **camera_options(meta, frame_rate_hz)):
            pass


def acquire_into_trial(store, trial_id: str, *, source: str = "synthetic",
                       n_frames: int | None = None, frame_rate_hz: float = 20000.0, seed: int = 0, rows: int | None = None,
                       cols: int | None = None, progress=None,
                       require_camera: bool = False) -> dict:
    """Record ``n_frames`` into a trial that has no recording; return its summary.

    ``source="synthetic"`` drops the trial's projectile into its medium from
    its ``free_fall_cm`` with ``acquisition.synthetic_recording``; any other
    source goes through ``acquisition.open_camera(source)``. With
    ``require_camera`` (the server's ``require_camera`` setting), ``"auto"``
    raises ``acquisition.CameraUnavailable`` instead of falling back to the
    synthetic camera.
    """
    meta = store.read_trial(trial_id)["meta"]
    record = TrialMeta.from_dict(meta)
    if progress is not None:
        progress(0.05)
    if source == "synthetic":
        if record.free_fall_cm is None:
            raise InvalidInput("the trial has no `free_fall_cm`; the synthetic camera needs it")
        if record.projectile is None or record.medium is None:
            raise InvalidInput("the trial needs `projectile` and `medium` for the synthetic camera")
        recording = acquisition.synthetic_recording(
            record.projectile.to_fitting(), record.medium.to_fitting(),
            free_fall_cm=record.free_fall_cm,
            n_frames=None if n_frames is None else int(n_frames),
            frame_rate_hz=float(frame_rate_hz), seed=int(seed),
            progress=None if progress is None else (
                lambda done, total: progress(0.05 + 0.75 * done / max(total, 1))),
            **{name: int(value) for name, value in (("rows", rows), ("cols", cols))
               if value is not None},
        )
    else:
        with acquisition.open_camera(source, **camera_options(meta, frame_rate_hz)) as camera:
            if require_camera and isinstance(camera, acquisition.SyntheticCamera):
                raise acquisition.CameraUnavailable(
                    f"no real camera answered for source {source!r} and require_camera forbids"
                    " the synthetic fallback")
            recording = camera.record(200 if n_frames is None else int(n_frames))
    if progress is not None:
        progress(0.8)
    rec_meta = record.camera.fill(recording.meta)
    rec_meta["sample"] = {**record.sample(), **(rec_meta.get("sample") or {})}
    recording = acquisition.Recording(recording.frames, recording.timestamps_s,
                                      recording.frame_ids, rec_meta)
    return store.put_recording(trial_id, recording)
