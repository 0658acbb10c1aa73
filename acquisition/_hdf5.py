"""Recordings to and from HDF5 in the NeXus-style layout of docs/architecture.md.

::

    /entry                      NXentry: created, software_version, trial_id
    /entry/sample               NXsample: projectile and medium properties
    /entry/instrument           NXinstrument
    /entry/instrument/camera    NXdetector: data (n, rows, cols), timestamps (s),
                                frame_id; attrs source, frame_rate_hz, ...
    /entry/truth                NXcollection (synthetic recordings only)

Frames are stored chunked one frame per chunk, compressed with gzip (level 4)
after the byte-shuffle filter (portable: every HDF5 build reads gzip), or with
lzf (faster, h5py-only) on request. Every dataset carries ``attrs["units"]``.
The full metadata is also kept as JSON attributes (``meta_json``) so the
round trip returns the same plain dict, ``None`` values and lists included.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import tempfile
from importlib import metadata as _metadata
from pathlib import Path

import h5py
import numpy as np

from ._errors import RecordingFormatError
from ._recording import Recording, iter_frame_chunks

CAMERA_PATH = "entry/instrument/camera"
_WRITE_CHUNK_FRAMES = 64
CINE_SUFFIXES = (".cine",)
MRAW_SUFFIXES = (".cih", ".cihx", ".mraw")
# meta["camera"] (camera files: model, serial, ...) -> attributes of
# /entry/instrument/camera, under these names (NXdetector habits)
_CAMERA_FILE_ATTRS = {
    "make": "camera_make",
    "model": "camera_model",
    "serial": "serial_number",
    "trigger_time": "trigger_time",
    "source_file": "source_file",
    "sha256": "source_sha256",
    "storage_bits": "storage_bits",
    "frame_rate_hz": "camera_frame_rate_hz",
    "exposure_s": "camera_exposure_s",
    "bit_depth": "camera_bit_depth",
}
_CAMERA_ATTRS = (
    "source",
    "frame_rate_hz",
    "exposure_s",
    "bit_depth",
    "cm_per_px",
    "stripe_pitch_cm",
    "dropped_frames",
    "timestamp_source",
)
# Longest suffix first.
_SUFFIX_UNITS = (
    ("_cm_s2", "cm/s^2"),
    ("_cm_s", "cm/s"),
    ("_g_cm3", "g/cm^3"),
    ("_cm", "cm"),
    ("_mm", "mm"),
    ("_hz", "Hz"),
    ("_deg", "deg"),
    ("_px", "px"),
    ("_dyn", "dyn"),
    ("_e", "electrons"),
    ("_s", "s"),
    ("_g", "g"),
)
_NAME_UNITS = {"k": "g/s^2", "d1": "cm", "v0": "cm/s", "f0": "dyn", "g": "cm/s^2", "m": "g"}


def units_for(name: str) -> str:
    """The units string implied by a field name (``"1"`` when dimensionless)."""
    if name in _NAME_UNITS:
        return _NAME_UNITS[name]
    for suffix, units in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return units
    return "1"


def _software_version() -> str:
    try:
        return _metadata.version("impactlab")
    except _metadata.PackageNotFoundError:
        return "0+unknown"


def _plain(value):
    """Numpy scalars/arrays (recursively) as plain Python, for the file's attributes.

    Not the JSON rule for clients (``fitting.json_safe``: NaN and inf as
    null): a recording file must give back what was written, so a true
    ``d1 = inf`` stays inf (Python's json reads its ``Infinity`` back).
    """
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def _split_arrays(mapping: dict) -> tuple[dict, dict]:
    """Split a dict into (ndarray entries, everything else)."""
    arrays = {k: v for k, v in mapping.items() if isinstance(v, np.ndarray)}
    rest = {k: v for k, v in mapping.items() if not isinstance(v, np.ndarray)}
    return arrays, rest


def _write_mapping(group: h5py.Group, mapping: dict) -> None:
    """Arrays and numbers as datasets with units, strings as attrs, all as JSON."""
    arrays, rest = _split_arrays(mapping)
    for name, array in arrays.items():
        dataset = group.create_dataset(name, data=array)
        dataset.attrs["units"] = units_for(name)
    for name, value in rest.items():
        if isinstance(value, (bool, np.bool_)):
            group.attrs[name] = bool(value)
        elif isinstance(value, (int, float, np.integer, np.floating)):
            dataset = group.create_dataset(name, data=value)
            dataset.attrs["units"] = units_for(name)
        elif isinstance(value, str):
            group.attrs[name] = value
    group.attrs["meta_json"] = json.dumps(_plain(rest), default=str)


def _read_mapping(group: h5py.Group) -> dict:
    if "meta_json" in group.attrs:
        mapping = json.loads(group.attrs["meta_json"])
    else:
        mapping = {k: _attr_value(v) for k, v in group.attrs.items()}
        for name, item in group.items():
            if isinstance(item, h5py.Dataset) and item.shape == ():
                mapping[name] = item[()].item()
    for name, item in group.items():
        if isinstance(item, h5py.Dataset) and item.shape != ():
            mapping[name] = item[()]
    return mapping


def _attr_value(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _write_file(recording: Recording, handle, compression: str, level: int = 4) -> None:
    meta = recording.meta
    frames = recording.frames
    with h5py.File(handle, "w") as h5:
        entry = h5.create_group("entry")
        entry.attrs["NX_class"] = "NXentry"
        entry.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat()
        entry.attrs["software_version"] = f"impactlab {_software_version()}"
        if meta.get("trial_id") is not None:
            entry.attrs["trial_id"] = str(meta["trial_id"])
        sample = entry.create_group("sample")
        sample.attrs["NX_class"] = "NXsample"
        _write_mapping(sample, dict(meta.get("sample") or {}))
        instrument = entry.create_group("instrument")
        instrument.attrs["NX_class"] = "NXinstrument"
        camera = instrument.create_group("camera")
        camera.attrs["NX_class"] = "NXdetector"
        options = {}
        if frames.size:
            options["chunks"] = (1,) + frames.shape[1:]
            if compression == "gzip":
                options.update(compression="gzip", compression_opts=level, shuffle=True)
            else:
                options.update(compression="lzf", shuffle=True)
        data = camera.create_dataset("data", shape=frames.shape, dtype=frames.dtype, **options)
        # chunk by chunk: a memory-mapped or lazily decoded stack (camera
        # files) is never held in memory whole
        for start, block in iter_frame_chunks(frames, _WRITE_CHUNK_FRAMES):
            data[start:start + len(block)] = block
        data.attrs["units"] = "counts"
        data.attrs["axes"] = "frame_id:row:col"
        timestamps = camera.create_dataset("timestamps", data=recording.timestamps_s)
        timestamps.attrs["units"] = "s"
        timestamps.attrs["long_name"] = "mid-exposure time"
        frame_id = camera.create_dataset("frame_id", data=recording.frame_ids)
        frame_id.attrs["units"] = "1"
        for name in _CAMERA_ATTRS:
            value = _plain(meta.get(name))
            if value is not None:
                camera.attrs[name] = value
        for name, value in _camera_file_attrs(meta.get("camera")).items():
            camera.attrs[name] = value
        camera_meta = {k: v for k, v in meta.items() if k not in ("sample", "truth")}
        camera.attrs["meta_json"] = json.dumps(_plain(camera_meta), default=str)
        if meta.get("truth"):
            truth = entry.create_group("truth")
            truth.attrs["NX_class"] = "NXcollection"
            _write_mapping(truth, dict(meta["truth"]))


def _camera_file_attrs(camera) -> dict:
    """HDF5 attributes for a camera file's metadata (the strings and numbers)."""
    if not isinstance(camera, dict):
        return {}
    attrs = {}
    for key, name in _CAMERA_FILE_ATTRS.items():
        value = _plain(camera.get(key))
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            attrs[name] = value
    return attrs


def write_recording(recording: Recording, path, *, compression: str = "gzip",
                    compression_level: int = 4) -> None:
    """Write a `Recording` to an HDF5 file in the layout of docs/architecture.md.

    Frames are written 64 at a time, so a recording read lazily from a
    camera file (memory-mapped or `LazyFrames`) is converted without being
    loaded whole. A camera file's ``meta["camera"]`` (model, serial,
    trigger time, source file and checksum, ...) is kept in the JSON meta
    and as attributes of ``/entry/instrument/camera`` (camera_model,
    serial_number, trigger_time, source_file, source_sha256, ...).

    Parameters
    ----------
    recording : Recording
    path : str, os.PathLike or binary file-like object
        A path is written atomically (temporary file in the same directory,
        flushed, fsynced, renamed into place).
    compression : {"gzip", "lzf"}
        Frame compression; gzip (shuffled) is readable everywhere.
    compression_level : int
        gzip level, 0-9 (default 4: fast, within a few % of level 9 on noise).

    Raises
    ------
    TypeError
        If `recording` is not a Recording.
    ValueError
        On an unknown `compression`.
    """
    if not isinstance(recording, Recording):
        raise TypeError(f"`recording` must be a Recording, got {type(recording).__name__}")
    if compression not in ("gzip", "lzf"):
        raise ValueError(f"`compression` must be 'gzip' or 'lzf', got {compression!r}")
    if compression_level not in range(10):
        raise ValueError(f"`compression_level` must be an integer 0-9, got {compression_level!r}")
    if not isinstance(path, (str, os.PathLike)):
        _write_file(recording, path, compression, compression_level)
        return
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "r+b") as handle:
            _write_file(recording, handle, compression, compression_level)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, target)
    except BaseException:
        if os.path.exists(tmp_name):
            os.unlink(tmp_name)
        raise


def _open_h5(path) -> h5py.File:
    if isinstance(path, (str, os.PathLike)):
        if not Path(path).is_file():
            raise FileNotFoundError(f"recording file not found: {os.fspath(path)!r}")
    try:
        return h5py.File(path, "r")
    except OSError as error:
        name = os.fspath(path) if isinstance(path, (str, os.PathLike)) else "<file object>"
        raise RecordingFormatError(f"{name!r} is not a readable HDF5 file ({error})") from error


def read_recording(path) -> Recording:
    """Read a `Recording`: HDF5 from `write_recording`, or a camera's own file.

    Parameters
    ----------
    path : str, os.PathLike or binary file-like object
        By suffix: ``.cine`` (Phantom, `acquisition.read_cine`), ``.cih``,
        ``.cihx`` or ``.mraw`` (Photron, `acquisition.read_mraw`); anything
        else is read as HDF5 written by `write_recording` (or
        `Recording.save`).

    Returns
    -------
    Recording
        Frames with their stored dtype (bit-exact), timestamps, frame ids
        and meta (with ``sample`` and, if present, ``truth``). Camera files'
        frames are read lazily (see `read_cine`, `read_mraw`).

    Raises
    ------
    FileNotFoundError
        If the path does not exist.
    RecordingFormatError
        If the file is not HDF5 or lacks ``/entry/instrument/camera/data``,
        or a camera file is corrupt or truncated.
    """
    if isinstance(path, (str, os.PathLike)):
        suffix = Path(path).suffix.lower()
        if suffix in CINE_SUFFIXES:
            from ._cine import read_cine

            return read_cine(path)
        if suffix in MRAW_SUFFIXES:
            from ._mraw import read_mraw

            return read_mraw(path)
    with _open_h5(path) as h5:
        if CAMERA_PATH + "/data" not in h5:
            raise RecordingFormatError(
                f"not an impactlab recording: missing '/{CAMERA_PATH}/data'"
            )
        camera = h5[CAMERA_PATH]
        try:
            frames = camera["data"][()]
            n = frames.shape[0] if frames.ndim else 0
            timestamps = (
                camera["timestamps"][()] if "timestamps" in camera else np.arange(n, dtype=float)
            )
            frame_ids = camera["frame_id"][()] if "frame_id" in camera else np.arange(n)
        except OSError as error:
            raise RecordingFormatError(f"corrupt recording data ({error})") from error
        if "meta_json" in camera.attrs:
            meta = json.loads(camera.attrs["meta_json"])
        else:
            meta = {k: _attr_value(v) for k, v in camera.attrs.items() if k != "NX_class"}
        meta["sample"] = _read_mapping(h5["entry/sample"]) if "entry/sample" in h5 else {}
        if "entry/truth" in h5:
            meta["truth"] = _read_mapping(h5["entry/truth"])
        if "trial_id" in h5["entry"].attrs and "trial_id" not in meta:
            meta["trial_id"] = _attr_value(h5["entry"].attrs["trial_id"])
    for group in (meta.get("sample", {}), meta.get("truth", {})):
        group.pop("NX_class", None)
    try:
        return Recording(frames, timestamps, frame_ids, meta)
    except (TypeError, ValueError) as error:
        raise RecordingFormatError(f"invalid recording contents: {error}") from error
