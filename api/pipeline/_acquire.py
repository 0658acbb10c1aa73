"""Acquisition runs into a trial: the synthetic camera or a configured camera.

Frames are streamed to disk as the camera delivers them (blocks of 64
appended to a chunked HDF5 spool, ``api.store.FrameSpool``), and the
trial's recording is written from the spool: an acquisition holds one
block in memory, not the whole stack. The metadata are those
``Camera.record`` gives (the camera assembles them from the timestamps and
frame ids alone). The memory budget of a camera acquisition is computed
from the opened camera's real frame size (:func:`probe_camera`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

import acquisition
from api.core import CALIBRATION_KEYS, InvalidInput, TrialMeta
from api.store import FrameSpool

BLOCK_FRAMES = 64
"""Frames read from the camera, and held in memory, at a time."""


@dataclass(frozen=True)
class FrameGeometry:
    """What one frame of an opened camera takes: its shape and pixel type."""

    rows: int
    cols: int
    itemsize: int  # bytes per pixel
    n_frames: int | None  # the source's natural length (a file's frames), if it has one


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


def probe_camera(source: str, meta: dict, frame_rate_hz: float) -> FrameGeometry | None:
    """Open a real camera (or camera file) now and read one frame: its geometry, or None for
    the synthetic camera ("synthetic", or "auto" when it falls back), whose frames the
    request sizes.

    A missing camera is therefore a 503 before any job, and the memory budget of
    the acquisition is that camera's frame size (ROI applied), not an assumption;
    "auto" is opened as the job will open it, so a real camera it finds is
    budgeted at its own frame size too.
    """
    if not source.startswith(("opencv:", "pylon", "file:", "auto")):
        return None
    try:
        with warnings.catch_warnings():  # "auto" warns of its fallback: the job says so
            warnings.simplefilter("ignore", RuntimeWarning)
            camera = acquisition.open_camera(source, **camera_options(meta, frame_rate_hz))
        with camera:
            if isinstance(camera, acquisition.SyntheticCamera):
                return None  # "auto" fell back: sized by the request, as "synthetic"
            first = camera.record(1).frames
            natural = camera._default_n_frames()  # the backends' length hook (a file's frames)
    except FileNotFoundError:
        raise InvalidInput(f"source {source!r}: no such camera file") from None
    return FrameGeometry(rows=int(first.shape[1]), cols=int(first.shape[2]),
                         itemsize=int(first.dtype.itemsize),
                         n_frames=None if natural is None else int(natural))


def record_to_spool(camera: acquisition.Camera, n_frames: int | None, spool: FrameSpool,
                    progress=None) -> acquisition.Recording:
    """``camera.record(n_frames)`` with the frames streamed to ``spool`` instead of memory.

    Reads blocks of :data:`BLOCK_FRAMES` through the camera's backend
    interface (``Camera._start_recording``, ``_read_cropped``: what
    ``record`` does for an unarmed camera) and lets the camera assemble the
    metadata from the timestamps and frame ids (``_assemble`` on one-pixel
    stand-ins of the frames). The recording's frames are the spool's, read
    back lazily.
    """
    if not camera.is_open:
        raise RuntimeError("camera is not open; call open() or use it as a context manager")
    total = camera._default_n_frames() if n_frames is None else int(n_frames)
    if total is None:
        raise ValueError(f"`n_frames` is required for source {camera.source!r}")
    camera._pending = None
    camera._start_recording()
    times: list = []
    ids: list = []
    dtype = None
    while len(ids) < total:
        frames, block_times, block_ids = camera._read_cropped(min(BLOCK_FRAMES, total - len(ids)))
        if len(frames) == 0:
            break
        block = np.stack(frames)
        dtype = block.dtype
        spool.append(block)
        times.extend(block_times)
        ids.extend(block_ids)
        if progress is not None:
            progress(len(ids), total)
    if not ids:
        raise ValueError(f"source {camera.source!r} delivered no frames")
    shell = camera._assemble([np.zeros((1, 1), dtype)] * len(ids), times, ids, None, None)
    return acquisition.Recording(spool.frames(), shell.timestamps_s, shell.frame_ids, shell.meta)


def acquire_into_trial(store, trial_id: str, *, source: str = "synthetic",
                       n_frames: int | None = None, frame_rate_hz: float = 20000.0, seed: int = 0,
                       rows: int | None = None, cols: int | None = None, progress=None,
                       require_camera: bool = False) -> dict:
    """Record ``n_frames`` into a trial that has no recording; return its summary.

    ``source="synthetic"`` drops the trial's projectile into its medium from
    its ``free_fall_cm`` (``acquisition.SyntheticCamera``, as
    ``acquisition.synthetic_recording``); any other source goes through
    ``acquisition.open_camera(source)``. With ``require_camera`` (the
    server's ``require_camera`` setting), ``"auto"`` raises
    ``acquisition.CameraUnavailable`` instead of falling back to the
    synthetic camera. Frames go to disk as they come (:func:`record_to_spool`).
    """
    meta = store.read_trial(trial_id)["meta"]
    record = TrialMeta.from_dict(meta)
    if progress is not None:
        progress(0.05)
    blocks = None if progress is None else (
        lambda done, total: progress(0.05 + 0.75 * done / max(total, 1)))
    if source == "synthetic":
        if record.free_fall_cm is None:
            raise InvalidInput("the trial has no `free_fall_cm`; the synthetic camera needs it")
        if record.projectile is None or record.medium is None:
            raise InvalidInput("the trial needs `projectile` and `medium` for the synthetic camera")
        camera = acquisition.SyntheticCamera(
            record.projectile.to_fitting(), record.medium.to_fitting(),
            free_fall_cm=record.free_fall_cm, frame_rate_hz=float(frame_rate_hz), seed=int(seed),
            **{name: int(value) for name, value in (("rows", rows), ("cols", cols))
               if value is not None})
    else:
        camera = acquisition.open_camera(source, **camera_options(meta, frame_rate_hz))
    with FrameSpool(store.data_dir) as spool:
        with camera:
            if require_camera and isinstance(camera, acquisition.SyntheticCamera) and \
                    source != "synthetic":
                raise acquisition.CameraUnavailable(
                    f"no real camera answered for source {source!r} and require_camera forbids"
                    " the synthetic fallback")
            default = 200 if source != "synthetic" else None
            recording = record_to_spool(camera, default if n_frames is None else int(n_frames),
                                        spool, blocks)
        if progress is not None:
            progress(0.8)
        rec_meta = record.camera.fill(recording.meta)
        rec_meta["sample"] = {**record.sample(), **(rec_meta.get("sample") or {})}
        recording = acquisition.Recording(recording.frames, recording.timestamps_s,
                                          recording.frame_ids, rec_meta)
        return store.put_recording(trial_id, recording)
