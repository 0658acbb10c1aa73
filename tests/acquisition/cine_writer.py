"""Test-only writer of Phantom ``.cine`` files, following the published format.

"The Cine File Format" (Vision Research): CINEFILEHEADER (44 bytes),
BITMAPINFOHEADER (40 bytes), SETUP (here the full 7240-byte structure of
software release 702, the layout pims reads), tagged blocks 1002 (TIME64 per
image) and 1003 (exposure per image, 2**-32 s), the image offsets table
(int64 per image) and, per image, AnnotationSize / annotation / ImageSize /
pixels. 8/16-bit rows are stored bottom-up; packed 10/12-bit images top-down.

The tagged block's reserved word is 1 on all blocks but the last: pims reads
it as "another block follows", the format calls it reserved, so both readings
accept these files.
"""

from __future__ import annotations

import struct

import numpy as np

SETUP_SIZE = 7240
FRACTION = 1 << 32

# byte offsets in SETUP (see acquisition/_cine.py)
_SETUP_AT = {
    "frame_rate_16": (0, "H"), "shutter_us_16": (2, "H"), "post_trigger_16": (4, "H"),
    "mark": (140, "2s"), "length": (142, "H"), "serial": (743, "I"),
    "frame_rate": (768, "I"), "post_trigger": (780, "I"), "enable_color": (788, "i"),
    "camera_version": (792, "I"), "firmware_version": (796, "I"),
    "software_version": (800, "I"), "cfa": (808, "I"), "real_bpp": (896, "I"),
    "shutter_ns": (1568, "I"), "description": (1596, "4096s"),
}


def pack_10bit(pixels: np.ndarray) -> bytes:
    """4 pixels -> 5 bytes, most significant bits first."""
    p = np.asarray(pixels, dtype=np.uint16).reshape(-1, 4)
    out = np.empty((p.shape[0], 5), dtype=np.uint8)
    out[:, 0] = p[:, 0] >> 2
    out[:, 1] = ((p[:, 0] & 0x3) << 6) | (p[:, 1] >> 4)
    out[:, 2] = ((p[:, 1] & 0xF) << 4) | (p[:, 2] >> 6)
    out[:, 3] = ((p[:, 2] & 0x3F) << 2) | (p[:, 3] >> 8)
    out[:, 4] = p[:, 3] & 0xFF
    return out.tobytes()


def pack_12bit(pixels: np.ndarray) -> bytes:
    """2 pixels -> 3 bytes, most significant bits first."""
    p = np.asarray(pixels, dtype=np.uint16).reshape(-1, 2)
    out = np.empty((p.shape[0], 3), dtype=np.uint8)
    out[:, 0] = p[:, 0] >> 4
    out[:, 1] = ((p[:, 0] & 0xF) << 4) | (p[:, 1] >> 8)
    out[:, 2] = p[:, 1] & 0xFF
    return out.tobytes()


def write_cine(path, frames, *, frame_rate_hz=10_000, exposure_units=None, stamps=None,
               trigger_time=(1_700_000_000 << 32) | 0x9ABCDEF1, first_image_no=-3, bits=None,
               real_bpp=None, serial=4242, camera_version=2512, annotation=b"",
               time_block=True, exposure_block=True, cfa=0, setup_overrides=None,
               sparse=False):
    """Write `frames` ((n, rows, cols) uint8/uint16, row 0 at top) as a cine file.

    Parameters
    ----------
    exposure_units : int or (n,) ints, optional
        Exposure of each image in 2**-32 s (default 0.4 / frame_rate_hz).
    stamps : (n,) uint64, optional
        TIME64 of each image (default: trigger + (id + 1) / rate, i.e. the
        end of exposure of a frame whose period starts at id / rate).
    bits : {8, 10, 12, 16}, optional
        Storage (default 8 for uint8, 16 for uint16).
    sparse : bool
        Write the pixels of the first and last image only and seek over the
        others (a sparse file: a multi-GB cine costs no disk or time; the
        skipped images read as zeros).

    Returns
    -------
    dict
        What was written: ``stamps``, ``exposures``, ``frame_ids``,
        ``trigger_time``, ``image_offsets``.
    """
    if not hasattr(frames, "shape"):
        frames = np.asarray(frames)
    n, rows, cols = frames.shape  # an ndarray, or any sequence of 2-D frames with a shape
    bits = bits or (8 if frames.dtype == np.uint8 else 16)
    frame_ids = first_image_no + np.arange(n, dtype=np.int64)
    if exposure_units is None:
        exposure_units = int(0.4 / frame_rate_hz * FRACTION)
    exposures = np.broadcast_to(np.asarray(exposure_units, dtype=np.int64), (n,)).copy()
    if stamps is None:
        period = FRACTION // int(frame_rate_hz)
        stamps = np.array([trigger_time + int(i + 1) * period for i in frame_ids], dtype=np.uint64)
    stamps = np.asarray(stamps, dtype=np.uint64)

    setup = bytearray(SETUP_SIZE)
    values = {
        "frame_rate_16": min(int(frame_rate_hz), 65535), "shutter_us_16": 0,
        "post_trigger_16": 0, "mark": b"ST", "length": SETUP_SIZE, "serial": serial,
        "frame_rate": int(frame_rate_hz), "post_trigger": max(0, int(n + first_image_no)),
        "enable_color": 0, "camera_version": camera_version, "firmware_version": 7,
        "software_version": 702, "cfa": cfa, "real_bpp": real_bpp or bits,
        "shutter_ns": int(exposures[0] * 10**9 // FRACTION), "description": b"test cine",
    }
    values.update(setup_overrides or {})
    for name, value in values.items():
        offset, fmt = _SETUP_AT[name]
        struct.pack_into("<" + fmt, setup, offset, value)

    blocks = []
    if time_block:
        blocks.append((1002, stamps.astype("<u8").tobytes()))
    if exposure_block:
        blocks.append((1003, exposures.astype("<u4").tobytes()))
    tagged = b"".join(
        struct.pack("<IHH", 8 + len(data), kind, 1 if k < len(blocks) - 1 else 0) + data
        for k, (kind, data) in enumerate(blocks)
    )

    def encode(frame) -> bytes:
        if bits in (8, 16):
            dtype = np.uint8 if bits == 8 else np.dtype("<u2")
            return np.ascontiguousarray(np.asarray(frame)[::-1]).astype(dtype).tobytes()
        return (pack_10bit if bits == 10 else pack_12bit)(np.asarray(frame))

    compression = {8: 0, 16: 0, 10: 256, 12: 1024}[bits]
    image_bytes = rows * cols * bits // 8

    off_image_header, off_setup = 44, 84
    off_offsets = off_setup + SETUP_SIZE + len(tagged)
    first_image = off_offsets + 8 * n
    annotation_size = 8 + len(annotation)
    record = annotation_size + image_bytes
    offsets = first_image + record * np.arange(n, dtype=np.int64)

    header = struct.pack("<2sHHHiIiIIIIQ", b"CI", 44, 0, 1, first_image_no, n, first_image_no,
                         n, off_image_header, off_setup, off_offsets, trigger_time)
    bitmap = struct.pack("<IiiHHIIiiII", 40, cols, rows, 1, 8 if bits == 8 else 16,
                         compression, image_bytes, 0, 0, 0, 0)
    with open(path, "wb") as handle:
        handle.write(header)
        handle.write(bitmap)
        handle.write(bytes(setup))
        handle.write(tagged)
        handle.write(offsets.astype("<i8").tobytes())
        for index in range(n):  # one image at a time: large files stream
            handle.write(struct.pack("<I", annotation_size) + annotation
                         + struct.pack("<I", image_bytes))
            if sparse and 0 < index < n - 1:
                handle.seek(image_bytes, 1)
            else:
                handle.write(encode(frames[index]))
    return {"stamps": stamps, "exposures": exposures, "frame_ids": frame_ids,
            "trigger_time": trigger_time, "image_offsets": offsets}
