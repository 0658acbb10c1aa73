"""Cameras, recordings and the synthetic striped-rod camera.

Everything that touches cameras and frame files. Imports ``fitting`` only.

Public API
----------
Recording, read_recording, write_recording
    Frames + timestamps + frame ids + meta; HDF5 in design.md's layout.
Camera, open_camera, SyntheticCamera, OpenCVCamera, FileCamera
    The camera protocol and its backends ("synthetic", "opencv:<index|path>",
    "file:<path>", "auto").
synthetic_recording, Optics, DropScene, sample_properties
    The physics-true synthetic camera and its parts.
MotionTrigger, detect_dropped_frames, DroppedFrames
    Triggering and dropped-frame detection.
CameraUnavailable, RecordingFormatError, TriggerTimeout
    Domain errors.
"""

from ._camera import Camera
from ._dropped import DroppedFrames, detect_dropped_frames
from ._errors import CameraUnavailable, RecordingFormatError, TriggerTimeout
from ._files import FileCamera
from ._hdf5 import read_recording, write_recording
from ._opencv import OpenCVCamera
from ._open import open_camera
from ._optics import Optics
from ._recording import Recording
from ._scene import DropScene
from ._scenes import SCENES, RealisticScene, realistic_scene, realistic_scenes
from ._synthetic import SyntheticCamera, sample_properties, synthetic_recording
from ._trigger import MotionTrigger

__all__ = [
    "Recording",
    "read_recording",
    "write_recording",
    "Camera",
    "open_camera",
    "SyntheticCamera",
    "OpenCVCamera",
    "FileCamera",
    "synthetic_recording",
    "Optics",
    "DropScene",
    "sample_properties",
    "MotionTrigger",
    "detect_dropped_frames",
    "DroppedFrames",
    "CameraUnavailable",
    "RecordingFormatError",
    "TriggerTimeout",
    "SCENES",
    "RealisticScene",
    "realistic_scene",
    "realistic_scenes",
]
