"""Cameras, recordings and the synthetic striped-rod camera.

Everything that touches cameras and frame files. Imports ``fitting`` only.

Public API
----------
Recording, LazyFrames, read_recording, write_recording
    Frames + timestamps + frame ids + meta; HDF5 in the layout of docs/architecture.md
    (written chunk by chunk; LazyFrames: frames decoded from a file on demand).
read_cine, read_mraw, read_camera_file
    High-speed camera files: Phantom .cine (own reader, exact integer
    timestamps), Photron .mraw/.cih (pyMRAW, extra "mraw");
    read_camera_file adds the provenance (file name, sha256) for uploads.
Camera, open_camera, SyntheticCamera, OpenCVCamera, FileCamera, PylonCamera
    The camera protocol and its backends ("synthetic", "opencv:<index|path>",
    "file:<path>", "cine:<path>", "mraw:<path>", "pylon[:<serial>]", "auto").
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
from ._cine import read_cine
from ._files import FileCamera, read_camera_file
from ._hdf5 import read_recording, write_recording
from ._mraw import read_mraw
from ._opencv import OpenCVCamera
from ._open import open_camera
from ._optics import Optics
from ._pylon import PylonCamera
from ._recording import LazyFrames, Recording
from ._scene import DropScene
from ._scenes import SCENES, RealisticScene, realistic_scene, realistic_scenes
from ._synthetic import SyntheticCamera, sample_properties, synthetic_recording
from ._trigger import MotionTrigger

__all__ = [
    "Recording",
    "LazyFrames",
    "read_recording",
    "write_recording",
    "read_cine",
    "read_mraw",
    "read_camera_file",
    "Camera",
    "open_camera",
    "SyntheticCamera",
    "OpenCVCamera",
    "FileCamera",
    "PylonCamera",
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
