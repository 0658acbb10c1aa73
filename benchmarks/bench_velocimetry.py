"""Speed versus accuracy of velocimetry's presets against OpenPIV and a 1-D FFT baseline.

For SNR 5, 20 and 100 (SNR = peak-to-peak stripe contrast / per-pixel noise
sigma, 8-bit frames 512 x 48, rod 24 columns wide, pitch 8.37 px, sharp
area-integrated stripes) it measures, per method:

- bias and RMS (px) of the displacement between consecutive frames (true
  displacements 0.05-1.5 px, all sub-pixel phases), and RMS / CRLB, where
  the bound for a pair is sqrt(2) x the single-frame bound
  sigma / sqrt(n_cols * sum (dI/dd)^2) of the column-averaged profile
  (uint8 rounding counted as noise, sigma^2 + 1/12);
- frames (pairs) per second, steady state, on this machine, timed on the
  drift set (OpenPIV: on the first --openpiv-pairs pairs);
- drift: the accumulated position error after 10,000 frames of an
  accelerating fall (mean of the last 100 frames' error minus the first
  100's). velocimetry measures every frame against a fixed reference; the
  baselines sum pairwise displacements.

A second table shows temporal aliasing: a fall at 0.3-0.95 pitch per frame
tracked with direction "any" and "down" (max position error, px).

OpenPIV is the optional ``bench`` extra: imported lazily, its rows are
skipped with a note when it is absent. Prints a table and writes
``speed_accuracy.png`` into ``--out`` (default bench-output/).

    python benchmarks/bench_velocimetry.py [--out DIR] [--drift-frames 10000]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

# one BLAS thread: on this shared 2-core machine threaded BLAS thrashes (3-4x slower)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tests.stripes import render_stripes  # noqa: E402
from velocimetry import PRESETS, column_profiles, crlb_px, displacements_px  # noqa: E402

ROWS, COLS, ROD = 512, 48, (12, 36)
DARK, BRIGHT = 80.0, 160.0
PITCH = 8.37  # default; --pitch changes it
SNRS = (5, 20, 100)


def render(shifts, sigma, rng, chunk=1000):
    """uint8 frames in chunks (keeps the float intermediate small)."""
    out = np.empty((len(shifts), ROWS, COLS), dtype=np.uint8)
    for start in range(0, len(shifts), chunk):
        out[start : start + chunk] = render_stripes(
            shifts[start : start + chunk], rows=ROWS, cols=COLS, rod_cols=ROD, pitch_px=PITCH,
            dark=DARK, bright=BRIGHT, noise_sigma=sigma, rng=rng, dtype=np.uint8,
        )
    return out


def single_frame_bound(sigma):
    clean = render_stripes([0.3 - 1e-4, 0.3 + 1e-4], rows=ROWS, cols=COLS, rod_cols=ROD,
                           pitch_px=PITCH, dark=DARK, bright=BRIGHT, dtype=float)
    prof = clean[:, :, ROD[0] : ROD[1]].mean(axis=2)
    slope = (prof[1] - prof[0]) / 2e-4
    return crlb_px(slope, np.sqrt(sigma**2 + 1.0 / 12.0), n_columns=ROD[1] - ROD[0])


# --- baselines: pairwise displacement of consecutive frames ---------------------------


def fft_xcorr_pairs(frames):
    """1-D FFT cross-correlation of column-averaged profiles + 3-point Gaussian peak."""
    prof = column_profiles(frames, (0, ROWS, ROD[0], ROD[1]))
    prof = prof - prof.mean(axis=1, keepdims=True)
    spec = np.fft.rfft(prof, n=2 * ROWS, axis=1)
    corr = np.fft.irfft(spec[1:] * np.conj(spec[:-1]), axis=1)
    half = int(PITCH // 2)  # restrict the search to less than half a pitch
    lags = np.arange(-half, half + 1)
    window = corr[:, lags % (2 * ROWS)]
    k = np.argmax(window, axis=1)
    k = np.clip(k, 1, lags.size - 2)
    rows = np.arange(len(k))
    lo, mid, hi = (window[rows, k + j] for j in (-1, 0, 1))
    tiny = 1e-12 * np.abs(mid) + 1e-300
    l0, l1, l2 = (np.log(np.maximum(v, tiny)) for v in (lo, mid, hi))
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = (l0 - l2) / (2 * (l0 - 2 * l1 + l2))
    return lags[k] + np.nan_to_num(frac)


def openpiv_pairs(frames):  # pragma: no cover - optional
    """OpenPIV extended_search_area_piv on the rod (24 x 24 windows, circular correlation, median)."""
    from openpiv import pyprocess

    out = np.empty(len(frames) - 1)
    crop = frames[:, :, ROD[0] : ROD[1]].astype(np.int32)
    for i in range(len(frames) - 1):
        u, v, _ = pyprocess.extended_search_area_piv(
            crop[i], crop[i + 1], window_size=ROD[1] - ROD[0], overlap=0,
            correlation_method="circular", subpixel_method="gaussian", sig2noise_method=None,
        )
        out[i] = np.nanmedian(v)  # checked: positive toward larger rows here
    return out


# --- measurement ------------------------------------------------------------------------


def ours(preset):
    def run(frames):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return displacements_px(frames, frame_interval_s=2e-5, preset=preset)[0]
    return run


def timed(fn, frames):
    """Result, wall seconds and process CPU seconds (the machine is shared)."""
    fn(frames[: min(len(frames), 200)])  # warm up (imports, caches)
    start, cpu = time.perf_counter(), time.process_time()
    result = fn(frames)
    return result, time.perf_counter() - start, time.process_time() - cpu


ALIAS_SPEEDS = (0.3, 0.45, 0.55, 0.66, 0.75, 0.85, 0.9, 0.95)  # pitch per frame


def aliasing_table(rng, n_frames, snr=20.0):
    """Max position error (px) of a fast accelerating fall per ``direction`` setting.

    Above half a pitch per frame the frames are identical to those of the
    alias s - pitch per frame; only the declared direction resolves it.
    """
    sigma = (BRIGHT - DARK) / snr
    i = np.arange(n_frames)
    print(f"\naliasing: fall at s pitch/frame (+0.02 pitch/frame over the run), SNR {snr:g}, fast preset; "
          f"max |error| px over {n_frames} frames (a failure grows by a pitch per frame)")
    print(f"{'s':>5} {'any':>10} {'down':>10}")
    for speed in ALIAS_SPEEDS:
        shifts = 0.3 + PITCH * (speed * i + 0.01 * i**2 / n_frames)
        frames = render(shifts, sigma, rng)
        errors = []
        for direction in ("any", "down"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                shift = displacements_px(frames, frame_interval_s=2e-4, preset="fast", direction=direction)[0]
            errors.append(float(np.nanmax(np.abs(shift - (shifts - shifts[0])))))
        print(f"{speed:5.2f} {errors[0]:10.3f} {errors[1]:10.3f}")
    print("direction='down' (default) starts in [-0.1, 0.9) pitch/frame (direction_margin 0.1); 'any' in [-0.5, 0.5).")


def main(argv=None) -> int:
    global PITCH
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench-output", help="directory for the PNG")
    parser.add_argument("--pairs", type=int, default=1000, help="frames of the accuracy set")
    parser.add_argument("--drift-frames", type=int, default=10000)
    parser.add_argument("--openpiv-pairs", type=int, default=300, help="pairs for OpenPIV (slow)")
    parser.add_argument("--seed", type=int, default=20261213)
    parser.add_argument("--pitch", type=float, default=PITCH, help="stripe pitch in px (8.0: integer case)")
    parser.add_argument("--aliasing-frames", type=int, default=200, help="frames per aliasing run (0: skip)")
    args = parser.parse_args(argv)
    PITCH = args.pitch
    rng = np.random.default_rng(args.seed)

    methods = {f"velocimetry {p}": (ours(p), "positions") for p in PRESETS}
    methods["fft-xcorr 1-D + gauss3"] = (fft_xcorr_pairs, "pairs")
    try:
        import openpiv  # noqa: F401

        methods["openpiv esa-piv"] = (openpiv_pairs, "pairs")
    except ImportError:
        print("note: openpiv not installed (optional 'bench' extra): its rows are skipped")

    # smooth motion whose pair displacements sweep 0.05-1.5 px (all sub-pixel phases)
    steps = 0.775 + 0.725 * np.sin(2 * np.pi * np.arange(args.pairs - 1) / 97.0)
    acc_shifts = np.concatenate([[0.0], np.cumsum(steps)]) + 0.21
    i = np.arange(args.drift_frames)
    drift_shifts = 0.05 * i + 0.5 * (0.95 / args.drift_frames) * i**2  # 0.05 -> 1 px/frame

    rows = []
    for snr in SNRS:
        sigma = (BRIGHT - DARK) / snr
        bound_pair = np.sqrt(2.0) * single_frame_bound(sigma)
        acc_frames = render(acc_shifts, sigma, rng)
        drift_frames = render(drift_shifts, sigma, rng)
        for name, (fn, kind) in methods.items():
            is_piv = name.startswith("openpiv")
            frames = acc_frames[: args.openpiv_pairs + 1] if is_piv else acc_frames
            truth = np.diff(acc_shifts[: len(frames)])
            result, seconds, cpu = timed(fn, frames)
            est = np.diff(result) if kind == "positions" else result
            err = est - truth
            bias, rms = float(np.nanmean(err)), float(np.sqrt(np.nanmean(err**2)))
            count = len(frames) - (kind == "pairs")
            rate, cpu_rate = count / seconds, count / cpu
            if is_piv:
                drift = float("nan")  # 10,000 OpenPIV pairs take minutes
            else:
                dres, seconds, cpu = timed(fn, drift_frames)
                count = len(drift_frames) - (kind == "pairs")
                rate, cpu_rate = count / seconds, count / cpu
                pos = dres if kind == "positions" else np.concatenate([[0.0], np.cumsum(dres)])
                derr = pos - (drift_shifts - drift_shifts[0])
                drift = float(np.nanmean(derr[-100:]) - np.nanmean(derr[:100]))
            rows.append((snr, name, bias, rms, rms / bound_pair, rate, cpu_rate, drift))
            print(f"  SNR {snr:3d} {name:24s} done", file=sys.stderr)

    header = (f"{'SNR':>4} {'method':24s} {'bias px':>9} {'RMS px':>9} {'RMS/CRLB':>9} "
              f"{'frames/s':>10} {'per CPU s':>10} {'drift px':>10}")
    print(f"pitch {PITCH} px, {ROWS}x{COLS} uint8, rod {ROD[1] - ROD[0]} columns; pair errors; "
          f"drift over {args.drift_frames} frames (accelerating fall)")
    print(header)
    print("-" * len(header))
    for snr, name, bias, rms, ratio, rate, cpu_rate, drift in rows:
        drift_txt = "n/a" if not np.isfinite(drift) else f"{drift:+10.4f}"
        print(f"{snr:4d} {name:24s} {bias:+9.5f} {rms:9.5f} {ratio:9.2f} {rate:10.0f} {cpu_rate:10.0f} {drift_txt:>10}")
    print("frames/s: wall clock; per CPU s: frames per second of this process's CPU time "
          "(the 2 cores are shared). drift: mean error of the last 100 frames minus the first 100.")
    if args.aliasing_frames:
        aliasing_table(rng, args.aliasing_frames)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    names = list(dict.fromkeys(r[1] for r in rows))
    for name in names:
        sel = [r for r in rows if r[1] == name]
        ax.plot([r[6] for r in sel], [r[4] for r in sel], "o-", label=name)
        for r in sel:
            ax.annotate(f"SNR {r[0]}", (r[6], r[4]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("frames (pairs) per CPU second")
    ax.set_ylabel("RMS / CRLB (pairs)")
    ax.set_title(f"stripe velocimetry, pitch {PITCH} px, 512x48 uint8")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "speed_accuracy.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
