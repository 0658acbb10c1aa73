"""Domain errors of the acquisition package."""

from __future__ import annotations


class CameraUnavailable(RuntimeError):
    """No camera answers at the requested source (device missing, busy, closed).

    ``open_camera("auto")`` catches it and falls back to the synthetic camera,
    saying so in a warning and in the recording's metadata.
    """


class RecordingFormatError(ValueError):
    """A recording file exists but cannot be read (corrupt, empty, wrong layout)."""


class TriggerTimeout(RuntimeError):
    """An armed camera saw no trigger within the allowed number of frames."""
