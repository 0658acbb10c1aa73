"""The Camera protocol: open, configure, arm, trigger, record, close.

Backends subclass `Camera` and implement ``_open``, ``_close`` and
``_read_block``; the base class does ROI cropping, pre-trigger ring
buffering, the motion/software trigger, progress reporting, dropped-frame
detection and the assembly of the `Recording`.
"""

from __future__ import annotations

import abc
import collections
from collections.abc import Callable

import numpy as np

from ._dropped import detect_dropped_frames
from ._errors import TriggerTimeout
from ._recording import Recording
from ._trigger import MotionTrigger

Progress = Callable[[int, int], None]

_BLOCK_FRAMES = 64


def check_positive(name: str, value, *, allow_none: bool = True):
    """Return `value` as float after checking it is finite and > 0."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"`{name}` must be a number, got {type(value).__name__}")
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"`{name}` must be > 0, got {value}")
    return float(value)


def check_count(name: str, value, *, minimum: int = 0, allow_none: bool = True):
    """Return `value` as int after checking it is an integer >= minimum."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"`{name}` must be an integer, got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"`{name}` must be >= {minimum}, got {value}")
    return int(value)


class Camera(abc.ABC):
    """A frame source with the life cycle of a high-speed camera.

    Use as a context manager::

        with open_camera("synthetic", projectile="steel_ball_2p54cm", ...) as camera:
            camera.configure(frame_rate_hz=20_000)
            camera.arm(trigger=MotionTrigger(), pre_trigger_frames=200)
            recording = camera.record(2_000)

    Without `arm`, `record` captures ``n_frames`` frames straight away.
    Armed, frames go through a ring buffer of ``pre_trigger_frames`` until
    the trigger fires (motion detected, or `trigger` called); the recording
    is the buffer plus ``n_frames`` frames from the trigger frame on.
    """

    #: source string, e.g. "synthetic", "opencv:0", "file:/data/run3"
    source: str = "camera"
    #: True when the backend sets `roi` on the device (frames arrive cropped)
    roi_in_hardware: bool = False

    def __init__(self):
        self._is_open = False
        self.frame_rate_hz: float | None = None
        self.exposure_s: float | None = None
        self.roi: tuple[int, int, int, int] | None = None
        self.bit_depth: int | None = None
        self._trigger = None
        self._pre_trigger_frames = 0
        self._timeout_frames = 1_000_000
        self._software_fired = False
        self._pending = None
        self.notes: list[str] = []
        self.extra_meta: dict = {}

    # life cycle -----------------------------------------------------------
    @property
    def is_open(self) -> bool:
        """True between `open` and `close`."""
        return self._is_open

    def open(self) -> "Camera":
        """Connect to the source; raises `CameraUnavailable` if it does not answer."""
        if not self._is_open:
            try:
                self._open()
            except BaseException:
                self._close()  # release whatever the failed open acquired
                raise
            self._is_open = True
        return self

    def close(self) -> None:
        """Release the source (idempotent)."""
        if self._is_open:
            self._close()
            self._is_open = False

    def __enter__(self) -> "Camera":
        return self.open()

    def __exit__(self, *exc_info) -> None:
        self.close()

    def configure(self, *, frame_rate_hz=None, exposure_s=None, roi=None, bit_depth=None):
        """Set acquisition parameters; None leaves a parameter unchanged.

        Parameters
        ----------
        frame_rate_hz : float, Hz
        exposure_s : float, s
            Must not exceed the frame interval.
        roi : (row_start, row_stop, col_start, col_stop) of int
            Region of interest, cropped from every frame.
        bit_depth : {8, 10, 12, 16}
        """
        rate = check_positive("frame_rate_hz", frame_rate_hz)
        exposure = check_positive("exposure_s", exposure_s)
        if roi is not None:
            roi = tuple(roi)
            if len(roi) != 4 or not all(isinstance(v, (int, np.integer)) for v in roi):
                raise TypeError(f"`roi` must be 4 integers (r0, r1, c0, c1), got {roi!r}")
            if not (0 <= roi[0] < roi[1] and 0 <= roi[2] < roi[3]):
                raise ValueError(f"`roi` must satisfy 0 <= r0 < r1 and 0 <= c0 < c1, got {roi}")
            self.roi = tuple(int(v) for v in roi)
        if bit_depth is not None:
            if bit_depth not in (8, 10, 12, 16):
                raise ValueError(f"`bit_depth` must be one of 8, 10, 12, 16, got {bit_depth}")
            self.bit_depth = int(bit_depth)
        if rate is not None:
            self.frame_rate_hz = rate
        if exposure is not None:
            self.exposure_s = exposure
        if self.frame_rate_hz and self.exposure_s and self.exposure_s > 1.0 / self.frame_rate_hz:
            raise ValueError(
                f"`exposure_s` must be <= 1/frame_rate_hz = {1.0 / self.frame_rate_hz:g} s, "
                f"got {self.exposure_s:g}"
            )
        self._configure()

    def arm(self, *, trigger=None, pre_trigger_frames: int = 0, timeout_frames: int = 1_000_000):
        """Prepare the next `record` to wait for a trigger.

        Parameters
        ----------
        trigger : MotionTrigger, "motion", "software" or None
            None records immediately (pre-trigger frames ignored).
        pre_trigger_frames : int
            Size of the ring buffer kept before the trigger frame.
        timeout_frames : int
            Frames to wait for the trigger before raising `TriggerTimeout`.
        """
        if trigger == "motion":
            trigger = MotionTrigger()
        if trigger is not None and trigger != "software" and not isinstance(trigger, MotionTrigger):
            raise TypeError(
                f"`trigger` must be a MotionTrigger, 'motion', 'software' or None, got {trigger!r}"
            )
        self._pre_trigger_frames = check_count("pre_trigger_frames", pre_trigger_frames)
        self._timeout_frames = check_count("timeout_frames", timeout_frames, minimum=1)
        self._trigger = trigger
        self._software_fired = False
        if isinstance(trigger, MotionTrigger):
            trigger.reset()

    def trigger(self) -> None:
        """Software trigger: the next frame read becomes the trigger frame."""
        self._software_fired = True

    # recording ------------------------------------------------------------
    def record(self, n_frames: int | None = None, *, progress: Progress | None = None) -> Recording:
        """Capture frames and return a `Recording`.

        Parameters
        ----------
        n_frames : int, optional
            Frames to deliver (after the trigger, trigger frame included, when
            armed). None: the backend's natural length (all frames of a file,
            the whole drop of the synthetic camera).
        progress : callable(done, total), optional
            Called after each block of frames.

        Raises
        ------
        RuntimeError
            If the camera is not open.
        TriggerTimeout
            If armed and no trigger came within ``timeout_frames``.
        """
        if not self._is_open:
            raise RuntimeError("camera is not open; call open() or use it as a context manager")
        n_frames = check_count("n_frames", n_frames, minimum=1)
        self._pending = None
        self._start_recording()
        total = n_frames if n_frames is not None else self._default_n_frames()
        if total is None:
            raise ValueError(f"`n_frames` is required for source {self.source!r}")
        trigger, self._trigger = self._trigger, None
        frames, times, ids = [], [], []
        trigger_meta = None
        if trigger is not None:
            pre, trigger_meta = self._wait_for_trigger(trigger, progress, total)
            for frame, t, i in pre:
                frames.append(frame)
                times.append(t)
                ids.append(i)
            delivered = 1
        else:
            delivered = 0
        trigger_index = len(frames) - 1 if trigger is not None else None
        while delivered < total:
            block, block_t, block_ids = self._read_cropped(min(_BLOCK_FRAMES, total - delivered))
            if len(block) == 0:
                break
            frames.extend(block)
            times.extend(block_t)
            ids.extend(block_ids)
            delivered += len(block)
            if progress is not None:
                progress(delivered, total)
        if not frames:
            raise ValueError(f"source {self.source!r} delivered no frames")
        return self._assemble(frames, times, ids, trigger_meta, trigger_index)

    def _wait_for_trigger(self, trigger, progress, total):
        ring = collections.deque(maxlen=self._pre_trigger_frames + 1)
        seen = 0
        while seen < self._timeout_frames:
            block, block_t, block_ids = self._read_cropped(_BLOCK_FRAMES)
            if len(block) == 0:
                break
            for frame, t, i in zip(block, block_t, block_ids):
                seen += 1
                ring.append((frame, t, i))
                if trigger == "software":
                    fired = self._software_fired
                else:
                    fired = trigger.update(frame)
                if fired:
                    if progress is not None:
                        progress(1, total)
                    meta = trigger.to_dict() if trigger != "software" else {"mode": "software"}
                    meta.update(frame_id=int(i), timestamp_s=None if t is None else float(t),
                                pre_trigger_frames=self._pre_trigger_frames)
                    self._software_fired = False
                    self._push_back(block, block_t, block_ids, after=i)
                    return list(ring), meta
                if seen >= self._timeout_frames:
                    break
        raise TriggerTimeout(
            f"no trigger within {seen} frames from {self.source!r} "
            f"(timeout_frames={self._timeout_frames})"
        )

    def _push_back(self, block, block_t, block_ids, *, after):
        keep = [k for k, i in enumerate(block_ids) if i > after]
        self._pending = (
            [block[k] for k in keep],
            [block_t[k] for k in keep],
            [block_ids[k] for k in keep],
        )

    def _read_cropped(self, n: int):
        pending = self._pending
        if pending and pending[0]:
            self._pending = tuple(part[n:] for part in pending)
            return tuple(part[:n] for part in pending)
        frames, times, ids = self._read_block(n)
        if self.roi is not None and len(frames) and not self.roi_in_hardware:
            r0, r1, c0, c1 = self.roi
            rows, cols = frames[0].shape[:2]
            if r1 > rows or c1 > cols:
                raise ValueError(f"`roi` {self.roi} exceeds the frame size ({rows}, {cols})")
            frames = [frame[r0:r1, c0:c1] for frame in frames]
        return list(frames), list(times), list(ids)

    def _assemble(self, frames, times, ids, trigger_meta, trigger_index) -> Recording:
        stack = np.stack(frames)
        frame_ids = np.asarray(ids, dtype=np.int64)
        raw_times = [np.nan if t is None else float(t) for t in times]
        timestamps, timestamp_source = self._timestamps(np.asarray(raw_times), frame_ids)
        meta = {
            "source": self.source,
            "frame_rate_hz": self.frame_rate_hz,
            "exposure_s": self.exposure_s,
            "bit_depth": self.bit_depth or _bit_depth_of(stack.dtype),
            "timestamp_source": timestamp_source,
            "roi": list(self.roi) if self.roi else None,
            "notes": list(self.notes),
        }
        if trigger_meta is not None:
            trigger_meta["index"] = int(trigger_index)
            meta["trigger"] = trigger_meta
        dropped = detect_dropped_frames(frame_ids, timestamps, frame_rate_hz=self.frame_rate_hz)
        meta["dropped_frames"] = dropped.count
        meta["dropped_frame_gaps"] = dropped.to_dict()
        meta.update(self._recording_meta(frame_ids, timestamps))
        meta.update(self.extra_meta)
        return Recording(stack, timestamps, frame_ids, meta)

    def _timestamps(self, raw: np.ndarray, frame_ids: np.ndarray):
        """Backend timestamps when present, else frame_id / frame_rate_hz."""
        if raw.size and np.all(np.isfinite(raw)):
            return raw, "camera"
        if not self.frame_rate_hz:
            raise ValueError(
                f"{self.source!r} carries no timestamps: pass `frame_rate_hz` (Hz) to set them"
            )
        return frame_ids / self.frame_rate_hz, "nominal"

    # backend hooks ----------------------------------------------------------
    @abc.abstractmethod
    def _open(self) -> None:
        """Connect; raise CameraUnavailable, FileNotFoundError or ValueError."""

    def _close(self) -> None:
        """Release resources."""

    def _configure(self) -> None:
        """Apply the configured parameters to the device (optional)."""

    def _start_recording(self) -> None:
        """Called at the start of each `record` (optional)."""

    def _default_n_frames(self) -> int | None:
        """Frames recorded when `n_frames` is None (None: must be given)."""
        return None

    @abc.abstractmethod
    def _read_block(self, n: int):
        """Return up to n frames as (list of 2-D arrays, times or None, ids)."""

    def _recording_meta(self, frame_ids: np.ndarray, timestamps_s: np.ndarray) -> dict:
        """Backend-specific meta entries (calibration, sample, truth)."""
        return {}


def _bit_depth_of(dtype) -> int | None:
    dtype = np.dtype(dtype)
    if np.issubdtype(dtype, np.integer):
        return int(dtype.itemsize * 8)
    return None
