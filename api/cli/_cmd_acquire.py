"""``impactlab acquire``: record from a camera (or the synthetic one) to HDF5 or a trial.

Examples::

    impactlab acquire --camera synthetic --projectile steel_ball_2p54cm \\
        --medium glass_beads --drop-height 20 --output drop.h5
    impactlab acquire --camera file:frames/ --frame-rate 20000 --cm-per-px 0.0035 \\
        --store ./impactlab-data
    impactlab acquire --camera opencv:0 --frames 2000 --trigger motion --pre-trigger 200 \\
        --output run.h5
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from tqdm import tqdm

import acquisition
from api.campaign import trial_meta_from_recording
from api.store import TrialStore

HELP = "record frames (camera, file or synthetic drop) into an HDF5 file or a new stored trial"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--camera", default="auto", metavar="SOURCE",
                        help="auto | synthetic | opencv:N | opencv:VIDEO | file:PATH "
                             "(default auto: a real camera, else synthetic with a warning)")
    parser.add_argument("--projectile", default="steel_ball_2p54cm",
                        help="projectile slug of fitting.PROJECTILES (default steel_ball_2p54cm)")
    parser.add_argument("--medium", default="glass_beads",
                        help="medium slug of fitting.MEDIA (default glass_beads)")
    parser.add_argument("--drop-height", type=float, default=20.0, metavar="CM",
                        help="free-fall height above the surface [cm] (default 20)")
    parser.add_argument("--frames", type=int, default=None, metavar="N",
                        help="frames to record (after the trigger when triggered); default: "
                             "the whole drop (synthetic) or the whole file")
    parser.add_argument("--frame-rate", type=float, default=None, metavar="HZ",
                        help="frame rate [Hz] (synthetic default 20000; required for image files)")
    parser.add_argument("--exposure", type=float, default=None, metavar="S",
                        help="exposure time [s] (synthetic default: half the frame interval)")
    parser.add_argument("--bit-depth", type=int, default=None, choices=(8, 10, 12, 16))
    parser.add_argument("--rows", type=int, default=None, help="synthetic frame rows (default 512)")
    parser.add_argument("--cols", type=int, default=None, help="synthetic frame columns (default 48)")
    parser.add_argument("--seed", type=int, default=0, help="synthetic camera seed (default 0)")
    parser.add_argument("--cm-per-px", type=float, default=None,
                        help="image scale of a real camera or file [cm/px]")
    parser.add_argument("--stripe-pitch", type=float, default=None, metavar="CM",
                        help="stripe pitch on the rod [cm] (real cameras, files)")
    parser.add_argument("--trigger", choices=("none", "motion"), default="none",
                        help="motion: wait until the rod starts moving (software trigger)")
    parser.add_argument("--pre-trigger", type=int, default=0, metavar="N",
                        help="frames kept before the trigger (ring buffer)")
    parser.add_argument("--output", type=Path, default=None, metavar="FILE",
                        help="write the recording to this HDF5 file")
    parser.add_argument("--store", type=Path, default=None, metavar="DIR",
                        help="store the recording as a new trial in this trial store")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")


def _fail(message: str) -> int:
    print(f"impactlab acquire: error: {message}", file=sys.stderr)
    return 2


def _camera_options(args: argparse.Namespace) -> dict:
    options = {"projectile": args.projectile, "medium": args.medium,
               "free_fall_cm": args.drop_height}
    synthetic = args.camera in ("synthetic", "auto")
    if synthetic:
        options["frame_rate_hz"] = args.frame_rate or 20_000.0
        options["seed"] = args.seed
        for name, value in (("exposure_s", args.exposure), ("bit_depth", args.bit_depth),
                            ("rows", args.rows), ("cols", args.cols)):
            if value is not None:
                options[name] = value
    elif args.frame_rate is not None:
        options["frame_rate_hz"] = args.frame_rate
    if not args.camera.startswith("synthetic"):
        options["cm_per_px"] = args.cm_per_px
        options["stripe_pitch_cm"] = args.stripe_pitch
    if args.camera == "auto":
        # the real-camera part of auto ignores the synthetic-only options
        options = {k: v for k, v in options.items() if v is not None}
    return options


def _summary(recording, args) -> dict:
    meta = recording.meta
    summary = {
        "source": meta.get("source"),
        "n_frames": len(recording),
        "shape": list(recording.frames.shape[1:]),
        "dtype": str(recording.frames.dtype),
        "frame_rate_hz": meta.get("frame_rate_hz"),
        "dropped_frames": meta.get("dropped_frames"),
        "timestamp_source": meta.get("timestamp_source"),
        "cm_per_px": meta.get("cm_per_px"),
        "notes": meta.get("notes"),
        "output": None if args.output is None else str(args.output),
    }
    truth = meta.get("truth")
    if truth:
        summary["truth"] = {k: truth.get(k) for k in ("v0_cm_s", "k", "d1", "mass_g",
                                                      "final_depth_cm", "t_contact_s", "snr")}
    return summary


def run(args: argparse.Namespace) -> int:

    if args.output is None and args.store is None:
        return _fail("give --output FILE and/or --store DIR")
    if args.frames is not None and args.frames < 1:
        return _fail(f"--frames must be >= 1, got {args.frames}")
    progress_bar = None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            camera = acquisition.open_camera(args.camera, **_camera_options(args))
        for warning in caught:
            print(f"impactlab acquire: warning: {warning.message}", file=sys.stderr)
        with camera:
            if args.exposure is not None and args.camera not in ("synthetic", "auto"):
                camera.configure(exposure_s=args.exposure)
            if args.trigger == "motion":
                camera.arm(trigger=acquisition.MotionTrigger(), pre_trigger_frames=args.pre_trigger)
            if not args.no_progress:

                progress_bar = tqdm(total=args.frames, unit="frame", desc="acquire",
                                    file=sys.stderr, leave=False)

            def progress(done: int, total: int) -> None:
                if progress_bar is not None:
                    progress_bar.total = total
                    progress_bar.update(done - progress_bar.n)

            recording = camera.record(args.frames, progress=progress)
    except (acquisition.CameraUnavailable, acquisition.RecordingFormatError,
            acquisition.TriggerTimeout, FileNotFoundError, ValueError, TypeError) as error:
        return _fail(str(error))
    finally:
        if progress_bar is not None:
            progress_bar.close()
    if args.output is not None:
        recording.save(args.output)
    summary = _summary(recording, args)
    if args.store is not None:

        store = TrialStore(args.store)
        trial_id = store.create_trial(trial_meta_from_recording(recording))
        store.put_recording(trial_id, recording)
        summary["trial_id"] = trial_id
        summary["store"] = str(args.store)
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        where = ", ".join(filter(None, [summary["output"], summary.get("trial_id") and
                                        f"trial {summary['trial_id']} in {args.store}"]))
        print(f"recorded {summary['n_frames']} frames {tuple(summary['shape'])} "
              f"{summary['dtype']} from {summary['source']} "
              f"(dropped {summary['dropped_frames']}) -> {where}")
        if "truth" in summary:
            truth = summary["truth"]
            print(f"truth: v0 = {truth['v0_cm_s']:.2f} cm/s, k = {truth['k']:.4g} g/s^2, "
                  f"d1 = {truth['d1']:.4g} cm, final depth = {truth['final_depth_cm']:.4f} cm")
    return 0
