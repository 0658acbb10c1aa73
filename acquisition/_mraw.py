"""Photron ``.mraw`` image data with its ``.cih``/``.cihx`` header, through pyMRAW.

pyMRAW (ladisk, GPL-3.0) parses the header (`pyMRAW.get_cih`, both the
text .cih and the XML .cihx) and memory-maps 8- and 16-bit data
(`pyMRAW.load_images`). Its 12-bit path decodes the whole file into memory,
so 12-bit frames are decoded here, a block at a time, from a memory map
(same bit order: two pixels in three bytes, most significant first). It is
an optional dependency (extra ``mraw``): its licence is not our BSD-3 and it
pulls in numba; a missing install raises a ModuleNotFoundError naming the
extra.

An .mraw carries no per-frame time stamps: frame ids are ``Start Frame`` +
0..n-1 (0 = the trigger frame, pre-trigger frames negative) and timestamps
are ``frame_id / Record Rate(fps)`` (``timestamp_source = "nominal"``), so
the trigger frame's mid-exposure is t = 0.
"""

from __future__ import annotations

import os
import warnings
from fractions import Fraction
from pathlib import Path

import numpy as np

from ._cine import unpack_12bit
from ._errors import RecordingFormatError
from ._recording import LazyFrames, Recording

_REQUIRED = ("Total Frame", "Image Width", "Image Height", "Color Bit", "Record Rate(fps)")
_SERIAL_KEYS = ("Serial No", "Serial Number", "Camera ID")


def _pymraw():
    try:
        import pyMRAW
    except ImportError as error:  # optional extra
        raise ModuleNotFoundError(
            "reading Photron .mraw/.cih files needs pyMRAW: pip install 'impactlab[mraw]'"
        ) from error
    return pyMRAW


def mraw_paths(path) -> tuple[Path, Path]:
    """The (.cih or .cihx, .mraw) pair for a path to either of them."""
    path = Path(path)
    if path.suffix.lower() in (".cih", ".cihx"):
        return path, path.with_suffix(".mraw")
    for suffix in (".cih", ".cihx"):
        header = path.with_suffix(suffix)
        if header.is_file():
            return header, path
    return path.with_suffix(".cih"), path


def _seconds(value) -> float | None:
    """A .cih time such as 5e-05, '1/20000' or 20000 (given as 1/s) in seconds."""
    if value is None or value == "":
        return None
    try:
        seconds = float(Fraction(str(value).strip()))
    except (ValueError, ZeroDivisionError):
        return None
    return seconds if seconds > 0 else None


def _fail(path, message: str):
    raise RecordingFormatError(f"{os.fspath(path)!r}: {message}")


def read_mraw(path, *, header=None) -> Recording:
    """Read a Photron .mraw + .cih (or .cihx) pair as a `Recording`.

    Parameters
    ----------
    path : str or os.PathLike
        The .cih/.cihx header or the .mraw data (the other file beside it,
        same name).
    header : str or os.PathLike, optional
        The .cih/.cihx header when it is not beside `path` under the same name
        (then `path` is the .mraw).

    Returns
    -------
    Recording
        ``frames`` (n, rows, cols) uint8 or uint16 (8-, 12- or 16-bit data),
        a read-only memory map (8/16-bit) or `LazyFrames` (12-bit);
        ``frame_ids`` from ``Start Frame``; nominal ``timestamps_s`` with
        t = 0 at the trigger frame; ``meta`` with ``frame_rate_hz``,
        ``exposure_s`` (Shutter Speed), ``bit_depth`` (EffectiveBit Depth)
        and ``camera`` (model, serial, trigger mode, date, the .cih fields).

    Raises
    ------
    FileNotFoundError
        If the header or the data file is missing.
    RecordingFormatError
        For an unreadable header, a missing field, colour data, an
        unsupported bit depth or a data file shorter than the header says.
    ModuleNotFoundError
        Without pyMRAW (``pip install 'impactlab[mraw]'``).
    """
    pymraw = _pymraw()
    header_path, data_path = mraw_paths(path)
    if header is not None:
        header_path, data_path = Path(header), Path(path)
    for required in (header_path, data_path):
        if not required.is_file():
            raise FileNotFoundError(f"no such Photron file: {str(required)!r} (a .mraw needs "
                                    "its .cih or .cihx beside it, same name)")
    try:
        cih = pymraw.get_cih(str(header_path))
    except Exception as error:  # pyMRAW raises bare Exception/KeyError/ExpatError
        _fail(header_path, f"cannot parse the Photron header: {error}")
    missing = [key for key in _REQUIRED if key not in cih]
    if missing:
        _fail(header_path, f"the header lacks {', '.join(repr(k) for k in missing)}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pyMRAW warns on every non-12-bit file
            pymraw.check_exceptions(cih)
    except Exception as error:
        _fail(header_path, f"unsupported Photron file: {error}")
    if str(cih.get("Color Type", "Mono")).strip().lower() not in ("mono", "monochrome"):
        _fail(header_path, f"colour data (Color Type {cih.get('Color Type')!r}) is not supported")
    try:
        n, rows, cols, bits = (int(cih[key]) for key in
                               ("Total Frame", "Image Height", "Image Width", "Color Bit"))
    except (TypeError, ValueError) as error:
        _fail(header_path, f"non-integer frame count, size or bit depth: {error}")
    if n < 1 or rows < 1 or cols < 1:
        _fail(header_path, f"empty recording: {n} frames of {rows} x {cols}")
    if bits not in (8, 12, 16):
        _fail(header_path, f"Color Bit {bits} is not supported (8, 12 or 16)")
    needed = n * rows * cols * bits // 8
    size = data_path.stat().st_size
    if size < needed:
        _fail(data_path, f"truncated: {size} bytes, but {n} frames of {rows} x {cols} at "
                         f"{bits} bits need {needed}")
    if bits in (8, 16):
        frames = pymraw.load_images(str(data_path), rows, cols, n, bit=bits, roll_axis=False)
    else:
        buffer = np.memmap(data_path, dtype=np.uint8, mode="r", shape=(needed,))
        frame_bytes = rows * cols * 3 // 2

        def read(start: int, stop: int) -> np.ndarray:
            raw = np.asarray(buffer[start * frame_bytes:stop * frame_bytes])
            return unpack_12bit(raw).reshape(stop - start, rows, cols)

        frames = LazyFrames(read, n, (rows, cols), np.uint16)
    rate = _seconds(cih["Record Rate(fps)"])
    if rate is None:
        _fail(header_path, f"invalid Record Rate(fps) {cih['Record Rate(fps)']!r}")
    first = int(cih.get("Start Frame", 0) or 0)
    frame_ids = first + np.arange(n, dtype=np.int64)
    timestamps = frame_ids / rate
    exposure_s = _seconds(cih.get("Shutter Speed(s)"))
    if exposure_s is not None and exposure_s > 1.0 / rate:
        exposure_s = None  # e.g. pyMRAW's placeholder "1"
    effective = int(cih.get("EffectiveBit Depth", bits) or bits)
    serial = next((str(cih[k]) for k in _SERIAL_KEYS if cih.get(k) not in (None, "")), None)
    date = " ".join(str(cih[k]) for k in ("Date", "Time") if cih.get(k))
    camera = {
        "make": "Photron",
        "model": str(cih.get("Camera Type", "")) or "Photron",
        "serial": serial,
        "frame_rate_hz": rate,
        "exposure_s": exposure_s,
        "bit_depth": effective,
        "storage_bits": bits,
        "packed": bits == 12,
        "effective_bit_side": cih.get("EffectiveBit Side"),
        "trigger_mode": cih.get("Trigger Mode"),
        "trigger_time": date or None,
        "first_image_no": first,
        "image_count": n,
        "original_total_frames": cih.get("Original Total Frame"),
        "cih": {str(k): (v if isinstance(v, (int, float)) else str(v)) for k, v in cih.items()},
    }
    meta = {
        "source": f"mraw:{os.fspath(header_path)}",
        "file_kind": "mraw",
        "frame_rate_hz": rate,
        "exposure_s": exposure_s,
        "bit_depth": effective,
        "timestamp_source": "nominal",
        "trigger": {"mode": "camera", "frame_id": 0, "timestamp_s": 0.0,
                    "index": (0 - first) if first <= 0 < first + n else None},
        "camera": camera,
        "notes": ["mraw: no per-frame time stamps; timestamps are frame id / Record Rate"],
        "dropped_frames": 0,
    }
    try:
        return Recording(frames, timestamps, frame_ids, meta)
    except (TypeError, ValueError) as error:
        _fail(data_path, f"invalid contents: {error}")
