"""File backend: image sequences, multi-page TIFF, video, HDF5 and camera files."""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import cv2
import h5py
import numpy as np
import tifffile

from ._camera import Camera, check_positive
from ._errors import RecordingFormatError
from ._hdf5 import CAMERA_PATH, CINE_SUFFIXES, MRAW_SUFFIXES, read_recording
from ._opencv import OpenCVCamera, to_mono

IMAGE_SUFFIXES = (".png", ".tif", ".tiff")
TIFF_SUFFIXES = (".tif", ".tiff")
VIDEO_SUFFIXES = (".avi", ".mkv", ".mp4", ".mov", ".m4v", ".mpg", ".mpeg", ".wmv", ".webm")
HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf", ".nxs", ".nx5")


def _natural_key(path: Path):
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", path.name)]


def _read_image(path: Path) -> np.ndarray:
    """One image file as a 2-D array (grey), raising RecordingFormatError if unreadable."""
    try:
        if path.suffix.lower() in TIFF_SUFFIXES:
            image = tifffile.imread(path)
        else:
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except Exception as error:  # tifffile raises many kinds on corrupt data
        raise RecordingFormatError(f"cannot read image {str(path)!r}: {error}") from error
    if image is None or image.size == 0:
        raise RecordingFormatError(f"cannot read image {str(path)!r} (corrupt or not an image)")
    image = np.asarray(image)
    if image.ndim == 3 and path.suffix.lower() in TIFF_SUFFIXES and image.shape[0] == 1:
        image = image[0]
    return to_mono(image)[0]


class FileCamera(Camera):
    """Frames from files, with the same interface as a live camera.

    Parameters
    ----------
    path : str or os.PathLike
        A directory of PNG/TIFF images (natural sort order), a multi-page
        TIFF, a video file (read through OpenCV), or an HDF5 file: an
        impactlab recording, or any file with a 3-D dataset named by `dataset`;
        or a high-speed camera's file: Phantom ``.cine``, Photron
        ``.cih``/``.cihx``/``.mraw`` (read lazily, with the camera's own
        timestamps and metadata).
    frame_rate_hz : float, Hz, optional
        Nominal rate; required when the source carries no timing (images,
        TIFF, generic HDF5 without `timestamps_dataset`).
    dataset : str, optional
        Path of an (n, rows, cols) dataset in a generic HDF5 file.
    timestamps_dataset : str, optional
        Path of an (n,) dataset of timestamps [s] in a generic HDF5 file.
    cm_per_px, stripe_pitch_cm : float, optional
        Calibration (overrides what an impactlab recording stores).
    sample : dict, optional
        ``meta["sample"]`` (overrides what an impactlab recording stores).
    file_format : {"cine", "mraw"}, optional
        Read `path` as this camera format whatever its suffix (the
        ``"cine:<path>"`` and ``"mraw:<path>"`` sources).

    Raises
    ------
    FileNotFoundError
        On open, if the path does not exist.
    RecordingFormatError
        On open or read, for a corrupt or unsupported file.
    """

    def __init__(self, path, *, frame_rate_hz=None, dataset=None, timestamps_dataset=None,
                 cm_per_px=None, stripe_pitch_cm=None, sample: dict | None = None,
                 file_format: str | None = None):
        super().__init__()
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"`path` must be a str or path, got {type(path).__name__}")
        if file_format not in (None, "cine", "mraw"):
            raise ValueError(f"`file_format` must be None, 'cine' or 'mraw', got {file_format!r}")
        self.path = Path(path)
        self.file_format = file_format
        self.source = f"{file_format or 'file'}:{os.fspath(path)}"
        self.frame_rate_hz = check_positive("frame_rate_hz", frame_rate_hz)
        self.cm_per_px = check_positive("cm_per_px", cm_per_px)
        self.stripe_pitch_cm = check_positive("stripe_pitch_cm", stripe_pitch_cm)
        self.dataset = dataset
        self.timestamps_dataset = timestamps_dataset
        self.sample = None if sample is None else dict(sample)
        self.kind = None
        self._position = 0

    # opening --------------------------------------------------------------
    def _open(self) -> None:
        path = self.path
        if not path.exists():
            raise FileNotFoundError(f"no such file or directory: {str(path)!r}")
        self._position = 0
        self._file_meta = {}
        suffix = path.suffix.lower()
        if self.file_format is not None or (path.is_file() and suffix in CINE_SUFFIXES
                                            + MRAW_SUFFIXES):
            self._open_camera_file()
        elif path.is_dir():
            self._open_directory()
        elif path.suffix.lower() in TIFF_SUFFIXES:
            self._open_tiff()
        elif path.suffix.lower() in VIDEO_SUFFIXES:
            self._open_video()
        elif path.suffix.lower() in HDF5_SUFFIXES or h5py.is_hdf5(path):
            self._open_hdf5()
        elif path.suffix.lower() == ".png":
            self.kind, self._files = "images", [path]
        else:
            raise RecordingFormatError(
                f"unsupported file type {path.suffix!r} for {str(path)!r}; expected a directory "
                f"of PNG/TIFF, a TIFF, a video ({', '.join(VIDEO_SUFFIXES)}) or HDF5"
            )

    def _open_directory(self) -> None:
        files = sorted((p for p in self.path.iterdir()
                        if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES), key=_natural_key)
        if not files:
            raise RecordingFormatError(f"no PNG or TIFF images in directory {str(self.path)!r}")
        self.kind, self._files = "images", files

    def _open_tiff(self) -> None:
        try:
            self._tiff = tifffile.TiffFile(self.path)
            n_pages = len(self._tiff.pages)
        except Exception as error:
            raise RecordingFormatError(f"cannot read TIFF {str(self.path)!r}: {error}") from error
        if n_pages == 0:
            raise RecordingFormatError(
                f"cannot read TIFF {str(self.path)!r}: no readable pages (corrupt or empty)"
            )
        self.kind, self._n_pages = "tiff", n_pages

    def _open_video(self) -> None:
        video = OpenCVCamera(self.path, frame_rate_hz=self.frame_rate_hz)
        video.open()
        self.kind, self._video = "video", video
        self.frame_rate_hz = video.frame_rate_hz

    def _open_camera_file(self) -> None:
        if self.file_format == "cine" or (self.file_format is None
                                          and self.path.suffix.lower() in CINE_SUFFIXES):
            from ._cine import read_cine

            recording = read_cine(self.path)
        else:
            from ._mraw import read_mraw

            recording = read_mraw(self.path)
        self.kind, self._recording = "recording", recording
        self._file_meta = recording.meta
        self.frame_rate_hz = self.frame_rate_hz or recording.meta.get("frame_rate_hz")
        self.exposure_s = self.exposure_s or recording.meta.get("exposure_s")

    def _open_hdf5(self) -> None:
        if self.dataset is None:
            try:
                recording = read_recording(self.path)
            except RecordingFormatError as error:
                raise RecordingFormatError(
                    f"{error}; for another layout pass `dataset` (path of an (n, rows, cols) "
                    "dataset)"
                ) from error
            self.kind, self._recording = "recording", recording
            self._file_meta = recording.meta
            self.frame_rate_hz = self.frame_rate_hz or recording.meta.get("frame_rate_hz")
            self.exposure_s = self.exposure_s or recording.meta.get("exposure_s")
            return
        try:
            self._h5 = h5py.File(self.path, "r")
        except OSError as error:
            raise RecordingFormatError(f"{str(self.path)!r} is not a readable HDF5 file") from error
        if self.dataset not in self._h5 or not isinstance(self._h5[self.dataset], h5py.Dataset):
            self._h5.close()
            raise RecordingFormatError(f"no dataset {self.dataset!r} in {str(self.path)!r}")
        data = self._h5[self.dataset]
        if data.ndim not in (2, 3):
            self._h5.close()
            raise RecordingFormatError(
                f"dataset {self.dataset!r} must be (n, rows, cols) or (rows, cols), "
                f"got shape {data.shape}"
            )
        self.kind, self._data = "hdf5", data
        self._times = None
        if self.timestamps_dataset is not None:
            if self.timestamps_dataset not in self._h5:
                raise RecordingFormatError(f"no dataset {self.timestamps_dataset!r} in the file")
            self._times = np.asarray(self._h5[self.timestamps_dataset][()], dtype=float)

    def _close(self) -> None:
        for name in ("_tiff", "_h5"):
            handle = getattr(self, name, None)
            if handle is not None:
                handle.close()
                setattr(self, name, None)
        if getattr(self, "_video", None) is not None:
            self._video.close()
            self._video = None

    # reading ----------------------------------------------------------------
    def _length(self) -> int:
        if self.kind == "images":
            return len(self._files)
        if self.kind == "tiff":
            return self._n_pages
        if self.kind == "recording":
            return len(self._recording)
        if self.kind == "hdf5":
            return 1 if self._data.ndim == 2 else int(self._data.shape[0])
        return self._video._default_n_frames()

    def _default_n_frames(self):
        length = self._length()
        return None if length is None else max(length - self._position, 1)

    def _read_block(self, n: int):
        if self.kind == "video":
            return self._video._read_block(n)
        stop = min(self._position + n, self._length())
        indices = range(self._position, stop)
        self._position = stop
        if self.kind == "images":
            frames = [_read_image(self._files[i]) for i in indices]
            return frames, [None] * len(frames), list(indices)
        if self.kind == "tiff":
            try:
                frames = [to_mono(self._tiff.pages[i].asarray())[0] for i in indices]
            except Exception as error:
                raise RecordingFormatError(f"corrupt TIFF page in {str(self.path)!r}: {error}") from error
            return frames, [None] * len(frames), list(indices)
        if self.kind == "recording":
            rec = self._recording
            block = np.asarray(rec.frames[indices.start:stop])  # lazy frames: one read
            return (list(block), [rec.timestamps_s[i] for i in indices],
                    [int(rec.frame_ids[i]) for i in indices])
        try:
            block = (self._data[()][None] if self._data.ndim == 2
                     else self._data[indices.start:stop])
        except OSError as error:
            raise RecordingFormatError(f"corrupt dataset {self.dataset!r}: {error}") from error
        times = [None] * len(block) if self._times is None else list(self._times[indices.start:stop])
        return list(block), times, list(indices)

    def _timestamps(self, raw, frame_ids):
        if self.kind == "video":
            return self._video._timestamps(raw, frame_ids)
        if raw.size and np.all(np.isfinite(raw)):
            return raw, "file"
        return super()._timestamps(raw, frame_ids)

    def _recording_meta(self, frame_ids, timestamps_s) -> dict:
        meta = {"file_kind": self.kind}
        if self.kind == "video":
            self.notes.extend(n for n in self._video.notes if n not in self.notes)
            meta["notes"] = list(self.notes)
        if self.kind == "recording":
            stored = self._recording.meta
            keep = {k: v for k, v in stored.items() if k not in ("source", "notes", "dropped_frames",
                                                                 "dropped_frame_gaps", "roi",
                                                                 "trigger")}
            meta.update(keep)
            meta["recorded_source"] = stored.get("source")
            if stored.get("trigger") is not None:
                # the file's own trigger (e.g. a camera's trigger frame); its
                # index counts the file's frames, not the ones delivered here
                meta["recorded_trigger"] = stored["trigger"]
            if "truth" in stored:
                meta["truth"] = _slice_truth(stored["truth"], self._recording.frame_ids, frame_ids)
        for name in ("cm_per_px", "stripe_pitch_cm"):
            if getattr(self, name) is not None or name not in meta:
                meta[name] = getattr(self, name)
        if self.sample is not None or "sample" not in meta:
            meta["sample"] = dict(self.sample or {})
        return meta


def _slice_truth(truth: dict, stored_ids: np.ndarray, delivered_ids: np.ndarray) -> dict:
    """Per-frame truth arrays restricted to the delivered frames."""
    positions = np.searchsorted(stored_ids, delivered_ids)
    sliced = {}
    for key, value in truth.items():
        if isinstance(value, np.ndarray) and value.shape[:1] == stored_ids.shape:
            sliced[key] = value[positions]
        else:
            sliced[key] = value
    if "t_s" in sliced and "t_contact_s" in sliced:
        sliced["contact_index"] = int(np.searchsorted(sliced["t_s"], sliced["t_contact_s"]))
    if "t_s" in sliced and "t_stop_s" in sliced:
        sliced["stop_index"] = int(np.searchsorted(sliced["t_s"], sliced["t_stop_s"]))
    return sliced


def file_sha256(path, *, chunk_bytes: int = 1 << 20) -> str:
    """SHA-256 (hex) of a file, read in chunks of `chunk_bytes`."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(chunk_bytes):
            digest.update(block)
    return digest.hexdigest()


def read_camera_file(path, *, file_format: str | None = None, header=None):
    """A high-speed camera's own file as a `Recording`, with its provenance.

    What the service converts an upload with: the frames stay on disk (a
    memory map or `LazyFrames`), so ``write_recording(read_camera_file(p),
    out)`` streams the file into the store's HDF5 64 frames at a time and
    never holds it whole.

    Parameters
    ----------
    path : str or os.PathLike
        A Phantom ``.cine``, or a Photron ``.mraw`` (its ``.cih``/``.cihx``
        beside it under the same name, or given as `header`), or the
        ``.cih``/``.cihx`` itself.
    file_format : {"cine", "mraw"}, optional
        The format when the suffix does not say (e.g. an upload saved
        under a temporary name).
    header : str or os.PathLike, optional
        The Photron header when it is not beside the .mraw.

    Returns
    -------
    Recording
        As `read_cine` / `read_mraw`; ``meta["camera"]`` holds the camera's
        make, model, serial, exposure_s, frame_rate_hz, bit_depth,
        trigger_time, and the provenance: ``source_file`` (file name),
        ``sha256`` (of the image file) and, for Photron, ``header_file``
        and ``header_sha256``.

    Raises
    ------
    ValueError
        If the format is neither given nor implied by the suffix.
    FileNotFoundError
        If a file is missing.
    RecordingFormatError
        For a corrupt or truncated file, naming what is wrong and where.
    """
    from ._cine import read_cine
    from ._mraw import mraw_paths, read_mraw

    path = Path(path)
    suffix = path.suffix.lower()
    if file_format is None:
        file_format = ("cine" if suffix in CINE_SUFFIXES
                       else "mraw" if suffix in MRAW_SUFFIXES or header is not None else None)
    if file_format not in ("cine", "mraw"):
        raise ValueError(f"`file_format` must be 'cine' or 'mraw' (or a .cine/.cih/.cihx/.mraw "
                         f"suffix), got {file_format!r} for {str(path)!r}")
    if file_format == "cine":
        recording = read_cine(path)
        files = {"source_file": path}
    else:
        if header is None:
            header_path, data_path = mraw_paths(path)
        else:
            header_path, data_path = Path(header), path
        recording = read_mraw(data_path, header=header_path)
        files = {"source_file": data_path, "header_file": header_path}
    camera = dict(recording.meta.get("camera") or {})
    for key, file_path in files.items():
        camera[key] = file_path.name
        camera[key.replace("source_file", "sha256").replace("header_file", "header_sha256")] = (
            file_sha256(file_path))
    recording.meta["camera"] = camera
    return recording


__all__ = ["FileCamera", "CAMERA_PATH", "read_camera_file", "file_sha256"]
