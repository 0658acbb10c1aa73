"""Speed versus accuracy of velocimetry's presets on realistic prints, beside OpenPIV and a 1-D FFT baseline.

The scenes are `acquisition.realistic_scenes` (seeded printed rods, not
perfect gratings: per-edge printing errors of 1-2 % of the pitch, duty
0.45-0.55, ink darkness varying stripe to stripe, camera-fixed light
gradient, 0.5 % flicker, shot + read noise, 8/12-bit, SNR 5-100, motion
blur, dropped frames, rods travelling several fields of view, a rod held at
rest then released; 512 x 48 frames). For every preset, `track` is run end
to end (everything it does) and, in the same run, a 1-D FFT
cross-correlation of column profiles and OpenPIV (pairwise displacements
summed into positions). Per scene and method it prints:

- RMS/CRLB: RMS position error (common offset removed: the origin is any
  method's own first frame) over the RMS per-frame Cramer-Rao bound kept
  with the scene;
- max |error| and drift (largest |running mean over 101 frames| of the
  error), mpx;
- honesty (velocimetry only): RMS(actual error) / RMS(z_err), and the
  fraction of frames within +-1 z_err (the error as reported, origin
  included);
- frames/s wall clock and per CPU-second (the machine is shared).

It writes ``frontier.png`` (RMS/CRLB against frames per CPU-second, both
log, one point per preset and peer, one panel per scene family) into
``--out`` (default bench-output/) and, with ``--markdown``, the README table.
``--quick`` (used by ``impactlab bench --quick``) runs one scene per family
with 600 frames (under 2 minutes). ``--grating`` adds the earlier tables
on perfect area-integrated gratings (pair errors, drift, aliasing).

OpenPIV is the optional ``bench`` extra: imported lazily, its rows are
skipped with a note when it is absent.

``--memory-gb 4`` instead measures the peak memory of `track` on a
generated recording of that size read in chunks (nothing else runs).

    python benchmarks/bench_velocimetry.py [--quick] [--out DIR] [--frames 2000] [--markdown]
    python benchmarks/bench_velocimetry.py --memory-gb 4 [--memory-preset accurate]
    python benchmarks/bench_velocimetry.py --honesty-seeds 1 2 3 [--scenes ...] [--frames 2000] [--markdown]
    python benchmarks/bench_velocimetry.py --error-model-seeds 1 2 3 [--scenes ...] [--frames 2000]
    python benchmarks/bench_velocimetry.py --baseline DIR [--repeat 3] ...

``--baseline DIR`` (a directory with another ``velocimetry/`` package, e.g.
``git archive HEAD velocimetry | tar -x -C DIR``) times and measures that
tree's presets in the same run, on the same frames (rows ``preset@base``):
on a shared machine only a comparison within one run means anything.
``--repeat N`` reports the fastest of N runs of each.

Honesty: a scene is one draw of the errors common to many frames (origin,
the warp correction's walk that a rest at the end holds, the locking at a
rest, the map's noise), so a single scene's RMS ratio and fraction within
+-1 z_err scatter around 1 and 68 % even when the stated errors are right;
``--honesty-seeds`` prints them per scene and pooled per preset and family
over the seeds (independent draws), the figure the 0.8-1.25 and 68 +- 5 %
targets apply to, beside what the stated model itself expects of one scene
(errors drawn from z_err's parts, ``stated_draws``): a fall whose error is
dominated by one slow draw meets both single-scene targets only ~25-50 % of
the time even with honest errors.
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


def grating_tables(args) -> None:
    """The earlier tables on perfect area-integrated gratings (pair errors, drift, aliasing)."""
    global PITCH
    PITCH = args.pitch
    rng = np.random.default_rng(args.seed)

    methods = {f"velocimetry {p}": (ours(p), "positions") for p in PRESETS}
    methods["fft-xcorr 1-D + gauss3"] = (fft_xcorr_pairs, "pairs")
    try:
        import openpiv  # noqa: F401

        if args.openpiv_pairs > 0:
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
    path = out / "speed_accuracy_grating.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")




# --- realistic scenes: track end to end, beside the pairwise baselines ------------------

QUICK_SCENES = ("steel-40cm", "steel-5cm-dropped", "steel-rest-release", "steel-40cm-snr6")
LONG_SCENE = "steel-85cm"  # --long-frames: this scene again at that length (rest after ~2,200 frames)


def fft_positions(frames, roi, pitch_px):
    """1-D FFT cross-correlation of consecutive column profiles, peak searched within
    half a pitch of the previous displacement (3-point Gaussian), summed into positions."""
    prof = column_profiles(frames, roi)
    prof = prof - prof.mean(axis=1, keepdims=True)
    rows = prof.shape[1]
    spec = np.fft.rfft(prof, n=2 * rows, axis=1)
    corr = np.fft.irfft(spec[1:] * np.conj(spec[:-1]), axis=1)
    half = max(1, int(pitch_px // 2) - 1)
    steps = np.empty(len(corr))
    previous = 0.0
    for i, c in enumerate(corr):
        centre = int(round(previous))
        lags = np.arange(centre - half, centre + half + 1)
        window = c[lags % (2 * rows)]
        k = int(np.clip(np.argmax(window), 1, lags.size - 2))
        lo, mid, hi = (max(window[k + j], 1e-12 * abs(window[k]) + 1e-300) for j in (-1, 0, 1))
        l0, l1, l2 = np.log(lo), np.log(mid), np.log(hi)
        denominator = 2 * (l0 - 2 * l1 + l2)
        frac = (l0 - l2) / denominator if denominator != 0 else 0.0
        steps[i] = lags[k] + frac
        previous = steps[i]
    return np.concatenate([[0.0], np.cumsum(steps)])


def openpiv_positions(frames, roi):  # pragma: no cover - optional
    """OpenPIV extended_search_area_piv on the rod (square windows of the rod's width,
    circular correlation, Gaussian peak), the second frame shifted by the previous
    displacement's integer part (window shifting: without it the loss of overlap biases
    shifts of several px toward zero by ~0.4 px), median over windows, summed."""
    from openpiv import pyprocess

    r0, r1, c0, c1 = roi
    width = c1 - c0
    crop = frames[:, r0:r1, c0:c1].astype(np.int32)
    steps = np.empty(len(frames) - 1)
    previous = 0.0
    for i in range(len(frames) - 1):
        offset = int(round(previous))
        u, v, _ = pyprocess.extended_search_area_piv(
            crop[i], np.roll(crop[i + 1], -offset, axis=0), window_size=width, overlap=0,
            correlation_method="circular", subpixel_method="gaussian", sig2noise_method=None,
        )
        steps[i] = np.nanmedian(v[1:-1]) + offset  # positive toward larger rows here; edge windows wrap
        previous = steps[i]
    return np.concatenate([[0.0], np.cumsum(steps)])


def load_baseline(directory):
    """``track`` of another velocimetry tree (a directory holding a ``velocimetry/`` package,
    e.g. ``git archive HEAD velocimetry | tar -x -C DIR``), imported under its own name so that
    both run in this process on the same frames."""
    import importlib.util

    root = Path(directory) / "velocimetry"
    spec = importlib.util.spec_from_file_location("velocimetry_baseline", root / "__init__.py",
                                                  submodule_search_locations=[str(root)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["velocimetry_baseline"] = module
    spec.loader.exec_module(module)
    return module.track


def as_uint8(frames, meta):
    """``frames`` of more than 8 bits shifted down to 8 (the scene's ``bit_depth``, else the
    dtype's), as a camera's 8-bit mode would deliver them; 8-bit frames unchanged."""
    if frames.dtype == np.uint8:
        return frames
    depth = int(meta.get("bit_depth") or 8 * frames.dtype.itemsize)
    return np.ascontiguousarray((frames >> max(depth - 8, 0)).astype(np.uint8))


def _timed(fn, *args, **kwargs):
    start, cpu = time.perf_counter(), time.process_time()
    result = fn(*args, **kwargs)
    return result, time.perf_counter() - start, time.process_time() - cpu


def scene_metrics(estimate_px, truth_px, crlb_px, z_err_px=None):
    """RMS/CRLB, max |error|, drift (offset removed) and honesty of one method on one scene."""
    err = estimate_px - truth_px
    ok = np.isfinite(err)
    e = err[ok]
    centred = e - np.mean(e)
    run = np.convolve(centred, np.ones(101) / 101, mode="valid") if e.size > 101 else centred
    out = {
        "rms_crlb": float(np.sqrt(np.mean(centred**2)) / np.sqrt(np.mean(crlb_px[ok] ** 2))),
        "max_mpx": float(np.max(np.abs(centred)) * 1e3),
        "drift_mpx": float(np.max(np.abs(run)) * 1e3),
        "honesty": float("nan"),
        "within": float("nan"),
        "valid": float(ok.mean()),
    }
    if z_err_px is not None:
        zerr = z_err_px[ok]
        out["honesty"] = float(np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(zerr**2)))
        out["within"] = float(np.mean(np.abs(e) <= zerr))
    return out


def noise_floors_mpx(crlb_px, *, draws=200, seed=0):
    """Median drift and median max |error| of white noise at the bound (offset removed).

    What an ideal estimator at the CRLB shows on that scene. Drift: the
    largest |running mean over 101 frames|, ~1.5-1.9 mpx at SNR 5-6, so a
    1 mpx drift is below the noise there. Max: the largest |error| over the
    scene's frames, ~20-24 mpx at SNR 5-6 (2,000 frames), so a 10 mpx max
    is out of any estimator's reach there.
    """
    rng = np.random.default_rng(seed)
    drifts, maxima = [], []
    for _ in range(draws):
        e = rng.normal(0.0, crlb_px)
        e -= e.mean()
        run = np.convolve(e, np.ones(101) / 101, mode="valid") if e.size > 101 else e
        drifts.append(np.max(np.abs(run)))
        maxima.append(np.max(np.abs(e)))
    return float(np.median(drifts) * 1e3), float(np.median(maxima) * 1e3)


def realistic_tables(args) -> list:
    """Every method on every scene; prints the table and returns its rows."""
    from acquisition import SCENES, realistic_scene
    from velocimetry import find_rod, stripe_pitch_px, track

    names = list(QUICK_SCENES) if args.quick else list(args.scenes or SCENES)
    runs = [(name, args.frames, name) for name in names]
    if args.long_frames:
        runs.append((LONG_SCENE, args.long_frames, f"{LONG_SCENE} x{args.long_frames}"))
    baseline = load_baseline(args.baseline) if args.baseline else None
    have_openpiv = True
    try:
        import openpiv  # noqa: F401
    except ImportError:
        have_openpiv = False
        print("note: openpiv not installed (optional 'bench' extra): its rows are skipped")
    rows = []
    for scene_name, n_frames, name in runs:
        start = time.perf_counter()
        scene = realistic_scene(scene_name, seed=args.seed, n_frames=n_frames)
        rec = scene.recording
        frames, t_s = rec.frames, rec.timestamps_s
        if args.uint8:
            frames = as_uint8(frames, rec.meta)
        truth = scene.shift_px
        family = scene.family if n_frames == args.frames else f"{n_frames:,} frames"
        floor, max_floor = noise_floors_mpx(scene.crlb_px)
        print(f"  {name}: rendered {len(frames)} frames in {time.perf_counter() - start:.1f} s", file=sys.stderr)
        trackers = [("", track)] + ([("@base", baseline)] if baseline is not None else [])
        for preset in args.presets:
            for suffix, tracker in trackers:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    tracker(frames[:200], timestamps_s=t_s[:200], cm_per_px=scene.cm_per_px, preset=preset)  # warm
                    best = None
                    for _ in range(max(1, args.repeat)):  # the machine is shared: the best of the repeats
                        tr, wall, cpu = _timed(tracker, frames, timestamps_s=t_s, cm_per_px=scene.cm_per_px,
                                               preset=preset)
                        best = (wall, cpu) if best is None or wall < best[0] else best
                    wall, cpu = best
                estimate = -tr.z_cm / scene.cm_per_px
                metrics = scene_metrics(estimate, truth, scene.crlb_px, tr.z_err_cm / scene.cm_per_px)
                rows.append(dict(scene=name, family=family, method=preset + suffix, n=len(frames), floor=floor, max_floor=max_floor,
                                 fps=len(frames) / wall, cpu_fps=len(frames) / max(cpu, 1e-9), **metrics))
        roi = find_rod(frames[:: max(1, len(frames) // 16)])
        pitch = stripe_pitch_px(frames[:64], roi=roi)
        positions, wall, cpu = _timed(fft_positions, frames, roi, pitch)
        rows.append(dict(scene=name, family=family, method="fft-xcorr", n=len(frames), floor=floor, max_floor=max_floor,
                         fps=len(frames) / wall,
                         cpu_fps=len(frames) / max(cpu, 1e-9), **scene_metrics(positions, truth, scene.crlb_px)))
        if have_openpiv and args.openpiv_pairs > 0:
            count = min(len(frames), args.openpiv_pairs + 1)
            positions, wall, cpu = _timed(openpiv_positions, frames[:count], roi)
            rows.append(dict(scene=name, family=family, method="openpiv", n=count, floor=floor, max_floor=max_floor, fps=count / wall,
                             cpu_fps=count / max(cpu, 1e-9),
                             **scene_metrics(positions, truth[:count], scene.crlb_px[:count])))
        print(f"  {name}: done in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    header = (f"{'scene':28s} {'method':14s} {'RMS/CRLB':>9s} {'max mpx':>8s} {'floor':>6s} {'drift mpx':>9s} {'floor':>6s} "
              f"{'honesty':>8s} {'within':>7s} {'frames/s':>9s} {'per CPU s':>9s}")
    piv = (f"OpenPIV: first {args.openpiv_pairs + 1}" if have_openpiv and args.openpiv_pairs > 0
           else "no OpenPIV")
    print(f"realistic printed rods, 512x48, {args.frames} frames per scene ({piv}), seed {args.seed}; "
          "track end to end"
          + ("; frames shifted to uint8" if args.uint8 else "; the scenes' own dtype"))
    print(header)
    print("-" * len(header))
    for r in rows:
        hon = "" if not np.isfinite(r["honesty"]) else f"{r['honesty']:8.2f} {r['within']:7.2f}"
        print(f"{r['scene']:28s} {r['method']:14s} {r['rms_crlb']:9.2f} {r['max_mpx']:8.1f} {r['max_floor']:6.1f} "
              f"{r['drift_mpx']:9.2f} "
              f"{r['floor']:6.2f} {hon:>16s} {r['fps']:9.0f} {r['cpu_fps']:9.0f}")
    print("RMS/CRLB, max, drift: position error with the common offset removed (drift: largest |running mean "
          "over 101 frames|; floors: the median max |error| and drift of white noise at the scene's CRLB). honesty: RMS(actual)/RMS(z_err), within: fraction of frames with |error| <= z_err "
          "(origin included). frames/s: wall clock; per CPU s: frames per second of this process's CPU time.")
    return rows


ERROR_MODEL_DISTANCES_PX = (1, 3, 10, 30, 100, 300, 1000)



def _tracked_over_seeds(names, seeds, n_frames: int, what: str, **options):
    """(name, seed, scene, preset, track) for every scene rendered at every seed, tracked by
    every preset (``options`` passed to ``track``); a progress line per scene on stderr."""
    from acquisition import realistic_scene
    from velocimetry import track

    for seed in seeds:
        for name in names:
            scene = realistic_scene(name, seed=seed, n_frames=n_frames)
            rec = scene.recording
            for preset in PRESETS:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    tr = track(rec.frames, timestamps_s=rec.timestamps_s, cm_per_px=scene.cm_per_px,
                               preset=preset, **options)
                yield name, seed, scene, preset, tr
            print(f"  {what}: {name} seed {seed} done", file=sys.stderr)


def error_model_over_seeds(args) -> None:
    """The stated error model (``track(state_error_model=True)``) against the truth, per preset.

    For moving frames (> 0.2 px per frame) of every scene whose rod moves
    one way: the mean of (e_j - e_i)^2 / 2 over frame pairs whose true
    positions differ by a distance D along the rod (+-20 %), actual against
    what ``Track.error_model`` states (white parts of the two frames plus
    ``2 var (1 - exp(-D / length))`` of each part along the rod), pooled
    over scenes and seeds (mpx^2), with their ratio; and per scene the
    stated parts' sizes.
    """
    from acquisition import SCENES

    names = list(args.scenes or SCENES)
    sums = {preset: np.zeros((len(ERROR_MODEL_DISTANCES_PX), 3)) for preset in PRESETS}
    for name, seed, scene, preset, tr in _tracked_over_seeds(names, args.error_model_seeds, args.frames,
                                                             "error-model seeds", state_error_model=True):
        c = scene.cm_per_px
        ok = tr.valid & np.isfinite(tr.z_cm)
        e = (-tr.z_cm / c - scene.shift_px)[ok]
        pos = scene.shift_px[ok]
        if not np.all(np.diff(pos) >= -1e-9):  # pairs by distance need a one-way motion
            continue
        white = tr.error_model.white_err_cm[ok] / c
        parts = [(v / c**2, length / c) for v, length in
                 zip(tr.error_model.corr_var_cm2, tr.error_model.corr_length_cm)]
        moving = np.flatnonzero(np.abs(np.gradient(pos)) > 0.2)
        for k, distance in enumerate(ERROR_MODEL_DISTANCES_PX):
            j = np.searchsorted(pos, pos[moving] + distance)
            keep = j < pos.size
            i, j = moving[keep], j[keep]
            keep = np.abs(pos[j] - pos[i] - distance) <= max(0.2 * distance, 0.3)
            i, j = i[keep], j[keep]
            sums[preset][k] += (np.sum((e[j] - e[i]) ** 2) / 2,
                                np.sum((white[i] ** 2 + white[j] ** 2) / 2)
                                + i.size * sum(v * -np.expm1(-distance / length) for v, length in parts),
                                i.size)
    print(f"\nstated error model over seeds {list(args.error_model_seeds)} ({len(names)} scenes, {args.frames} "
          "frames, one-way scenes only): mean (e_j - e_i)^2 / 2 [mpx^2] of moving frames a distance D apart "
          "along the rod, actual and stated (Track.error_model), pooled")
    print(f"{'preset':10s} {'':8s}" + "".join(f"{d:>8d}" for d in ERROR_MODEL_DISTANCES_PX))
    for preset, table in sums.items():
        n = np.maximum(table[:, 2], 1)
        print(f"{preset:10s} {'actual':8s}" + "".join(f"{1e6 * v:8.2f}" for v in table[:, 0] / n))
        print(f"{'':10s} {'stated':8s}" + "".join(f"{1e6 * v:8.2f}" for v in table[:, 1] / n))
        print(f"{'':10s} {'ratio':8s}" + "".join(f"{a / b:8.2f}" if b > 0 else f"{'-':>8s}"
                                                 for a, b in zip(table[:, 0], table[:, 1])))


HONESTY_DRAWS = 200  # draws of the stated model per track (the expected spread of one scene's figures)


def stated_draws(shift_px, z_err_px, white_px, origin_px, rng, draws=HONESTY_DRAWS):
    """Errors drawn from a track's stated model (px, (draws, n)): what one scene's error could be.

    The white part (``white_px``, per frame) independent; the origin's error (``origin_px``) one
    constant; the rest of each frame's stated variance, ``z_err^2 - white^2 - origin^2`` (the
    warp correction's walk, the map's noise, the locking), as a random walk along the distance from
    the first frame (variance non-decreasing with it; frames at one position, a rest, share one
    draw). A slight overstatement of the scatter for the short-range parts (the map's noise and
    the locking decorrelate over half a view and 64 px), which are < 10 % of the slow variance on
    the realistic scenes.
    """
    n = shift_px.size
    slow = np.maximum(z_err_px**2 - white_px**2 - origin_px**2, 0.0)
    order = np.argsort(np.abs(shift_px - shift_px[0]), kind="stable")
    var = np.maximum.accumulate(slow[order])
    steps = np.sqrt(np.diff(np.concatenate([[0.0], var])))
    walk = np.empty((draws, n))
    walk[:, order] = np.cumsum(steps * rng.standard_normal((draws, n)), axis=1)
    return white_px * rng.standard_normal((draws, n)) + origin_px * rng.standard_normal((draws, 1)) + walk


def _meets(ratio, within):
    return (ratio >= 0.8) & (ratio <= 1.25) & (within >= 0.63) & (within <= 0.73)


def honesty_over_seeds(args) -> None:
    """Each preset's honesty on every scene rendered again at other seeds, per scene and pooled.

    One scene is one draw of the errors common to many frames (the origin,
    the warp correction's walk that a rest at the end holds, the locking at
    a rest, the map's noise): with honest errors a single scene's fraction
    within +-1 z_err and its RMS ratio still scatter from scene to scene,
    and reach 68 % and 1.0 only over many draws. So this prints, per preset
    and scene family, the single-scene ranges beside the figures pooled over
    every frame of every seed and scene of the family (each seed an
    independent draw of the slow errors), and what the stated model itself
    expects of one scene (``stated_draws``, ``HONESTY_DRAWS`` draws per
    track): the 5-95 % range of a single scene's ratio and fraction within
    (median over the family's tracks), the chance that one scene meets both
    targets (ratio 0.8-1.25 and 63-73 % within) beside the fraction of the
    tracks that did, and the mean rank of each track's ratio among its
    draws (0.5 when the stated model is right, above when it understates).
    """
    from acquisition import SCENES

    names = list(args.scenes or SCENES)
    rng = np.random.default_rng(0)
    per = {}  # (preset, family) -> list of per-track figures
    # (state_error_model: its white part and origin; the positions of 512-row views are the same)
    for name, seed, scene, preset, tr in _tracked_over_seeds(names, args.honesty_seeds, args.frames,
                                                             "honesty seeds", state_error_model=True):
        c = scene.cm_per_px
        e = -tr.z_cm / c - scene.shift_px
        z = tr.z_err_cm / c
        ok = np.isfinite(e) & np.isfinite(z)
        model = tr.error_model
        white = model.white_err_cm[ok] / c
        # the origin's part: the longest (1e3 x the travel; see velocimetry._measure._slow_parts)
        origin = float(np.sqrt(model.corr_var_cm2[int(np.argmax(model.corr_length_cm))])) / c if model.corr_var_cm2 else 0.0
        sim = stated_draws(-tr.z_cm[ok] / c, z[ok], white, origin, rng)
        ratio_sim = np.sqrt(np.mean(sim**2, axis=1) / np.mean(z[ok] ** 2))
        within_sim = np.mean(np.abs(sim) <= z[ok], axis=1)
        ratio = float(np.sqrt(np.mean(e[ok] ** 2) / np.mean(z[ok] ** 2)))
        within = float(np.mean(np.abs(e[ok]) <= z[ok]))
        per.setdefault((preset, scene.family), []).append(dict(
            e=e[ok], z=z[ok], ratio=ratio, within=within, meets=bool(_meets(ratio, within)),
            p_meets=float(np.mean(_meets(ratio_sim, within_sim))), rank=float(np.mean(ratio_sim < ratio)),
            r5=np.percentile(ratio_sim, 5), r95=np.percentile(ratio_sim, 95),
            w5=np.percentile(within_sim, 5), w95=np.percentile(within_sim, 95)))
    print(f"\nhonesty over seeds {list(args.honesty_seeds)} ({len(names)} scenes each, {args.frames} frames): "
          "RMS(actual)/RMS(z_err) and the fraction of frames within +-1 z_err, single scenes (range) and "
          "pooled over every frame of the family's scenes and seeds; 'stated model': what z_err's own parts "
          "expect of one scene (5-95 %), P(one scene meets both targets) expected and seen, mean rank of "
          "the ratio among the model's draws (0.5 if honest)")
    header = (f"{'preset':10s} {'family':14s} {'scenes':>6s} {'ratio range':>12s} {'pooled':>7s} "
              f"{'within range':>12s} {'pooled':>7s} | {'model ratio':>11s} {'within':>9s} {'P(meets)':>9s} "
              f"{'seen':>5s} {'rank':>5s}")
    print(header)
    print("-" * len(header))
    lines = ["| preset | family | scenes | RMS ratio, single scenes | RMS ratio, pooled | within +-1 z_err, "
             "single scenes | within, pooled | stated model: one scene's ratio, within (5-95 %) | "
             "P(one scene meets both), expected / seen |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (preset, family), items in sorted(per.items(), key=lambda kv: (list(PRESETS).index(kv[0][0]), kv[0][1])):
        def col(key):
            return np.array([item[key] for item in items])

        ratios, withins = col("ratio"), col("within")
        e_all = np.concatenate([item["e"] for item in items])
        z_all = np.concatenate([item["z"] for item in items])
        pooled_ratio = float(np.sqrt(np.mean(e_all**2) / np.mean(z_all**2)))
        pooled_within = float(np.mean(np.abs(e_all) <= z_all))
        model = (f"{np.median(col('r5')):.2f}-{np.median(col('r95')):.2f}",
                 f"{np.median(col('w5')):.2f}-{np.median(col('w95')):.2f}")
        print(f"{preset:10s} {family:14s} {len(items):6d} {ratios.min():5.2f}-{ratios.max():<6.2f} {pooled_ratio:7.2f} "
              f"{withins.min():5.2f}-{withins.max():<6.2f} {pooled_within:7.3f} | {model[0]:>11s} {model[1]:>9s} "
              f"{np.mean(col('p_meets')):9.2f} {np.mean(col('meets')):5.2f} {np.mean(col('rank')):5.2f}")
        lines.append(f"| {preset} | {family} | {len(items)} | {ratios.min():.2f}-{ratios.max():.2f} | {pooled_ratio:.2f} | "
                     f"{withins.min():.2f}-{withins.max():.2f} | {pooled_within:.2f} | {model[0]}, {model[1]} | "
                     f"{np.mean(col('p_meets')):.2f} / {np.mean(col('meets')):.2f} |")
    print("targets: ratio 0.8-1.25, within 0.63-0.73 (pooled: each seed an independent draw of the slow errors)")
    if args.markdown:
        print()
        print("\n".join(lines))


def frontier_png(rows, out: Path) -> Path:
    """RMS/CRLB against frames per CPU-second, one panel per scene family."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    families = list(dict.fromkeys(r["family"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    markers = dict(zip(methods, "osD^vP*Xh<>8"))
    fig, axes = plt.subplots(1, len(families), figsize=(4.2 * len(families), 4.0), squeeze=False)
    for ax, family in zip(axes[0], families):
        for method in methods:
            sel = [r for r in rows if r["family"] == family and r["method"] == method]
            if sel:
                ax.scatter([r["cpu_fps"] for r in sel], [r["rms_crlb"] for r in sel], marker=markers[method],
                           label=method)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_title(family)
        ax.set_xlabel("frames per CPU second")
    axes[0][0].set_ylabel("RMS / CRLB (position)")
    axes[0][-1].legend(fontsize=8)
    fig.suptitle("velocimetry presets vs peers on realistic printed rods (512x48)")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    path = out / "frontier.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def markdown_table(rows) -> str:
    """The README's table: per method, the range over scenes."""
    lines = ["| method | RMS/CRLB (median, worst) | max error, mpx (worst; white-noise floor there) | "
             "drift, mpx (worst; white-noise floor there) | "
             "honesty RMS ratio (range) | within +-1 z_err (range) | frames/s wall (median) | "
             "frames per CPU-s (median) |", "|---|---|---|---|---|---|---|---|"]
    for method in dict.fromkeys(r["method"] for r in rows):
        sel = [r for r in rows if r["method"] == method]
        ratio = [r["rms_crlb"] for r in sel]
        hon = [r["honesty"] for r in sel if np.isfinite(r["honesty"])]
        within = [r["within"] for r in sel if np.isfinite(r["within"])]
        hon_txt = f"{min(hon):.2f}-{max(hon):.2f}" if hon else "n/a"
        within_txt = f"{min(within):.2f}-{max(within):.2f}" if within else "n/a"
        worst_drift = max(sel, key=lambda r: r["drift_mpx"])
        worst_max = max(sel, key=lambda r: r["max_mpx"])
        lines.append(
            f"| {method} | {np.median(ratio):.2f}, {max(ratio):.2f} | {worst_max['max_mpx']:.1f} "
            f"({worst_max['max_floor']:.1f}) | "
            f"{worst_drift['drift_mpx']:.2f} ({worst_drift['floor']:.2f}) | {hon_txt} | {within_txt} | "
            f"{np.median([r['fps'] for r in sel]):,.0f} | {np.median([r['cpu_fps'] for r in sel]):,.0f} |")
    return "\n".join(lines)


class VirtualRecording:
    """A uint8 (n, 512, 48) recording made chunk by chunk on demand, never held whole.

    Slicing along frames (like an h5py dataset) renders those frames: a rod
    24 columns wide, a slowly irregular stripe print of pitch 8.37 px, a fall
    at 0.3 px/frame (accelerating slightly), Gaussian noise.
    """

    def __init__(self, n_frames: int, seed: int = 0):
        self.shape = (n_frames, ROWS, COLS)
        self.dtype = np.dtype(np.uint8)
        self.n = n_frames
        rng = np.random.default_rng(seed)
        self.seed = seed
        u = np.arange(ROWS + 4 * n_frames // 3 + 64)
        wander = 0.02 * np.cumsum(rng.normal(0.0, 0.1, u.size))
        self.print_ = 0.5 + 0.5 * np.cos(2 * np.pi * u / 8.37 + wander)

    def shift_px(self, index):
        return 0.3 * index + 1e-6 * index**2

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            return self[int(key) : int(key) + 1][0]
        start, stop, _ = key.indices(self.n)
        index = np.arange(start, stop)
        x = np.arange(ROWS)[None, :] + (4 * self.n // 3 - self.shift_px(index)[:, None])
        k = np.floor(x).astype(int)
        f = x - k
        profile = (1 - f) * self.print_[k] + f * self.print_[k + 1]
        noise = np.random.default_rng([self.seed, start]).normal(0.0, 4.0, (index.size, ROWS, COLS))
        frames = 60 + 120 * profile[:, :, None] + noise
        frames[:, :, : ROD[0]] = 20
        frames[:, :, ROD[1] :] = 20
        return np.clip(frames, 0, 255).astype(np.uint8)


def memory_run(size_gb: float, preset: str) -> None:
    """Peak resident memory of `track` on a recording of ``size_gb`` GiB read in chunks."""
    import resource

    from velocimetry import track

    n = int(size_gb * 2**30 // (ROWS * COLS))
    recording = VirtualRecording(n)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = track(recording, frame_interval_s=1e-4, cm_per_px=0.01, preset=preset, chunk_frames=128)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"memory: {preset} on {n} frames ({n * ROWS * COLS / 2**30:.2f} GiB uint8, chunks of 128 frames): "
          f"peak RSS {peak:.0f} MiB (process before: {before:.0f} MiB; includes the frame generator), "
          f"{time.perf_counter() - start:.0f} s, {tr.valid.mean():.3f} valid")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench-output", help="directory for the PNG")
    parser.add_argument("--quick", action="store_true", help="one scene per family, 600 frames (< 2 minutes)")
    parser.add_argument("--frames", type=int, default=None, help="frames per scene (default 2000; quick 600)")
    parser.add_argument("--scenes", nargs="*", default=None, help="scene names (default: all)")
    parser.add_argument("--long-frames", type=int, default=0,
                        help=f"also {LONG_SCENE} at this many frames (e.g. 20000; its own family in the table)")
    parser.add_argument("--seed", type=int, default=20261215)
    parser.add_argument("--openpiv-pairs", type=int, default=None, help="pairs for OpenPIV (slow; default 300, quick 60; 0: no OpenPIV rows)")
    parser.add_argument("--markdown", action="store_true", help="also print the README table")
    parser.add_argument("--grating", action="store_true", help="also the perfect-grating tables (pairs, drift, aliasing)")
    parser.add_argument("--pairs", type=int, default=1000, help="(--grating) frames of the accuracy set")
    parser.add_argument("--drift-frames", type=int, default=10000, help="(--grating) frames of the drift set")
    parser.add_argument("--pitch", type=float, default=PITCH, help="(--grating) pitch in px")
    parser.add_argument("--aliasing-frames", type=int, default=200, help="(--grating) frames per aliasing run")
    parser.add_argument("--memory-gb", type=float, default=0.0,
                        help="only measure the peak memory of track on a generated recording this large (GiB)")
    parser.add_argument("--memory-preset", default="fast", help="(--memory-gb) preset")
    parser.add_argument("--honesty-seeds", nargs="*", type=int, default=None,
                        help="only the honesty of every preset on the scenes rendered at these seeds "
                             "(per scene and pooled per family)")
    parser.add_argument("--error-model-seeds", nargs="*", type=int, default=None,
                        help="only the stated error model (track(state_error_model=True)) against the truth on "
                             "the scenes rendered at these seeds, by the distance along the rod")
    parser.add_argument("--baseline", default=None,
                        help="a directory holding another velocimetry/ package (e.g. git archive HEAD velocimetry "
                             "| tar -x -C DIR): its presets are timed and measured beside these (rows '@base')")
    parser.add_argument("--presets", nargs="*", default=list(PRESETS), choices=list(PRESETS),
                        help="(realistic tables) the presets run (default: all)")
    parser.add_argument("--uint8", action="store_true",
                        help="(realistic tables) track the scenes' frames shifted to 8 bits (the 12-bit "
                             "scenes >> 4), the fast preset's speed target")
    parser.add_argument("--repeat", type=int, default=1,
                        help="runs of track per preset and scene, the fastest reported (the machine is shared)")
    args = parser.parse_args(argv)
    if args.openpiv_pairs is not None and args.openpiv_pairs < 0:
        parser.error(f"--openpiv-pairs must be >= 0 (0: no OpenPIV rows), got {args.openpiv_pairs}")
    if args.memory_gb:
        memory_run(args.memory_gb, args.memory_preset)
        return 0
    if args.frames is None:
        args.frames = 600 if args.quick else 2000
    if args.honesty_seeds:
        honesty_over_seeds(args)
        return 0
    if args.error_model_seeds:
        error_model_over_seeds(args)
        return 0
    if args.openpiv_pairs is None:
        args.openpiv_pairs = 60 if args.quick else 300
    rows = realistic_tables(args)
    path = frontier_png(rows, Path(args.out))
    print(f"wrote {path}")
    if args.markdown:
        print()
        standard = [r for r in rows if not r["scene"].endswith(f"x{args.long_frames}")] if args.long_frames else rows
        print(markdown_table(standard))
        if args.long_frames:
            print()
            print(f"{LONG_SCENE}, {args.long_frames:,} frames (89 % at rest):")
            print(markdown_table([r for r in rows if r["scene"].endswith(f"x{args.long_frames}")]))
    if args.grating:
        grating_tables(argparse.Namespace(**{**vars(args), "seed": 20261213}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
