"""Phantom (Vision Research) ``.cine`` files: a small reader of the published format.

Why our own reader: pims' ``Cine`` (the well-kept one) turns every time stamp
into ``datetime.fromtimestamp(seconds) + fraction`` floats, so a frame time
relative to the trigger carries the ~0.2 us rounding of a float64 epoch
(1 % of a 20 us frame); it also reads frame by frame through file seeks.
pycine is unmaintained since 2020. The format is simple and documented
("The Cine File Format", Vision Research, SDK release 640 and later), so this
module reads what a recording needs, in integer arithmetic where it matters:

=====================  =====================================================
CINEFILEHEADER (44 B)  "CI", compression, first image number, image count,
                       offsets of the bitmap header, setup and offsets table,
                       TriggerTime (TIME64)
BITMAPINFOHEADER       width, height (> 0: rows stored bottom-up), bits per
                       pixel, biCompression (0, or 256/1024 for packed 10/12-bit)
SETUP                  frame rate, shutter (ns), serial, camera version,
                       firmware/software versions, real bits per pixel, CFA,
                       description; ``Length`` bytes long
tagged blocks          after the setup, up to the offsets table: 1002
                       (TIME64 per image) and 1003 (exposure per image, in
                       2**-32 s); 1001 (TIME64 for every recorded image) is
                       the fallback
image offsets          one int64 per image
each image             AnnotationSize (uint32, includes both size words),
                       annotation bytes, ImageSize (uint32), pixels
=====================  =====================================================

A TIME64 is 32.32 fixed point seconds since 1970-01-01 UTC (fraction in the
low word). Each frame's time is taken from its stamp minus the trigger time
and minus half its exposure, all as integers in units of 2**-33 s, and only
then converted to float seconds (exact for |t| < 2**19 s). Phantom stamps
an image at the end of its exposure (`STAMP_AT_EXPOSURE_END`), so the
subtraction gives the mid-exposure time; pre-trigger frames get t < 0.

Frames are not read at open: 8- and 16-bit images at a constant spacing
(the normal case) are a strided view of a memory map (rows flipped by a
negative stride), so only the pages that are indexed are read; packed
10/12-bit images (and irregular layouts) are a `LazyFrames` stack that
decodes the frames it is asked for. Packed images are stored top-down, as
both pims and pycine (checked against camera files by their authors) read
them. Pixel values are returned as stored: no black/white-level rescaling,
and packed 10-bit (P10) codes, Phantom's companded encoding of 12-bit
samples, are not passed through Vision Research's linearization table
(they are monotonic in intensity, which is what the stripe tracking needs;
``meta["camera"]["packing"]`` says "P10" so a user can linearize).
"""

from __future__ import annotations

import datetime as _dt
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._errors import RecordingFormatError
from ._recording import LazyFrames, Recording

#: True: a Phantom time stamp marks the end of the image's exposure, so the
#: mid-exposure time is the stamp minus half the exposure.
STAMP_AT_EXPOSURE_END = True

_HEADER = struct.Struct("<2sHHHiIiIIIIQ")  # 44 bytes
_BITMAP = struct.Struct("<IiiHHIIiiII")  # 40 bytes
BI_RGB, BI_PACKED_10, BI_PACKED_12 = 0, 256, 1024
TAG_TIME_TOTAL, TAG_TIME_ONLY, TAG_EXPOSURE_ONLY, TAG_RANGE_DATA = 1001, 1002, 1003, 1004

# (name, byte offset in SETUP, struct format): the fields used, with their
# offsets in the published SETUP structure (packed, little-endian); the same
# offsets follow from pims' field list and from pycine's ctypes SETUP.
SETUP_FIELDS = (
    ("frame_rate_16", 0, "H"),
    ("shutter_us_16", 2, "H"),
    ("post_trigger_16", 4, "H"),
    ("mark", 140, "2s"),
    ("length", 142, "H"),
    ("serial", 743, "I"),
    ("frame_rate", 768, "I"),
    ("post_trigger", 780, "I"),
    ("enable_color", 788, "i"),
    ("camera_version", 792, "I"),
    ("firmware_version", 796, "I"),
    ("software_version", 800, "I"),
    ("cfa", 808, "I"),
    ("real_bpp", 896, "I"),
    ("shutter_ns", 1568, "I"),
    ("description", 1596, "4096s"),
)
SETUP_MIN_LENGTH = 144  # through Mark and Length

_FRACTION = 1 << 32


@dataclass(frozen=True)
class _Layout:
    """Where and how the images are stored."""

    rows: int
    cols: int
    bits: int  # 8, 16 (unpacked) or 10, 12 (packed)
    bottom_up: bool
    data_offsets: np.ndarray  # (n,) int64: first pixel byte of each image
    image_bytes: int

    @property
    def dtype(self):
        return np.dtype(np.uint8) if self.bits == 8 else np.dtype("<u2")


def _fail(path, message: str):
    raise RecordingFormatError(f"{os.fspath(path)!r}: {message}")


def _read_setup(buffer, path, offset: int, file_size: int) -> dict:
    if offset + SETUP_MIN_LENGTH > file_size:
        _fail(path, f"truncated: the setup block at byte {offset} ends past the end of the file "
                    f"({file_size} bytes)")
    setup = {}
    mark, length = struct.unpack_from("<2sH", buffer, offset + 140)
    if mark != b"ST":
        _fail(path, f"corrupt setup block: mark {mark!r} at byte {offset + 140}, expected b'ST'")
    if length < SETUP_MIN_LENGTH:
        _fail(path, f"corrupt setup block: Length {length} at byte {offset + 142}")
    if offset + length > file_size:
        _fail(path, f"truncated: the setup block ({length} bytes at byte {offset}) ends past "
                    f"the end of the file ({file_size} bytes)")
    for name, field_offset, fmt in SETUP_FIELDS:
        size = struct.calcsize("<" + fmt)
        if field_offset + size <= length:
            (setup[name],) = struct.unpack_from("<" + fmt, buffer, offset + field_offset)
        else:
            setup[name] = None  # older software: the field is not in this file
    if isinstance(setup["description"], bytes):
        setup["description"] = setup["description"].split(b"\0", 1)[0].decode("latin-1")
    return setup


def _read_tagged_blocks(buffer, path, start: int, stop: int) -> dict:
    """Tagged blocks between the setup and the offsets table, by type."""
    blocks = {}
    position = start
    while position + 8 <= stop:
        size, kind = struct.unpack_from("<IH", buffer, position)
        if size < 8 or position + size > stop:
            _fail(path, f"corrupt tagged block at byte {position}: size {size} runs past the "
                        f"image offsets table at byte {stop}")
        if kind == TAG_RANGE_DATA:  # the format says: stop parsing here
            break
        blocks[kind] = (position + 8, size - 8)
        position += size
    return blocks


def _tag_array(buffer, path, blocks, kind, dtype, count: int | None):
    if kind not in blocks:
        return None
    start, size = blocks[kind]
    itemsize = np.dtype(dtype).itemsize
    if size % itemsize or (count is not None and size // itemsize < count):
        _fail(path, f"corrupt tagged block {kind}: {size} bytes for {count} entries of "
                    f"{itemsize} bytes")
    return np.frombuffer(buffer, dtype=dtype, count=size // itemsize, offset=start)


def _layout(buffer, path, header, bitmap, n: int, file_size: int) -> _Layout:
    _, width, height, _, bit_count, compression, _, _, _, _, _ = bitmap
    if width <= 0 or height == 0:
        _fail(path, f"invalid image size {width} x {height} in the bitmap header")
    rows, cols = abs(height), width
    offsets_at = header["off_image_offsets"]
    if offsets_at + 8 * n > file_size:
        _fail(path, f"truncated: the image offsets table ({n} x 8 bytes at byte {offsets_at}) "
                    f"ends past the end of the file ({file_size} bytes)")
    offsets = np.frombuffer(buffer, dtype="<i8", count=n, offset=offsets_at).astype(np.int64)
    if np.any(offsets < 0) or np.any(offsets + 8 > file_size):
        bad = int(np.flatnonzero((offsets < 0) | (offsets + 8 > file_size))[0])
        _fail(path, f"truncated: image {bad} of {n} starts at byte {int(offsets[bad])}, past the "
                    f"end of the file ({file_size} bytes)")
    word = np.arange(4)
    annotation = np.asarray(buffer[(offsets[:, None] + word).ravel()]).view("<u4").astype(np.int64)
    if np.any(annotation < 8):
        bad = int(np.flatnonzero(annotation < 8)[0])
        _fail(path, f"corrupt annotation block of image {bad}: size {int(annotation[bad])} < 8")
    size_at = offsets + annotation - 4
    if np.any(size_at + 4 > file_size):
        bad = int(np.flatnonzero(size_at + 4 > file_size)[0])
        _fail(path, f"truncated: image {bad} of {n} (annotation at byte {int(offsets[bad])}) "
                    f"ends past the end of the file ({file_size} bytes)")
    image_sizes = np.asarray(buffer[(size_at[:, None] + word).ravel()]).view("<u4")
    image_bytes = int(image_sizes[0])
    if np.any(image_sizes != image_bytes):
        bad = int(np.flatnonzero(image_sizes != image_bytes)[0])
        _fail(path, f"corrupt image {bad}: ImageSize {int(image_sizes[bad])} differs from image "
                    f"0's {image_bytes}")
    if image_bytes * 8 % (rows * cols):
        _fail(path, f"ImageSize {image_bytes} bytes does not hold {rows} x {cols} pixels")
    bits = image_bytes * 8 // (rows * cols)
    expected = {BI_RGB: (8, 16), BI_PACKED_10: (10,), BI_PACKED_12: (12,)}
    if compression not in expected or bits not in expected[compression] or (
            compression == BI_RGB and bits != bit_count):
        _fail(path, f"unsupported pixel layout: biBitCount {bit_count}, biCompression "
                    f"{compression}, {bits} stored bits per pixel (supported: 8 or 16-bit grey, "
                    "packed 10-bit (256) or 12-bit (1024))")
    data_offsets = offsets + annotation
    ends = data_offsets + image_bytes
    if np.any(ends > file_size):
        bad = int(np.flatnonzero(ends > file_size)[0])
        _fail(path, f"truncated: image {bad} of {n} ends at byte {int(ends[bad])} but the file "
                    f"has {file_size} bytes")
    bottom_up = height > 0 and bits in (8, 16)
    return _Layout(rows, cols, bits, bottom_up, data_offsets, image_bytes)


def unpack_10bit(packed: np.ndarray) -> np.ndarray:
    """5 bytes -> 4 pixels, most significant bits first (Phantom packed 10-bit)."""
    b = packed.reshape(-1, 5).astype(np.uint16)
    out = np.empty((b.shape[0], 4), dtype=np.uint16)
    out[:, 0] = (b[:, 0] << 2) | (b[:, 1] >> 6)
    out[:, 1] = ((b[:, 1] & 0x3F) << 4) | (b[:, 2] >> 4)
    out[:, 2] = ((b[:, 2] & 0x0F) << 6) | (b[:, 3] >> 2)
    out[:, 3] = ((b[:, 3] & 0x03) << 8) | b[:, 4]
    return out.reshape(-1)


def unpack_12bit(packed: np.ndarray) -> np.ndarray:
    """3 bytes -> 2 pixels, most significant bits first (Phantom and Photron 12-bit)."""
    b = packed.reshape(-1, 3).astype(np.uint16)
    out = np.empty((b.shape[0], 2), dtype=np.uint16)
    out[:, 0] = (b[:, 0] << 4) | (b[:, 1] >> 4)
    out[:, 1] = ((b[:, 1] & 0x0F) << 8) | b[:, 2]
    return out.reshape(-1)


def _frames(buffer, layout: _Layout):
    n = layout.data_offsets.size
    rows, cols = layout.rows, layout.cols
    spacing = np.diff(layout.data_offsets)
    uniform = n == 1 or bool(np.all(spacing == spacing[0]) and spacing[0] > 0)
    if layout.bits in (8, 16) and uniform:
        itemsize = layout.dtype.itemsize
        step = int(spacing[0]) if n > 1 else layout.image_bytes
        view = np.ndarray((n, rows, cols), dtype=layout.dtype, buffer=buffer,
                          offset=int(layout.data_offsets[0]),
                          strides=(step, cols * itemsize, itemsize))
        view.flags.writeable = False
        return view[:, ::-1] if layout.bottom_up else view

    def read(start: int, stop: int) -> np.ndarray:
        out = np.empty((stop - start, rows, cols), dtype=np.uint16 if layout.bits > 8
                       else np.uint8)
        for k, at in enumerate(layout.data_offsets[start:stop]):
            raw = np.asarray(buffer[int(at):int(at) + layout.image_bytes])
            if layout.bits == 10:
                image = unpack_10bit(raw)
            elif layout.bits == 12:
                image = unpack_12bit(raw)
            else:
                image = raw.view(layout.dtype)
            image = image.reshape(rows, cols)
            out[k] = image[::-1] if layout.bottom_up else image
        return out

    return LazyFrames(read, n, (rows, cols), np.uint16 if layout.bits > 8 else np.uint8)


def time64_to_iso(value: int) -> str:
    """A TIME64 (32.32 s since 1970 UTC) as ISO 8601 UTC with nanoseconds."""
    seconds, fraction = int(value) >> 32, int(value) & (_FRACTION - 1)
    nanoseconds = (fraction * 10**9) >> 32
    moment = _dt.datetime.fromtimestamp(seconds, _dt.timezone.utc)
    return moment.strftime("%Y-%m-%dT%H:%M:%S") + f".{nanoseconds:09d}Z"


def cine_timestamps(stamps: np.ndarray, exposures: np.ndarray, trigger_time: int) -> np.ndarray:
    """Mid-exposure times [s] since the trigger, from TIME64 stamps.

    Parameters
    ----------
    stamps : (n,) ndarray of uint64
        TIME64 of each image (32.32 fixed point s).
    exposures : (n,) ndarray of int
        Exposure of each image in units of 2**-32 s.
    trigger_time : int
        TIME64 of the trigger.

    Returns
    -------
    (n,) ndarray of float, s
        ``stamp - trigger - exposure / 2`` when stamps mark the end of the
        exposure, computed exactly in units of 2**-33 s, then converted.

    Examples
    --------
    >>> trigger = (1_700_000_000 << 32) | 123
    >>> stamps = np.array([trigger + (1 << 32)], dtype=np.uint64)  # 1 s later
    >>> cine_timestamps(stamps, np.array([1 << 22]), trigger).tolist()  # exposure 2**-10 s
    [0.99951171875]
    """
    delta = (np.asarray(stamps, dtype=np.uint64) - np.uint64(trigger_time)).view(np.int64)
    half_units = 2 * delta
    if STAMP_AT_EXPOSURE_END:
        half_units = half_units - np.asarray(exposures, dtype=np.int64)
    else:
        half_units = half_units + np.asarray(exposures, dtype=np.int64)
    return half_units.astype(np.float64) / float(1 << 33)


def read_cine(path) -> Recording:
    """Read a Phantom ``.cine`` file as a `Recording` (frames read lazily).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Recording
        ``frames`` (n, rows, cols) uint8 or uint16, row 0 at the top (a
        read-only memory-mapped view, or `LazyFrames` for packed pixels);
        ``timestamps_s`` mid-exposure [s] with t = 0 at the trigger
        (pre-trigger frames negative); ``frame_ids`` the camera's image
        numbers (0 = trigger frame); ``meta`` with ``frame_rate_hz``,
        ``exposure_s``, ``bit_depth`` (the sensor's real bits per pixel) and
        ``camera`` (make, model, serial, firmware/software versions, trigger
        time, storage bits, packing, per-frame exposures summary).

    Raises
    ------
    FileNotFoundError
        If the path does not exist.
    RecordingFormatError
        For anything that is not a readable grey cine, saying what and where
        (truncated header, offsets table or image; colour or compressed
        data; unsupported bit layout; corrupt tagged block).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such cine file: {str(path)!r}")
    file_size = path.stat().st_size
    if file_size < _HEADER.size:
        _fail(path, f"truncated: {file_size} bytes, shorter than the {_HEADER.size}-byte cine "
                    "file header")
    buffer = np.memmap(path, dtype=np.uint8, mode="r")
    values = _HEADER.unpack_from(buffer, 0)
    names = ("type", "header_size", "compression", "version", "first_movie_image",
             "total_image_count", "first_image_no", "image_count", "off_image_header",
             "off_setup", "off_image_offsets", "trigger_time")
    header = dict(zip(names, values))
    if header["type"] != b"CI":
        _fail(path, f"not a Phantom cine file: starts with {header['type']!r}, expected b'CI'")
    if header["compression"] != 0:
        _fail(path, f"Compression {header['compression']} (colour or JPEG) is not supported; "
                    "only grey uncompressed cine files are")
    n = int(header["image_count"])
    if n == 0:
        _fail(path, "no images (ImageCount is 0)")
    if header["off_image_header"] + _BITMAP.size > file_size:
        _fail(path, f"truncated: the bitmap header at byte {header['off_image_header']} ends "
                    f"past the end of the file ({file_size} bytes)")
    bitmap = _BITMAP.unpack_from(buffer, header["off_image_header"])
    setup = _read_setup(buffer, path, header["off_setup"], file_size)
    if setup["cfa"] or setup["enable_color"]:
        _fail(path, f"colour sensor (CFA {setup['cfa']}) is not supported; only grey cine files")
    layout = _layout(buffer, path, header, bitmap, n, file_size)
    blocks = _read_tagged_blocks(buffer, path, header["off_setup"] + setup["length"],
                                 header["off_image_offsets"])
    notes = []
    rate = setup["frame_rate"] or setup["frame_rate_16"] or None
    shutter_ns = setup["shutter_ns"]
    if shutter_ns is None and setup["shutter_us_16"]:
        shutter_ns = 1000 * setup["shutter_us_16"]
    exposures = _tag_array(buffer, path, blocks, TAG_EXPOSURE_ONLY, "<u4", n)
    if exposures is not None:
        exposures = exposures[:n].astype(np.int64)
    elif shutter_ns:
        exposures = np.full(n, (int(shutter_ns) << 32) // 10**9, dtype=np.int64)
        notes.append("cine: no per-image exposure block; the setup's shutter is used")
    else:
        exposures = np.zeros(n, dtype=np.int64)
        notes.append("cine: no exposure known; timestamps are the image stamps")
    frame_ids = header["first_image_no"] + np.arange(n, dtype=np.int64)
    stamps = _tag_array(buffer, path, blocks, TAG_TIME_ONLY, "<u8", n)
    if stamps is None and TAG_TIME_TOTAL in blocks:
        total = _tag_array(buffer, path, blocks, TAG_TIME_TOTAL, "<u8", None)
        first = header["first_image_no"] - header["first_movie_image"]
        if 0 <= first and first + n <= total.size:
            stamps = total[first:first + n]
    if stamps is not None:
        timestamps = cine_timestamps(stamps[:n], exposures, header["trigger_time"])
        timestamp_source = "camera"
    elif rate:
        timestamps = frame_ids / float(rate)
        timestamp_source = "nominal"
        notes.append("cine: no time-stamp block; timestamps are image number / frame rate")
    else:
        _fail(path, "no time-stamp block and no frame rate in the setup")
    exposure_s = float(np.median(exposures)) / _FRACTION if exposures.any() else None
    camera_version = setup["camera_version"]
    camera = {
        "make": "Vision Research",
        "model": f"Phantom v{camera_version}" if camera_version else "Phantom",
        "camera_version": camera_version,
        "serial": None if setup["serial"] is None else str(setup["serial"]),
        "firmware_version": setup["firmware_version"],
        "software_version": setup["software_version"],
        "frame_rate_hz": float(rate) if rate else None,
        "exposure_s": exposure_s,
        "exposure_min_s": float(exposures.min()) / _FRACTION,
        "exposure_max_s": float(exposures.max()) / _FRACTION,
        "bit_depth": int(setup["real_bpp"] or layout.bits),
        "storage_bits": layout.bits,
        "packed": layout.bits in (10, 12),
        "packing": {10: "P10", 12: "P12L"}.get(layout.bits, "none"),
        "trigger_time": time64_to_iso(header["trigger_time"]),
        "trigger_time64": int(header["trigger_time"]),
        "first_image_no": int(header["first_image_no"]),
        "image_count": n,
        "total_image_count": int(header["total_image_count"]),
        "post_trigger_frames": setup["post_trigger"] or setup["post_trigger_16"],
        "description": setup["description"] or "",
        "timestamp_convention": "mid-exposure = stamp - exposure/2 (stamp at exposure end)"
                                if STAMP_AT_EXPOSURE_END else "mid-exposure = stamp + exposure/2",
    }
    has_trigger = bool(frame_ids[0] <= 0 <= frame_ids[-1])
    meta = {
        "source": f"cine:{os.fspath(path)}",
        "file_kind": "cine",
        "frame_rate_hz": camera["frame_rate_hz"],
        "exposure_s": exposure_s,
        "bit_depth": camera["bit_depth"],
        "timestamp_source": timestamp_source,
        "trigger": {"mode": "camera", "frame_id": 0, "timestamp_s": 0.0,
                    "index": int(np.searchsorted(frame_ids, 0)) if has_trigger else None},
        "camera": camera,
        "notes": notes,
    }
    from ._dropped import detect_dropped_frames

    dropped = detect_dropped_frames(frame_ids, timestamps, frame_rate_hz=camera["frame_rate_hz"])
    meta["dropped_frames"] = dropped.count
    meta["dropped_frame_gaps"] = dropped.to_dict()
    try:
        return Recording(_frames(buffer, layout), timestamps, frame_ids, meta)
    except (TypeError, ValueError) as error:
        _fail(path, f"invalid contents: {error}")
