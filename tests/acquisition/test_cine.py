"""Phantom .cine reader: bit-exact frames, exact timestamps, pims on the same bytes, errors."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pims
import pytest

import acquisition
from acquisition import LazyFrames, RecordingFormatError, read_cine, read_recording

from .cine_writer import FRACTION, write_cine

# a trigger at a 2023 epoch with an odd fraction: a float64 epoch in seconds
# has a resolution of 2**-22 s ~ 0.24 us there
TRIGGER = (1_700_000_123 << 32) | 0x9ABCDEF1


def _frames(rng, bits, n=7, shape=(24, 10)):
    high = 1 << bits
    dtype = np.uint8 if bits == 8 else np.uint16
    return rng.integers(0, high, size=(n,) + shape).astype(dtype)


def _expected_times(written) -> list[Fraction]:
    """Mid-exposure times since the trigger, in exact rational seconds."""
    return [Fraction(int(stamp) - written["trigger_time"], FRACTION)
            - Fraction(int(exposure), 2 * FRACTION)
            for stamp, exposure in zip(written["stamps"], written["exposures"])]


@pytest.mark.parametrize("bits", [8, 10, 12, 16])
def test_frames_bit_exact_and_agree_with_pims(tmp_path, rng, bits):
    frames = _frames(rng, bits)
    path = tmp_path / f"drop{bits}.cine"
    write_cine(path, frames, bits=bits, trigger_time=TRIGGER, real_bpp=bits,
               annotation=b"\x01\x02\x03\x04" * 3)
    recording = read_cine(path)
    np.testing.assert_array_equal(np.asarray(recording.frames), frames)
    assert recording.frames.dtype == frames.dtype
    assert recording.meta["bit_depth"] == bits
    with pims.Cine(str(path)) as reference:
        theirs = np.stack([np.asarray(reference[i]) for i in range(len(reference))])
        np.testing.assert_array_equal(theirs, frames)
        # pims stamps are end-of-exposure float seconds since the trigger
        pims_t = np.array([reference.get_time_to_trigger(i) for i in range(len(reference))])
    exposures = np.asarray(recording.meta["camera"]["exposure_s"])
    np.testing.assert_allclose(recording.timestamps_s + exposures / 2, pims_t, atol=1e-6)


def test_timestamps_exact_mid_exposure_from_integer_arithmetic(tmp_path, rng):
    frames = _frames(rng, 16, n=6)
    # irregular stamps and per-frame exposures, one frame late (a clock glitch)
    period = FRACTION // 20_000
    ids = -2 + np.arange(6)
    stamps = np.array([TRIGGER + (int(i) + 1) * period + (7 if i == 2 else 0) for i in ids],
                      dtype=np.uint64)
    exposures = np.array([40_000, 40_001, 39_999, 80_000, 12_345, 1], dtype=np.int64)
    written = write_cine(tmp_path / "t.cine", frames, frame_rate_hz=20_000, stamps=stamps,
                         exposure_units=exposures, trigger_time=TRIGGER, first_image_no=-2)
    recording = read_cine(tmp_path / "t.cine")
    np.testing.assert_array_equal(recording.frame_ids, ids)
    expected = _expected_times(written)
    errors = [abs(Fraction(float(t)) - e) for t, e in zip(recording.timestamps_s, expected)]
    assert max(errors) < Fraction(1, 10**12)  # exact up to float64 rounding of t
    assert recording.timestamps_s[0] < 0 < recording.timestamps_s[-1]  # pre-trigger negative
    assert recording.meta["timestamp_source"] == "camera"
    # the naive route (float epoch seconds) misses the exact answer by > 1e-8 s
    naive = [float(int(s) / FRACTION) - float(TRIGGER / FRACTION) - float(int(x) / FRACTION) / 2
             for s, x in zip(stamps, exposures)]
    assert max(abs(Fraction(a) - e) for a, e in zip(naive, expected)) > Fraction(1, 10**8)


def test_meta_carries_the_setup(tmp_path, rng):
    write_cine(tmp_path / "m.cine", _frames(rng, 16), frame_rate_hz=50_000, serial=31337,
               camera_version=2512, bits=16, real_bpp=12, trigger_time=TRIGGER,
               exposure_units=(FRACTION // 100_000))  # 10 us
    meta = read_cine(tmp_path / "m.cine").meta
    camera = meta["camera"]
    assert meta["frame_rate_hz"] == 50_000.0 and meta["bit_depth"] == 12
    assert meta["exposure_s"] == pytest.approx(1e-5, abs=1e-9)
    assert (camera["model"], camera["serial"], camera["storage_bits"]) == (
        "Phantom v2512", "31337", 16)
    assert (0x9ABCDEF1 * 10**9) >> 32 == 604_444_440  # the fraction in ns
    assert camera["trigger_time"] == "2023-11-14T22:15:23.604444440Z"
    assert meta["dropped_frames"] == 0 and meta["source"].startswith("cine:")


def test_frames_are_lazy(tmp_path, rng):
    write_cine(tmp_path / "u.cine", _frames(rng, 8), bits=8)
    write_cine(tmp_path / "p.cine", _frames(rng, 12), bits=12)
    unpacked = read_cine(tmp_path / "u.cine").frames
    base = unpacked
    while not isinstance(base, np.memmap):
        base = base.base  # a view of a memory map: nothing read yet
    assert not unpacked.flags.writeable
    packed = read_cine(tmp_path / "p.cine").frames
    assert isinstance(packed, LazyFrames) and packed.shape == (7, 24, 10)
    np.testing.assert_array_equal(packed[2:5], np.asarray(packed)[2:5])
    np.testing.assert_array_equal(packed[-1], np.asarray(packed)[6])
    np.testing.assert_array_equal(packed[[0, 3]], np.asarray(packed)[[0, 3]])


def test_entry_points_read_recording_and_open_camera(tmp_path, rng):
    frames = _frames(rng, 16)
    write_cine(tmp_path / "x.cine", frames, bits=16)
    np.testing.assert_array_equal(np.asarray(read_recording(tmp_path / "x.cine").frames), frames)
    for source in (f"cine:{tmp_path / 'x.cine'}", f"file:{tmp_path / 'x.cine'}"):
        with acquisition.open_camera(source, cm_per_px=0.01) as camera:
            recording = camera.record()
        np.testing.assert_array_equal(recording.frames, frames)
        assert recording.meta["camera"]["model"] == "Phantom v2512"
        assert recording.meta["timestamp_source"] == "camera"
        assert recording.meta["cm_per_px"] == 0.01
    # a cine under another name, through the explicit source
    (tmp_path / "x.bin").write_bytes((tmp_path / "x.cine").read_bytes())
    with acquisition.open_camera(f"cine:{tmp_path / 'x.bin'}") as camera:
        np.testing.assert_array_equal(camera.record().frames, frames)


def test_write_recording_streams_lazy_frames(tmp_path, rng):
    frames = _frames(rng, 10, n=70)  # more than one 64-frame chunk
    write_cine(tmp_path / "c.cine", frames, bits=10)
    recording = acquisition.read_camera_file(tmp_path / "c.cine")
    acquisition.write_recording(recording, tmp_path / "c.h5")
    back = read_recording(tmp_path / "c.h5")
    np.testing.assert_array_equal(back.frames, frames)
    np.testing.assert_array_equal(back.timestamps_s, recording.timestamps_s)
    assert back.meta["camera"]["sha256"] == recording.meta["camera"]["sha256"]
    import hashlib
    assert back.meta["camera"]["sha256"] == hashlib.sha256(
        (tmp_path / "c.cine").read_bytes()).hexdigest()
    assert back.meta["camera"]["source_file"] == "c.cine"
    import h5py
    with h5py.File(tmp_path / "c.h5") as h5:
        attrs = h5["entry/instrument/camera"].attrs
        assert (attrs["camera_model"], attrs["serial_number"], attrs["source_file"]) == (
            "Phantom v2512", "4242", "c.cine")


def _corrupt(path, data: bytes):
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("cut, match", [
    (20, "shorter than the 44-byte cine file header"),
    (60, "bitmap header .* ends past the end of the file"),
    (500, "truncated: the setup block"),
    (-5, "truncated: image 6 of 7 ends at byte"),
])
def test_truncated_files_name_what_is_missing(tmp_path, rng, cut, match):
    write_cine(tmp_path / "ok.cine", _frames(rng, 8), bits=8)
    data = (tmp_path / "ok.cine").read_bytes()
    path = _corrupt(tmp_path / "bad.cine", data[:cut])
    with pytest.raises(RecordingFormatError, match=match):
        read_cine(path)


def test_truncated_offsets_table(tmp_path, rng):
    written = write_cine(tmp_path / "ok.cine", _frames(rng, 8), bits=8)
    data = (tmp_path / "ok.cine").read_bytes()
    path = _corrupt(tmp_path / "bad.cine", data[:int(written["image_offsets"][0]) - 12])
    with pytest.raises(RecordingFormatError, match="image offsets table"):
        read_cine(path)


def test_wrong_files_and_unsupported_layouts(tmp_path, rng):
    bad = _corrupt(tmp_path / "a.cine", b"PK" + bytes(100))
    with pytest.raises(RecordingFormatError, match="not a Phantom cine file"):
        read_recording(bad)
    write_cine(tmp_path / "c.cine", _frames(rng, 8), bits=8, cfa=3)
    with pytest.raises(RecordingFormatError, match="colour sensor"):
        read_cine(tmp_path / "c.cine")
    with pytest.raises(FileNotFoundError):
        read_cine(tmp_path / "missing.cine")


def test_without_time_block_timestamps_are_nominal(tmp_path, rng):
    write_cine(tmp_path / "n.cine", _frames(rng, 8), bits=8, frame_rate_hz=1000,
               time_block=False, first_image_no=-3)
    recording = read_cine(tmp_path / "n.cine")
    np.testing.assert_allclose(recording.timestamps_s, (np.arange(7) - 3) / 1000.0)
    assert recording.meta["timestamp_source"] == "nominal"


class _TwoFrames:
    """A (n, rows, cols) stand-in of which only frames 0 and n-1 are ever read."""

    def __init__(self, first, last, n):
        self.first, self.last, self.shape = first, last, (n,) + first.shape

    def __getitem__(self, index):
        return self.first if index == 0 else self.last


def test_a_4gb_file_is_read_without_loading_it(tmp_path, rng):
    import tracemalloc

    rows, cols = 256, 256  # 128 KiB per 16-bit image
    n = (4 * 2**30) // (rows * cols * 2) + 100  # past 4 GiB: 64-bit offsets
    first = rng.integers(0, 4096, (rows, cols)).astype(np.uint16)
    last = rng.integers(0, 4096, (rows, cols)).astype(np.uint16)
    path = tmp_path / "big.cine"
    written = write_cine(path, _TwoFrames(first, last, n), bits=16, sparse=True)
    assert path.stat().st_size > 4 * 2**30 and int(written["image_offsets"][-1]) > 2**32
    tracemalloc.start()
    recording = read_cine(path)
    np.testing.assert_array_equal(recording.frames[-1], last)
    np.testing.assert_array_equal(recording.frames[0], first)
    assert not recording.frames[n // 2].any()  # a skipped image (a hole: zeros)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 64 * 2**20  # bytes allocated: tables and three frames, not 4 GB
    assert recording.frames.shape == (n, rows, cols) and len(recording.timestamps_s) == n


def test_motion_trigger_on_a_cine_through_open_camera(tmp_path):
    x = np.arange(64)[:, None]
    still = np.repeat((100 + 80 * np.sign(np.sin(2 * np.pi * x / 8.0)) * np.ones((1, 6)))
                      [None].astype(np.uint8), 12, axis=0)
    moving = np.stack([np.roll(still[0], 2 * k, axis=0) for k in range(1, 9)])
    frames = np.concatenate([still, moving])
    write_cine(tmp_path / "m.cine", frames, bits=8, first_image_no=-10)
    with acquisition.open_camera(f"cine:{tmp_path / 'm.cine'}") as camera:
        camera.arm(trigger="motion", pre_trigger_frames=3)
        recording = camera.record(5)
    assert recording.meta["trigger"]["mode"] == "motion"
    assert recording.meta["trigger"]["frame_id"] == 2  # frame 12 of the file: the first moving
    np.testing.assert_array_equal(recording.frame_ids, np.arange(-1, 7))
    np.testing.assert_array_equal(recording.frames, frames[9:17])
    assert recording.meta["recorded_trigger"]["frame_id"] == 0  # the camera's own trigger


def test_lazy_frames_index_like_an_array(tmp_path, rng):
    frames = _frames(rng, 12, n=9)
    write_cine(tmp_path / "p.cine", frames, bits=12)
    lazy = read_cine(tmp_path / "p.cine").frames
    for key in (slice(None, None, -2), slice(7, 2, -1), (slice(1, 4), 5), (3, slice(2, 9), 1),
                np.array([True, False] * 4 + [True]), Ellipsis, -9):
        np.testing.assert_array_equal(lazy[key], frames[key])
    assert (len(lazy), lazy.ndim, lazy.size, lazy.nbytes) == (9, 3, frames.size, frames.nbytes)
    np.testing.assert_array_equal(np.stack(list(lazy)), frames)
    assert [start for start, _ in lazy.iter_chunks(4)] == [0, 4, 8]
    with pytest.raises(IndexError, match="out of range"):
        lazy[9]
    with pytest.raises(ValueError, match="`chunk_frames` must be an integer >= 1"):
        next(lazy.iter_chunks(0))


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=25)
@given(bits=st.sampled_from([8, 10, 12, 16]), n=st.integers(1, 5), rows=st.integers(1, 9),
       quads=st.integers(1, 4), first=st.integers(-5, 5), seed=st.integers(0, 2**16))
def test_round_trip_property(tmp_path_factory, bits, n, rows, quads, first, seed):
    rng = np.random.default_rng(seed)
    frames = _frames(rng, bits, n=n, shape=(rows, 4 * quads))
    path = tmp_path_factory.mktemp("rt") / "r.cine"
    written = write_cine(path, frames, bits=bits, first_image_no=first)
    recording = read_cine(path)
    np.testing.assert_array_equal(np.asarray(recording.frames), frames)
    np.testing.assert_array_equal(recording.frame_ids, first + np.arange(n))
    expected = _expected_times(written)
    assert all(abs(Fraction(float(t)) - e) < Fraction(1, 10**12)
               for t, e in zip(recording.timestamps_s, expected))


def test_impactlab_process_and_acquire_read_a_cine(tmp_path, capsys):
    import json

    from api import cli

    drop = acquisition.synthetic_recording("steel_ball_2p54cm", "glass_beads", free_fall_cm=5.0,
                                           n_frames=300, rows=256, cols=24)
    path = tmp_path / "drop.cine"
    write_cine(path, drop.frames, frame_rate_hz=20_000, bits=16, real_bpp=12, first_image_no=0)
    cm_per_px = str(drop.meta["cm_per_px"])

    def impactlab(*args):  # the command in this process (python -m api: tests/api/cli/test_main.py)
        code = cli.main(list(args))
        out, err = capsys.readouterr()
        assert code == 0, err
        return out

    summary = json.loads(impactlab("process", str(path), "--cm-per-px", cm_per_px,
                                   "--json"))["results"][0]["summary"]
    assert (summary["n_frames"], summary["n_valid"]) == (300, 300)
    v_true = np.abs(drop.meta["truth"]["v_cm_s"]).max()
    assert summary["max_speed_cm_s"] == pytest.approx(v_true, rel=0.02)
    impactlab("acquire", "--camera", f"cine:{path}", "--frames", "100", "--output",
              str(tmp_path / "acq.h5"), "--no-progress")
    recorded = read_recording(tmp_path / "acq.h5")
    np.testing.assert_array_equal(recorded.frames, drop.frames[:100])
    assert recorded.meta["camera"]["model"] == "Phantom v2512"
