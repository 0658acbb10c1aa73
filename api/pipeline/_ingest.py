"""Recording uploads: streamed to disk with a size limit, inspected, parsed, validated.

The body is written chunk by chunk to a hidden temporary file while its size
is counted, so an upload over the limit is refused (413) without ever being
held in memory whole. Before anything is decoded the file is inspected:

- HDF5 must be self-contained: no dataset with external raw storage or a
  virtual layout, no external or soft links, no user block, only the
  contiguous, chunked and compact layouts and the built-in filters. HDF5
  would otherwise read any file the server can access while decoding.
- Every upload's decoded size (the declared shapes times the item sizes of
  every dataset, page or array) must fit the memory budget
  (``max_decoded_bytes``), so a few kilobytes declaring a huge array are
  refused (422) before any allocation.

The file is then read back as an ``acquisition.Recording`` (HDF5 as written
by ``Recording.save``; a multi-page TIFF or an NPY stack with
``frame_interval_s``; a Phantom ``.cine`` or a Photron ``.mraw`` + ``.cih``
in a tar, see ``_camera_upload``) and checked, metadata included. The store writes its
own copy (``TrialStore.put_recording``): nothing of the uploaded file's
layout survives.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import h5py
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

from ._camera_upload import (CAMERA_MEDIA_TYPES, CINE_MEDIA_TYPE, MRAW_MEDIA_TYPE,
                             discard_parts, read_camera_upload)

MEDIA_TYPES = ("application/x-hdf5", "image/tiff", "application/x-npy", *CAMERA_MEDIA_TYPES)
#: the upload's ``format=`` query parameter -> its media type
UPLOAD_FORMATS = {"hdf5": "application/x-hdf5", "tiff": "image/tiff", "npy": "application/x-npy",
                  "cine": CINE_MEDIA_TYPE, "mraw": MRAW_MEDIA_TYPE}
# Content-Types a format= parameter may come with besides its own media type
_GENERIC_TYPES = ("", "application/octet-stream")
_CONTAINER_TYPES = {MRAW_MEDIA_TYPE: ("application/x-tar",)}
MAX_CHUNK = 1 << 20
DEFAULT_MAX_DECODED_BYTES = 4 * 1024**3
MAX_META_DEPTH = 32
# HDF5's own filters (deflate, shuffle, fletcher32, szip, nbit, scaleoffset)
# and lzf (built into h5py): nothing that loads a plugin from disk
_BUILTIN_FILTERS = frozenset({1, 2, 3, 4, 5, 6, 32000})
_LAYOUTS = {h5py.h5d.CONTIGUOUS: "contiguous", h5py.h5d.CHUNKED: "chunked",
            h5py.h5d.COMPACT: "compact"}
# numeric camera metadata: (name, lower bound (exclusive), upper bound)
_NUMERIC_META = {
    "cm_per_px": (0.0, 1e3), "stripe_pitch_cm": (0.0, 1e3), "frame_rate_hz": (0.0, 1e8),
    "exposure_s": (0.0, 10.0),
}
_INTEGER_META = {"bit_depth": (1, 64), "dropped_frames": (0, 10**9)}


def media_type(content_type: str | None, file_format: str | None = None) -> str:
    """The supported media type of an upload, else 415.

    Parameters
    ----------
    content_type : str or None
        The Content-Type header.
    file_format : {"hdf5", "tiff", "npy", "cine", "mraw"}, optional
        The ``format=`` query parameter: it names the type, and the
        Content-Type may then be its media type, absent or
        ``application/octet-stream`` (``application/x-tar`` for mraw).
    """
    value = (content_type or "").split(";")[0].strip().lower()
    if file_format is not None:
        kind = UPLOAD_FORMATS.get(str(file_format).lower())
        if kind is None:
            raise UnsupportedMediaType(
                f"query: `format` must be one of {', '.join(UPLOAD_FORMATS)}; got "
                f"{file_format!r:.40}")
        if value != kind and value not in _GENERIC_TYPES + _CONTAINER_TYPES.get(kind, ()):
            raise UnsupportedMediaType(
                f"Content-Type {value!r} contradicts format={file_format}; send {kind}, "
                "application/octet-stream or none")
        return kind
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


def _gib(nbytes: int) -> str:
    return f"{nbytes / 1024**3:.3g} GiB"


def check_decoded_bytes(nbytes: int, what: str, max_decoded_bytes: int) -> int:
    """``nbytes`` if it fits the memory budget, else :class:`InvalidInput` naming the limit.

    Parameters
    ----------
    nbytes : int
        Bytes the decoded data would take (declared shape x item size) [bytes].
    what : str
        What would be decoded, for the message ("body: the recording", ...).
    max_decoded_bytes : int
        The server's ``max_decoded_bytes`` setting [bytes].
    """
    if nbytes > max_decoded_bytes:
        raise InvalidInput(
            f"{what} would take {nbytes} bytes ({_gib(nbytes)}) in memory, over this server's "
            f"memory budget max_decoded_bytes = {max_decoded_bytes} bytes "
            f"({_gib(max_decoded_bytes)}; IMPACTLAB_MAX_DECODED_BYTES)")
    return nbytes


def _dataset_problem(name: str, dataset: h5py.Dataset) -> str | None:
    """Why a dataset may make HDF5 read outside the file (None if it cannot)."""
    dcpl = dataset.id.get_create_plist()
    layout = dcpl.get_layout()
    if layout == h5py.h5d.VIRTUAL:
        return f"dataset {name!r} is virtual (its data lives in other files)"
    if dcpl.get_external_count() > 0:
        return f"dataset {name!r} has external raw storage (its data lives in other files)"
    if layout not in _LAYOUTS:
        return f"dataset {name!r} has an unsupported storage layout ({layout})"
    for index in range(dcpl.get_nfilters()):
        code = dcpl.get_filter(index)[0]
        if code not in _BUILTIN_FILTERS:
            return f"dataset {name!r} uses filter {code}, not one of HDF5's built-in filters"
    return None


def inspect_hdf5(path: Path, max_decoded_bytes: int, *, max_objects: int = 10000) -> int:
    """Check that an HDF5 file is self-contained and fits the memory budget.

    Walks every link without following it: external and soft links, virtual
    datasets, datasets with external raw storage, unknown layouts or filters
    and a user block are refused (:class:`InvalidInput`), as is a file whose
    datasets would decode to more than ``max_decoded_bytes``. Nothing is
    decoded. Returns the declared size of all datasets [bytes].
    """
    try:
        handle = h5py.File(path, "r", locking=False)
    except OSError:
        raise InvalidInput("body: not a readable impactlab HDF5 recording (not an HDF5 "
                           "file)") from None
    total = 0
    with handle:
        if handle.userblock_size != 0:
            raise InvalidInput(f"body: the HDF5 file has a user block ({handle.userblock_size} "
                               "bytes); upload a plain HDF5 recording")
        seen: set = set()
        pending: list[tuple[str, h5py.Group]] = [("", handle)]
        while pending:  # names relative to the root ("entry/sample"), as in the layout
            prefix, group = pending.pop()
            for name in group:
                full = f"{prefix}/{name}" if prefix else name
                link = group.get(name, getlink=True)
                if isinstance(link, h5py.ExternalLink):
                    raise InvalidInput(f"body: {full!r} is an external link (to another file); "
                                       "an uploaded recording must be self-contained")
                if isinstance(link, h5py.SoftLink):
                    raise InvalidInput(f"body: {full!r} is a soft link; an uploaded recording "
                                       "holds its groups and datasets directly")
                try:
                    item = group[name]
                except (KeyError, OSError, RuntimeError):
                    raise InvalidInput(f"body: {full!r} cannot be read") from None
                address = h5py.h5o.get_info(item.id).addr
                if address in seen:
                    continue
                seen.add(address)
                if len(seen) > max_objects:
                    raise InvalidInput(f"body: the HDF5 file holds more than {max_objects} "
                                       "objects")
                if isinstance(item, h5py.Group):
                    pending.append((full, item))
                elif isinstance(item, h5py.Dataset):
                    problem = _dataset_problem(full, item)
                    if problem is not None:
                        raise InvalidInput(f"body: {problem}; an uploaded recording must be "
                                           "self-contained")
                    total += math.prod(item.shape or ()) * item.dtype.itemsize
        data = handle.get("entry/instrument/camera/data")
        if isinstance(data, h5py.Dataset) and data.dtype.kind not in "iuf":
            raise InvalidInput(f"body: `frames` must have an integer or float dtype, got "
                               f"{data.dtype}")
    check_decoded_bytes(total, "body: the HDF5 recording", max_decoded_bytes)
    return total


def _npy_frames(path: Path, max_decoded_bytes: int) -> np.ndarray:
    try:
        with open(path, "rb") as handle:
            version = np.lib.format.read_magic(handle)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read_header(handle)
    except (ValueError, OSError, EOFError, SyntaxError):
        raise InvalidInput("body: not a readable .npy array") from None
    if dtype.hasobject:
        raise InvalidInput("body: an .npy array of Python objects is not accepted")
    check_decoded_bytes(math.prod(shape) * dtype.itemsize, "body: the .npy array",
                        max_decoded_bytes)
    try:
        return np.load(path, allow_pickle=False, mmap_mode="r")
    except (ValueError, OSError, EOFError):
        raise InvalidInput("body: not a readable .npy array (truncated or malformed)") from None


def _tiff_frames(path: Path, max_decoded_bytes: int) -> np.ndarray:
    """The pages of a TIFF as one (n, rows, cols) stack (this file only, budget first)."""
    try:  # pages, not series: an OME or MicroManager series may name other files
        with tifffile.TiffFile(path, _multifile=False) as tiff:
            pages = list(tiff.pages)
            if not pages:
                raise InvalidInput("body: the TIFF has no pages")
            first = pages[0]
            for page in pages:
                if getattr(page, "samplesperpixel", 1) != 1:
                    raise InvalidInput(f"body: colour TIFF (axes {page.axes!r}); frames must be "
                                       "single-channel pages")
                if page.shape != first.shape or page.dtype != first.dtype:
                    raise InvalidInput(
                        f"body: TIFF pages differ in shape or dtype ({first.shape} {first.dtype} "
                        f"vs {page.shape} {page.dtype}); frames must be alike")
            if first.dtype is None or len(first.shape) != 2:
                raise InvalidInput(f"body: TIFF pages must be 2-d images, got shape {first.shape}")
            check_decoded_bytes(len(pages) * math.prod(first.shape) * first.dtype.itemsize,
                                "body: the TIFF stack", max_decoded_bytes)
            frames = np.empty((len(pages), *first.shape), dtype=first.dtype)
            for index, page in enumerate(pages):
                frames[index] = page.asarray()
    except InvalidInput:
        raise
    except (ValueError, OSError, KeyError, IndexError, TypeError, MemoryError,
            tifffile.TiffFileError):
        raise InvalidInput("body: not a readable TIFF") from None
    return frames


def _depth(value: object, limit: int) -> int:
    """Nesting depth of a JSON-like value (stops counting past ``limit``)."""
    deepest, pending = 0, [(value, 1)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        deepest = max(deepest, depth)
        if deepest > limit:
            return deepest
        pending.extend((child, depth + 1) for child in children)
    return deepest


def check_recording_meta(meta: dict) -> dict:
    """A recording's metadata if it is plain, shallow JSON with sane calibration numbers.

    The numeric camera fields (cm_per_px, stripe_pitch_cm, frame_rate_hz,
    exposure_s, bit_depth, dropped_frames) must be finite numbers in range
    or absent; the whole must be JSON no deeper than ``MAX_META_DEPTH``.
    """
    if not isinstance(meta, dict):
        raise InvalidInput("body: the recording's metadata must be a JSON object")
    if _depth(meta, MAX_META_DEPTH) > MAX_META_DEPTH:
        raise InvalidInput(f"body: the recording's metadata is nested deeper than "
                           f"{MAX_META_DEPTH} levels")
    for name, (low, high) in _NUMERIC_META.items():
        value = meta.get(name)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise InvalidInput(f"body: metadata `{name}` must be a number, got {value!r:.80}")
        if not (math.isfinite(value) and low < value <= high):
            raise InvalidInput(f"body: metadata `{name}` must be > {low} and <= {high}, "
                               f"got {value!r}")
    for name, (low, high) in _INTEGER_META.items():
        value = meta.get(name)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
                low <= value <= high):
            raise InvalidInput(f"body: metadata `{name}` must be an integer from {low} to "
                               f"{high}, got {value!r:.80}")
    try:
        json.dumps(meta, allow_nan=True, default=str)
    except (ValueError, TypeError, RecursionError):
        raise InvalidInput("body: the recording's metadata is not plain JSON") from None
    return meta


def _camera_recording(path: Path, kind: str, camera: dict, meta: dict, filename: str | None,
                      max_decoded_bytes: int):
    """A .cine or .mraw upload: its own timing and camera metadata, the trial's calibration."""
    recording = read_camera_upload(path, kind, filename=filename)
    frames = recording.frames
    check_decoded_bytes(math.prod(frames.shape) * frames.dtype.itemsize,
                        f"body: the camera file {recording.meta['camera']['source_file']!r}",
                        max_decoded_bytes)
    check_frames(frames)
    rec_meta = check_recording_meta(dict(recording.meta))
    for key in ("cm_per_px", "stripe_pitch_cm", "frame_rate_hz", "exposure_s"):
        if rec_meta.get(key) is None and camera.get(key) is not None:
            rec_meta[key] = camera[key]
    rec_meta["sample"] = sample_meta(meta)
    return acquisition.Recording(frames, recording.timestamps_s, recording.frame_ids, rec_meta)


def parse_upload(path: Path, kind: str, trial: dict, frame_interval_s: float | None, *,
                 max_decoded_bytes: int = DEFAULT_MAX_DECODED_BYTES,
                 filename: str | None = None):
    """The uploaded file as a Recording carrying the trial's calibration and sample.

    Parameters
    ----------
    path : Path
        The received upload (a temporary file).
    kind : str
        One of ``MEDIA_TYPES``.
    trial : dict
        The trial (``TrialStore.read_trial``): its camera calibration and
        sample fill what the file lacks.
    frame_interval_s : float or None
        Frame interval of TIFF and NPY uploads [s].
    max_decoded_bytes : int
        Memory budget: the declared size of everything decoded [bytes].
    filename : str, optional
        The client's name of a .cine upload (kept as the camera's
        ``source_file``).

    Raises
    ------
    InvalidInput
        Unreadable or not self-contained file, over the budget, bad frames or
        metadata.
    UnsupportedMediaType
        A Photron upload on a server without pyMRAW.
    """
    meta = trial["meta"]
    camera = meta.get("camera") or {}
    if kind in CAMERA_MEDIA_TYPES:
        return _camera_recording(path, kind, camera, meta, filename, max_decoded_bytes)
    if kind == "application/x-hdf5":
        inspect_hdf5(path, max_decoded_bytes)
        try:
            recording = acquisition.read_recording(path)
        except RecursionError:
            raise InvalidInput("body: the recording's metadata is nested too deeply") from None
        except (ValueError, OSError, KeyError, TypeError, MemoryError):
            raise InvalidInput("body: not a readable impactlab HDF5 recording (it needs "
                               "/entry/instrument/camera/data as written by "
                               "Recording.save)") from None
        check_frames(recording.frames)
        rec_meta = check_recording_meta(dict(recording.meta))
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
    if kind == "application/x-npy":
        frames = check_frames(_npy_frames(path, max_decoded_bytes))
    else:
        frames = check_frames(_tiff_frames(path, max_decoded_bytes))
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
    """Remove a temporary upload and what was unpacked from it (no error if it is gone)."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    discard_parts(path)
