"""OpenCV backend: cv2.VideoCapture on a device index or a video file."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ._camera import Camera, check_positive
from ._errors import CameraUnavailable, RecordingFormatError

# A frame interval from CAP_PROP_POS_MSEC is plausible within this factor of
# the nominal one (when a nominal rate is known).
_PLAUSIBLE_FACTOR = 2.0


def to_mono(frame: np.ndarray) -> tuple[np.ndarray, bool]:
    """A 2-D frame (BGR/BGRA converted to grey); returns (frame, converted)."""
    if frame.ndim == 2:
        return frame, False
    if frame.ndim == 3 and frame.shape[2] == 1:
        return frame[:, :, 0], False
    if frame.ndim == 3 and frame.shape[2] == 2:
        # raw YUYV/UYVY from V4L with CONVERT_RGB off: luma is the byte that
        # varies (chroma of a grey scene stays near 128)
        luma = int(np.argmax([frame[:, :, 0].var(), frame[:, :, 1].var()]))
        return np.ascontiguousarray(frame[:, :, luma]), True
    if frame.ndim == 3 and frame.shape[2] in (3, 4):
        channels = frame[:, :, :3]
        if np.array_equal(channels[:, :, 0], channels[:, :, 1]) and np.array_equal(
            channels[:, :, 0], channels[:, :, 2]
        ):
            return np.ascontiguousarray(channels[:, :, 0]), True
        code = cv2.COLOR_BGRA2GRAY if frame.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        return cv2.cvtColor(frame, code), True
    raise RecordingFormatError(f"unsupported frame shape {frame.shape}")


def plausible_timestamps(times_s: np.ndarray, frame_rate_hz: float | None) -> bool:
    """True when timestamps are finite, strictly increasing and near the nominal rate."""
    times_s = np.asarray(times_s, dtype=float)
    if times_s.size < 2 or not np.all(np.isfinite(times_s)):
        return False
    steps = np.diff(times_s)
    if np.any(steps <= 0):
        return False
    if frame_rate_hz:
        ratio = np.median(steps) * frame_rate_hz
        if not 1.0 / _PLAUSIBLE_FACTOR <= ratio <= _PLAUSIBLE_FACTOR:
            return False
    return True


class OpenCVCamera(Camera):
    """A camera or video file read through cv2.VideoCapture.

    Parameters
    ----------
    target : int or str or os.PathLike
        Device index (e.g. 0) or a video file path.
    frame_rate_hz : float, Hz, optional
        Nominal rate; requested from devices; default: the container's FPS.
    cm_per_px, stripe_pitch_cm : float, optional
        Calibration stored in the recording's meta.
    sample : dict, optional
        ``meta["sample"]`` (see `acquisition.sample_properties`).

    Notes
    -----
    ``CAP_PROP_CONVERT_RGB`` is set to 0 so that mono (and 16-bit) devices
    deliver their raw frames where the backend allows; colour frames are
    converted to grey (noted in the meta). OpenCV's per-frame times
    (``CAP_PROP_POS_MSEC``) are used only when finite, strictly increasing and
    within a factor of 2 of the nominal interval; otherwise the timestamps are
    frame_id / frame_rate_hz. ``meta["timestamp_source"]`` says which
    ("camera" or "nominal").
    """

    def __init__(self, target, *, frame_rate_hz=None, cm_per_px=None, stripe_pitch_cm=None,
                 sample: dict | None = None):
        super().__init__()
        if isinstance(target, bool) or not isinstance(target, (int, np.integer, str, os.PathLike)):
            raise TypeError(f"`target` must be a device index or a path, got {target!r}")
        if isinstance(target, str) and target.strip().isdigit():
            target = int(target)
        self.target = target if isinstance(target, (int, np.integer)) else os.fspath(target)
        self.is_device = isinstance(self.target, (int, np.integer))
        self.source = f"opencv:{self.target}"
        self.frame_rate_hz = check_positive("frame_rate_hz", frame_rate_hz)
        self.cm_per_px = check_positive("cm_per_px", cm_per_px)
        self.stripe_pitch_cm = check_positive("stripe_pitch_cm", stripe_pitch_cm)
        self.sample = dict(sample or {})
        self._capture = None
        self._counter = 0

    def _open(self) -> None:
        if not self.is_device and not Path(self.target).is_file():
            raise FileNotFoundError(f"video file not found: {self.target!r}")
        capture = cv2.VideoCapture(int(self.target) if self.is_device else self.target)
        if not capture.isOpened():
            capture.release()
            if self.is_device:
                raise CameraUnavailable(f"no camera answers at OpenCV index {self.target}")
            raise RecordingFormatError(f"OpenCV cannot decode video file {self.target!r}")
        capture.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        self._capture = capture
        self._counter = 0
        if self.frame_rate_hz is None:
            fps = capture.get(cv2.CAP_PROP_FPS)
            if np.isfinite(fps) and fps > 0:
                self.frame_rate_hz = float(fps)
        self._configure()

    def _close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None

    def _configure(self) -> None:
        if self._capture is None or not self.is_device:
            return
        if self.frame_rate_hz:
            self._capture.set(cv2.CAP_PROP_FPS, self.frame_rate_hz)
        if self.exposure_s:
            # V4L reports exposure in units of 100 us; others vary. Best effort.
            self._capture.set(cv2.CAP_PROP_EXPOSURE, self.exposure_s * 1e4)

    def _default_n_frames(self):
        if self.is_device:
            return None
        count = int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT))
        return count if count > 0 else None

    def _read_block(self, n: int):
        frames, times, ids = [], [], []
        for _ in range(n):
            ok, frame = self._capture.read()
            if not ok or frame is None:
                if self._counter == 0 and not frames:
                    raise RecordingFormatError(f"no frame could be read from {self.source!r}")
                break
            mono, converted = to_mono(frame)
            if converted and "converted colour frames to grey" not in self.notes:
                self.notes.append("converted colour frames to grey")
            frames.append(mono)
            msec = self._capture.get(cv2.CAP_PROP_POS_MSEC)
            times.append(msec / 1000.0 if np.isfinite(msec) else np.nan)
            position = self._capture.get(cv2.CAP_PROP_POS_FRAMES)
            if not self.is_device and np.isfinite(position) and position >= 1:
                ids.append(int(round(position)) - 1)
            else:
                ids.append(self._counter)
            self._counter += 1
        return frames, times, ids

    def _timestamps(self, raw: np.ndarray, frame_ids: np.ndarray):
        if plausible_timestamps(raw, self.frame_rate_hz):
            return raw, "camera"
        if not self.frame_rate_hz:
            raise ValueError(
                f"{self.source!r} gives no usable timestamps and no frame rate: "
                "pass `frame_rate_hz`"
            )
        self.notes.append("OpenCV timestamps unusable (not increasing or implausible): "
                          "nominal frame rate used")
        return frame_ids / self.frame_rate_hz, "nominal"

    def _recording_meta(self, frame_ids, timestamps_s) -> dict:
        backend = None
        if self._capture is not None:
            try:
                backend = self._capture.getBackendName()
            except cv2.error:
                backend = None
        return {
            "cm_per_px": self.cm_per_px,
            "stripe_pitch_cm": self.stripe_pitch_cm,
            "sample": dict(self.sample),
            "opencv_backend": backend,
        }
