"""`open_camera`: a camera from a source string, with the synthetic fallback."""

from __future__ import annotations

import logging
import warnings

from ._camera import Camera
from ._errors import CameraUnavailable
from ._files import FileCamera
from ._opencv import OpenCVCamera
from ._pylon import PylonCamera
from ._synthetic import SyntheticCamera, sample_properties

logger = logging.getLogger("acquisition")

# Options only the synthetic camera understands; real cameras turn the
# projectile/medium/height into meta["sample"] and ignore the rest.
_SCENE_OPTIONS = ("projectile", "medium", "free_fall_cm", "mass_g")
_REAL_OPTIONS = ("frame_rate_hz", "cm_per_px", "stripe_pitch_cm", "sample")
_FILE_OPTIONS = _REAL_OPTIONS + ("dataset", "timestamps_dataset")
_PYLON_OPTIONS = _REAL_OPTIONS + ("exposure_s", "bit_depth", "roi", "trigger_source",
                                  "image_file", "timeout_s")


def _real_camera_options(options: dict, allowed: tuple[str, ...], source: str) -> dict:
    scene = {k: options[k] for k in _SCENE_OPTIONS if options.get(k) is not None}
    real = {k: v for k, v in options.items() if k in allowed and v is not None}
    unknown = sorted(set(options) - set(allowed) - set(_SCENE_OPTIONS))
    if unknown:
        raise TypeError(f"source {source!r} does not take option(s) {', '.join(unknown)}")
    if scene and "sample" not in real:
        real["sample"] = sample_properties(
            scene.get("projectile"), scene.get("medium"),
            free_fall_cm=scene.get("free_fall_cm"), mass_g=scene.get("mass_g"),
        )
    return real


def _synthetic_options(options: dict) -> dict:
    """Synthetic-camera keywords; a real camera's ``sample`` dict gives the scene."""
    options = dict(options)
    sample = options.pop("sample", None) or {}
    for key in ("projectile", "medium", "free_fall_cm"):
        if options.get(key) is None and sample.get(key) is not None:
            options[key] = sample[key]
    return {k: v for k, v in options.items() if v is not None}


def open_camera(source: str = "auto", **options) -> Camera:
    """Open a camera by source string; the camera is returned open.

    Parameters
    ----------
    source : str
        ``"synthetic"``; ``"opencv:<index|path>"`` (cv2.VideoCapture);
        ``"file:<path>"`` (directory of PNG/TIFF, multi-page TIFF, video,
        HDF5, Phantom .cine, Photron .cih/.mraw, chosen by suffix);
        ``"cine:<path>"`` (a Phantom file, whatever its suffix);
        ``"mraw:<path>"`` (a Photron .cih/.cihx or .mraw beside its .cih);
        ``"auto"``: OpenCV device 0 if it opens, otherwise the
        synthetic camera with a warning, a log record and, in every
        recording's meta, ``source="synthetic"`` plus a note and
        ``fallback`` = {"requested": "auto", "reason": ...}.
        ``"pylon"`` / ``"pylon:<serial>"``: a Basler camera through pypylon
        (extra ``pylon``); "auto" tries the first connected pylon camera
        before OpenCV device 0 (see ``devices``).
    **options
        Passed to the backend: `SyntheticCamera` keywords (projectile,
        medium, free_fall_cm, frame_rate_hz, seed, optics fields ...);
        real cameras take frame_rate_hz, cm_per_px, stripe_pitch_cm, sample
        (or projectile/medium/free_fall_cm, turned into ``sample``) and, for
        files, dataset and timestamps_dataset; pylon cameras also
        exposure_s, bit_depth, roi, trigger_source, image_file (emulator)
        and timeout_s (see `PylonCamera`). The synthetic camera takes
        its projectile, medium and free_fall_cm from a ``sample`` dict when
        they are not given. For "auto", ``devices`` is the tuple of real
        cameras to try in order: ``"pylon"`` (the first pylon camera),
        ``"pylon:<serial>"`` or OpenCV indices (default ("pylon", 0)).

    Returns
    -------
    Camera
        Open; use it as a context manager to close it.

    Raises
    ------
    ValueError
        On an unknown source string.
    CameraUnavailable
        For "opencv:<index>" when no device answers.
    FileNotFoundError, RecordingFormatError
        For missing or unreadable files.
    """
    if not isinstance(source, str):
        raise TypeError(f"`source` must be a str, got {type(source).__name__}")
    kind, _, target = source.partition(":")
    kind = kind.strip().lower()
    if kind == "synthetic" and not target:
        return SyntheticCamera(**_synthetic_options(options)).open()
    if kind == "opencv" and target:
        return OpenCVCamera(target, **_real_camera_options(options, _REAL_OPTIONS, source)).open()
    if kind == "file" and target:
        return FileCamera(target, **_real_camera_options(options, _FILE_OPTIONS, source)).open()
    if kind == "pylon":
        return PylonCamera(target or None,
                           **_real_camera_options(options, _PYLON_OPTIONS, source)).open()
    if kind in ("cine", "mraw") and target:
        return FileCamera(target, file_format=kind,
                          **_real_camera_options(options, _REAL_OPTIONS, source)).open()
    if kind == "auto" and not target:
        return _open_auto(options)
    raise ValueError(
        f"unknown camera source {source!r}; use 'auto', 'synthetic', 'opencv:<index|path>', "
        "'file:<path>', 'cine:<path>', 'mraw:<path>', 'pylon' or 'pylon:<serial>'"
    )


def _open_auto(options: dict) -> Camera:
    options = dict(options)
    devices = tuple(options.pop("devices", ("pylon", 0)))
    reasons = []
    real_options = {k: v for k, v in options.items() if k in _REAL_OPTIONS + _SCENE_OPTIONS}
    for index in devices:
        if isinstance(index, str) and index.partition(":")[0] == "pylon":
            try:
                return PylonCamera(index.partition(":")[2] or None,
                                   **_real_camera_options(real_options, _REAL_OPTIONS,
                                                          index)).open()
            except (CameraUnavailable, ValueError) as error:
                # ValueError: the camera refuses a requested setting (e.g. a
                # frame rate beyond its maximum); auto says so and moves on
                reasons.append(str(error))
            continue
        try:
            return OpenCVCamera(index, **_real_camera_options(real_options, _REAL_OPTIONS,
                                                              f"opencv:{index}")).open()
        except CameraUnavailable as error:
            reasons.append(str(error))
    reason = "; ".join(reasons) or "no devices to try"
    message = f"no real camera available ({reason}): falling back to the synthetic camera"
    warnings.warn(message, RuntimeWarning, stacklevel=3)
    logger.warning(message)
    camera = SyntheticCamera(**_synthetic_options(options))
    camera.notes.append("auto: " + message)
    camera.extra_meta["fallback"] = {"requested": "auto", "reason": reason}
    return camera.open()
