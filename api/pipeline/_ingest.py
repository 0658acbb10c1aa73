"""Recording uploads: streamed to disk with a size limit, parsed, validated.

The body is written chunk by chunk to a hidden temporary file while its size
is counted, so an upload over the limit is refused (413) without ever being
held in memory whole. The file is then read back as an
``acquisition.Recording`` (HDF5 as written by ``Recording.save``; a
multi-page TIFF or an NPY stack with ``frame_interval_s``) and checked.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import tifffile

import acquisition
from api.core import (
    InvalidInput,
    PayloadTooLarge,
    UnsupportedMediaType,
    sample_meta,
    temporary_name,
)

MEDIA_TYPES = ("application/x-hdf5", "image/tiff", "application/x-npy")
MAX_CHUNK = 1 << 20


def media_type(content_type: str | None) -> str:
    """The supported media type of a Content-Type header, else 415."""
    value = (content_type or "").split(";")[0].strip().lower()
    if value not in MEDIA_TYPES:
        raise UnsupportedMediaType(
            f"Content-Type must be one of {', '.join(MEDIA_TYPES)}; got {value or 'none'!r}")
    return value


async def receive_to_file(chunks, directory: Path, limit_bytes: int) -> Path:
    """Write an async iterator of byte chunks to a temporary file, at most ``limit_bytes``."""
    directory.mkdir(parents=True, exist_ok=True)
    path = temporary_name(directory / "upload.bin")
    size = 0
    try:
        with open(path, "wb") as handle:
            async for chunk in chunks:
                size += len(chunk)
                if size > limit_bytes:
                    raise PayloadTooLarge(
                        f"the upload exceeds the limit of {limit_bytes} bytes")
                handle.write(chunk)
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    if size == 0:
        path.unlink(missing_ok=True)
        raise InvalidInput("the request body is empty; send the recording as the raw body")
    return path


def check_frames(frames: np.ndarray) -> np.ndarray:
    """Frames must be an (n >= 2, rows >= 2, cols >= 1) numeric stack, finite."""
    if frames.ndim != 3:
        raise InvalidInput(f"body: `frames` must have shape (n, rows, cols), got {frames.shape}")
    if frames.shape[0] < 2 or frames.shape[1] < 2 or frames.shape[2] < 1:
        raise InvalidInput(
            f"body: `frames` needs n >= 2, rows >= 2, cols >= 1, got shape {frames.shape}")
    if not (np.issubdtype(frames.dtype, np.integer) or np.issubdtype(frames.dtype, np.floating)):
        raise InvalidInput(f"body: `frames` must have an integer or float dtype, got {frames.dtype}")
    if np.issubdtype(frames.dtype, np.floating) and not np.all(np.isfinite(frames)):
        raise InvalidInput("body: `frames` must be finite (no NaN or inf)")
    return frames


def _stack(path: Path, kind: str) -> np.ndarray:
    if kind == "application/x-npy":
        try:
            return np.load(path, allow_pickle=False, mmap_mode="r")
        except (ValueError, OSError, EOFError) as error:
            raise InvalidInput(f"body: not a readable .npy array ({error})") from None

    try:
        with tifffile.TiffFile(path) as tiff:
            series = tiff.series[0]
            if "S" in series.axes:
                raise InvalidInput(f"body: colour TIFF (axes {series.axes!r}); frames must be "
                                   "single-channel pages")
            frames = series.asarray()
    except (ValueError, OSError, KeyError, IndexError, TypeError,
            tifffile.TiffFileError) as error:
        if isinstance(error, InvalidInput):
            raise
        raise InvalidInput(f"body: not a readable TIFF ({error})") from None
    return frames[np.newaxis] if frames.ndim == 2 else frames


def parse_upload(path: Path, kind: str, trial: dict, frame_interval_s: float | None):
    """The uploaded file as a Recording carrying the trial's calibration and sample."""
    meta = trial["meta"]
    camera = meta.get("camera") or {}
    if kind == "application/x-hdf5":
        try:
            recording = acquisition.read_recording(path)
        except (ValueError, OSError, KeyError, TypeError) as error:
            raise InvalidInput(f"body: not a readable impactlab HDF5 recording ({error})") from None
        check_frames(recording.frames)
        rec_meta = dict(recording.meta)
        for key in ("cm_per_px", "stripe_pitch_cm", "frame_rate_hz", "exposure_s"):
            if rec_meta.get(key) is None and camera.get(key) is not None:
                rec_meta[key] = camera[key]
        if not rec_meta.get("sample"):
            rec_meta["sample"] = sample_meta(meta)
        return acquisition.Recording(recording.frames, recording.timestamps_s,
                                     recording.frame_ids, rec_meta)
    if frame_interval_s is None and camera.get("frame_rate_hz"):
        frame_interval_s = 1.0 / float(camera["frame_rate_hz"])
    if frame_interval_s is None:
        raise InvalidInput("query: `frame_interval_s` is required for TIFF and NPY uploads "
                           "(or set camera.frame_rate_hz on the trial)")
    frames = check_frames(np.asarray(_stack(path, kind)))
    n = frames.shape[0]
    rec_meta = {
        "source": f"upload:{kind}",
        "frame_rate_hz": 1.0 / frame_interval_s,
        "exposure_s": camera.get("exposure_s"),
        "bit_depth": int(frames.dtype.itemsize * 8) if np.issubdtype(frames.dtype, np.integer) else None,
        "cm_per_px": camera.get("cm_per_px"),
        "stripe_pitch_cm": camera.get("stripe_pitch_cm"),
        "dropped_frames": 0,
        "timestamp_source": "frame_interval_s",
        "sample": sample_meta(meta),
    }
    return acquisition.Recording(np.ascontiguousarray(frames), np.arange(n) * frame_interval_s,
                                 np.arange(n), rec_meta)


def discard(path: Path) -> None:
    """Remove a temporary upload (no error if it is gone)."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
