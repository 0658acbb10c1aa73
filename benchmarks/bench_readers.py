"""Read throughput of the camera-file readers against the store's HDF5.

Writes the same frames (512 x 64 px, 12-bit values, 64 distinct noise frames
repeated) as: Phantom .cine 16-bit and packed 12-bit, Photron .mraw 16-bit
and packed 12-bit, and the store's HDF5 (``write_recording`` of the 16-bit
cine, gzip level 4 + shuffle, the default), in a temporary directory that is
deleted afterwards. Each file is then read start to end in blocks of 64
frames (each block summed, so every pixel is really read) and the table gives
frames/s and MB/s (of decoded uint16 frames) per wall second and per CPU
second (``time.process_time``: the fairer number on a shared machine). The
baseline in the same run is the HDF5 read; pims' Cine (frame by frame) is
shown for the 16-bit cine as an independent reader.

The files were just written, so they are read from the page cache: this
measures decoding and copying, not the disk.

    python benchmarks/bench_readers.py            # ~1 GB per file
    python benchmarks/bench_readers.py --quick    # ~64 MB per file
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "acquisition"))

import acquisition  # noqa: E402
from cine_writer import pack_12bit, write_cine  # noqa: E402

ROWS, COLS = 512, 64
BLOCK = 64


class RepeatedFrames:
    """n frames cycling through a few distinct ones (no n-frame array in memory)."""

    def __init__(self, base: np.ndarray, n: int):
        self.base, self.shape = base, (n,) + base.shape[1:]

    def __len__(self):
        return self.shape[0]

    def __getitem__(self, index):
        return self.base[index % len(self.base)]


def write_mraw(path: Path, frames: RepeatedFrames, bits: int, rate_hz: float) -> Path:
    n, rows, cols = frames.shape
    with open(path.with_suffix(".mraw"), "wb") as handle:
        for index in range(n):
            frame = frames[index]
            handle.write(pack_12bit(frame) if bits == 12 else frame.astype("<u2").tobytes())
    header = path.with_suffix(".cih")
    header.write_text(
        "#Camera Information Header\n"
        f"Record Rate(fps) : {int(rate_hz)}\nShutter Speed(s) : 1/{int(2 * rate_hz)}\n"
        f"Total Frame : {n}\nOriginal Total Frame : {n}\nStart Frame : 0\n"
        f"Image Width : {cols}\nImage Height : {rows}\nColor Type : Mono\n"
        f"Color Bit : {bits}\nFile Format : MRaw\nEffectiveBit Depth : 12\n"
        "EffectiveBit Side : Lower\nCamera Type : benchmark\n"
    )
    return header


def read_all(frames) -> tuple[float, float, int]:
    """(wall s, CPU s, checksum) to read every frame in blocks of BLOCK."""
    wall, cpu = time.perf_counter(), time.process_time()
    total = 0
    for start in range(0, len(frames), BLOCK):
        total += int(np.asarray(frames[start:start + BLOCK]).sum(dtype=np.uint64))
    return time.perf_counter() - wall, time.process_time() - cpu, total


def read_hdf5(path: Path) -> tuple[float, float, int]:
    import h5py

    wall, cpu = time.perf_counter(), time.process_time()
    total = 0
    with h5py.File(path, "r") as h5:
        data = h5["entry/instrument/camera/data"]
        for start in range(0, data.shape[0], BLOCK):
            total += int(data[start:start + BLOCK].sum(dtype=np.uint64))
    return time.perf_counter() - wall, time.process_time() - cpu, total


def read_pims(path: Path) -> tuple[float, float, int]:
    import pims

    wall, cpu = time.perf_counter(), time.process_time()
    total = 0
    with pims.Cine(str(path)) as cine:
        for index in range(len(cine)):
            total += int(np.asarray(cine[index]).sum(dtype=np.uint64))
    return time.perf_counter() - wall, time.process_time() - cpu, total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="~64 MB files instead of ~1 GB")
    parser.add_argument("--megabytes", type=float, default=None,
                        help="decoded size of each file [MB] (default 1024, --quick 64)")
    parser.add_argument("--no-pims", action="store_true", help="skip the pims baseline")
    args = parser.parse_args(argv)
    megabytes = args.megabytes or (64.0 if args.quick else 1024.0)
    frame_bytes = ROWS * COLS * 2
    n = max(BLOCK, int(megabytes * 2**20 // frame_bytes))
    rng = np.random.default_rng(7)
    frames = RepeatedFrames(rng.integers(0, 4096, size=(64, ROWS, COLS)).astype(np.uint16), n)
    decoded_mb = n * frame_bytes / 1e6
    workdir = Path(tempfile.mkdtemp(prefix="bench_readers_"))
    rows = []
    try:
        print(f"writing {n} frames of {ROWS} x {COLS} ({decoded_mb:.0f} MB decoded) to "
              f"{workdir} ...", file=sys.stderr)
        write_cine(workdir / "c16.cine", frames, bits=16, real_bpp=12, first_image_no=0)
        write_cine(workdir / "c12.cine", frames, bits=12, first_image_no=0)
        write_mraw(workdir / "m16", frames, 16, 20_000)
        write_mraw(workdir / "m12", frames, 12, 20_000)
        acquisition.write_recording(acquisition.read_recording(workdir / "c16.cine"),
                                    workdir / "store.h5")
        cases = [
            ("store HDF5 (gzip 4, baseline)", "store.h5", lambda p: read_hdf5(p)),
            ("cine 16-bit (memmap view)", "c16.cine",
             lambda p: read_all(acquisition.read_cine(p).frames)),
            ("cine 12-bit packed (LazyFrames)", "c12.cine",
             lambda p: read_all(acquisition.read_cine(p).frames)),
            ("mraw 16-bit (pyMRAW memmap)", "m16.cih",
             lambda p: read_all(acquisition.read_mraw(p).frames)),
            ("mraw 12-bit packed (LazyFrames)", "m12.cih",
             lambda p: read_all(acquisition.read_mraw(p).frames)),
        ]
        if not args.no_pims:
            cases.append(("cine 16-bit via pims (frame by frame)", "c16.cine", read_pims))
        checksum = None
        for name, file_name, reader in cases:
            path = workdir / file_name
            size_mb = sum(f.stat().st_size for f in workdir.glob(Path(file_name).stem + ".*")
                          ) / 1e6
            wall, cpu, total = reader(path)
            checksum = total if checksum is None else checksum
            if total != checksum:
                raise SystemExit(f"{name}: frames differ from the baseline's (sum {total} != "
                                 f"{checksum})")
            rows.append((name, size_mb, n / wall, decoded_mb / wall, n / max(cpu, 1e-9),
                         decoded_mb / max(cpu, 1e-9)))
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    header = ("reader", "file MB", "frames/s", "MB/s", "frames/CPU-s", "MB/CPU-s")
    print(f"{n} frames of {ROWS} x {COLS} uint16, {decoded_mb:.0f} MB decoded; blocks of "
          f"{BLOCK} frames; files in the page cache")
    print(f"{header[0]:<40} {header[1]:>8} {header[2]:>10} {header[3]:>8} {header[4]:>13} "
          f"{header[5]:>9}")
    for name, size_mb, fps, mbps, fps_cpu, mbps_cpu in rows:
        print(f"{name:<40} {size_mb:>8.0f} {fps:>10.0f} {mbps:>8.0f} {fps_cpu:>13.0f} "
              f"{mbps_cpu:>9.0f}")
    base = rows[0]
    print("\nrelative to the store HDF5 (wall, CPU): " + "; ".join(
        f"{name.split(' (')[0]} x{fps / base[2]:.1f}, x{fps_cpu / base[4]:.1f}"
        for name, _, fps, _, fps_cpu, _ in rows[1:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
