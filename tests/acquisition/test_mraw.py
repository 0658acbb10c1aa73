"""Photron .mraw/.cih through pyMRAW: files written by pyMRAW's own writer."""

from __future__ import annotations

import warnings

import numpy as np
import pyMRAW
import pytest

import acquisition
from acquisition import (LazyFrames, RecordingFormatError, read_camera_file, read_mraw,
                         read_recording)

from .cine_writer import pack_12bit

INFO = {"Record Rate(fps)": 20000, "Shutter Speed(s)": "1/50000", "Start Frame": -4,
        "Camera Type": "FASTCAM SA-Z type 2100K-M-64GB", "Trigger Mode": "Start",
        "Date": "2026/12/15", "Time": "01:02:03"}


def _write(tmp_path, frames, bits, info=INFO):
    """pyMRAW's writer; 12-bit: its .cih with Color Bit 12 and the packed data."""
    if bits == 12:
        mraw, cih = pyMRAW.save_mraw(frames.astype(np.uint16), str(tmp_path / "drop.cih"),
                                     bit_depth=16, info_dict={**info, "Color Bit": 12,
                                                              "EffectiveBit Depth": 12})
        with open(mraw, "wb") as handle:
            handle.write(pack_12bit(frames.ravel()))
    else:
        mraw, cih = pyMRAW.save_mraw(frames, str(tmp_path / "drop.cih"), bit_depth=bits,
                                     info_dict=info)
    return mraw, cih


@pytest.mark.parametrize("bits", [8, 12, 16])
def test_frames_bit_exact_against_pymraw(tmp_path, rng, bits):
    high = 4096 if bits == 12 else 1 << bits
    frames = rng.integers(0, high, size=(9, 20, 12)).astype(np.uint8 if bits == 8 else np.uint16)
    mraw, cih = _write(tmp_path, frames, bits)
    recording = read_mraw(cih)
    np.testing.assert_array_equal(np.asarray(recording.frames), frames)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pyMRAW warns "Not 12bit image!" on 8-bit files
        theirs, _ = pyMRAW.load_video(cih)
    np.testing.assert_array_equal(np.asarray(recording.frames), theirs)
    assert isinstance(recording.frames, LazyFrames) == (bits == 12)
    np.testing.assert_array_equal(recording.frame_ids, np.arange(9) - 4)
    np.testing.assert_allclose(recording.timestamps_s, (np.arange(9) - 4) / 20000.0)
    meta = recording.meta
    assert meta["frame_rate_hz"] == 20000.0
    assert meta["exposure_s"] == pytest.approx(2e-5, rel=1e-12)
    assert meta["camera"]["model"] == "FASTCAM SA-Z type 2100K-M-64GB"
    assert meta["camera"]["trigger_mode"] == "Start"
    assert meta["trigger"]["index"] == 4  # frame 0 is the trigger frame
    assert meta["timestamp_source"] == "nominal"


def test_entry_points(tmp_path, rng):
    frames = rng.integers(0, 256, size=(5, 16, 8)).astype(np.uint8)
    mraw, cih = _write(tmp_path, frames, 8)
    for path in (cih, mraw):
        np.testing.assert_array_equal(np.asarray(read_recording(path).frames), frames)
    for source in (f"mraw:{cih}", f"file:{mraw}"):
        with acquisition.open_camera(source) as camera:
            np.testing.assert_array_equal(camera.record().frames, frames)
    recording = read_camera_file(mraw)
    assert recording.meta["camera"]["source_file"] == "drop.mraw"
    assert recording.meta["camera"]["header_file"] == "drop.cih"
    assert len(recording.meta["camera"]["header_sha256"]) == 64
    acquisition.write_recording(recording, tmp_path / "out.h5")
    back = read_recording(tmp_path / "out.h5")
    np.testing.assert_array_equal(back.frames, frames)
    assert back.meta["camera"]["sha256"] == recording.meta["camera"]["sha256"]


def test_bad_files(tmp_path, rng):
    frames = rng.integers(0, 256, size=(5, 16, 8)).astype(np.uint8)
    mraw, cih = _write(tmp_path, frames, 8)
    data = open(mraw, "rb").read()
    with open(mraw, "wb") as handle:
        handle.write(data[:-10])
    with pytest.raises(RecordingFormatError, match="truncated: 630 bytes, but 5 frames of 16 x 8"):
        read_mraw(cih)
    text = open(cih).read().replace("Total Frame : 5\n", "")
    with open(cih, "w") as handle:
        handle.write(text)
    with pytest.raises(RecordingFormatError, match="lacks 'Total Frame'"):
        read_mraw(cih)
    with pytest.raises(FileNotFoundError, match="needs its .cih"):
        read_mraw(tmp_path / "nothing.mraw")


def test_header_under_another_name_and_format_errors(tmp_path, rng):
    frames = rng.integers(0, 65536, size=(4, 8, 8)).astype(np.uint16)
    mraw, cih = _write(tmp_path, frames, 16)
    renamed = tmp_path / "upload-header.cih"
    (tmp_path / "drop.cih").rename(renamed)
    recording = read_camera_file(mraw, header=renamed)
    np.testing.assert_array_equal(np.asarray(recording.frames), frames)
    assert recording.meta["camera"]["header_file"] == "upload-header.cih"
    with pytest.raises(ValueError, match="`file_format` must be 'cine' or 'mraw'"):
        read_camera_file(tmp_path / "upload.bin")
    text = renamed.read_text()
    renamed.write_text(text.replace("Color Type : Mono", "Color Type : Color"))
    with pytest.raises(RecordingFormatError, match="colour data"):
        read_mraw(mraw, header=renamed)
    renamed.write_text(text.replace("Color Bit : 16", "Color Bit : 10"))
    with pytest.raises(RecordingFormatError, match="unsupported Photron file"):
        read_mraw(mraw, header=renamed)
    renamed.write_text(text.replace("Record Rate(fps) : 20000", "Record Rate(fps) : fast"))
    with pytest.raises(RecordingFormatError, match="invalid Record Rate"):
        read_mraw(mraw, header=renamed)
