"""``impactlab acquire``: record from a camera (or the synthetic one) to HDF5 or a trial.

Examples::

    impactlab acquire --camera synthetic --projectile steel_ball_2p54cm \\
        --medium glass_beads --drop-height 20 --output drop.h5
    impactlab acquire --camera file:frames/ --frame-rate 20000 --cm-per-px 0.0035 \\
        --store ./impactlab-data
    impactlab acquire --camera opencv:0 --frames 2000 --trigger motion --pre-trigger 200 \\
        --trigger-timeout 30 --require-camera --output run.h5

``--camera auto`` falls back to the synthetic camera when no real one answers
(dry runs rely on it) and says so: a banner on stderr, ``synthetic: true`` in
the summary and on the stored trial; ``--require-camera`` refuses instead.
Without ``--projectile``, footage from a real camera or a file records the
projectile as unknown (``impactlab trials edit`` sets it before ``fit``).
Exit codes: 0 recorded, 2 usage or input error (no camera, trigger timeout).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

from tqdm import tqdm

import acquisition
import fitting
from api.core import TrialMeta
from api.store import TrialStore

from ._errors import fail
from ._format import dumps
from ._options import add_catalogue, lab_catalogue

DEFAULT_SAMPLE = {"projectile": "steel_ball_2p54cm", "medium": "glass_beads", "drop_height": 20.0}
"""The synthetic camera's drop when none is given (the paper's steel ball into glass beads)."""
SYNTHETIC_HOLD_S = 0.002
"""Rest before release [s] the synthetic camera shows under ``--trigger motion``."""

HELP = "record frames (camera, file or synthetic drop) into an HDF5 file or a new stored trial"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--camera", default="auto", metavar="SOURCE",
                        help="auto | synthetic | opencv:N | opencv:VIDEO | file:PATH "
                             "(default auto: a real camera, else synthetic with a warning)")
    parser.add_argument("--projectile", default=None,
                        help="projectile slug of fitting.PROJECTILES (synthetic default "
                             "steel_ball_2p54cm; real cameras and files: unknown until given)")
    parser.add_argument("--medium", default=None,
                        help="medium slug of fitting.MEDIA (synthetic default glass_beads)")
    parser.add_argument("--drop-height", type=float, default=None, metavar="CM",
                        help="free-fall height above the surface [cm] (synthetic default 20)")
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
    parser.add_argument("--trigger-timeout", type=float, default=10.0, metavar="S",
                        help="give up when no trigger came within S seconds of recording "
                             "(frames at the frame rate; default 10)")
    parser.add_argument("--hold", type=float, default=None, metavar="S",
                        help="synthetic: the rod rests S seconds before release (default "
                             f"{SYNTHETIC_HOLD_S:g} under --trigger motion, else none)")
    parser.add_argument("--require-camera", action="store_true",
                        help="with --camera auto: fail instead of falling back to the "
                             "synthetic camera")
    parser.add_argument("--output", type=Path, default=None, metavar="FILE",
                        help="write the recording to this HDF5 file")
    parser.add_argument("--store", type=Path, default=None, metavar="DIR",
                        help="store the recording as a new trial in this trial store")
    add_catalogue(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")


def _fail(message: str) -> int:
    return fail("acquire", message)


SYNTHETIC_BANNER = (
    "=" * 72 + "\n"
    "impactlab acquire: NO REAL CAMERA: recording from the SYNTHETIC camera.\n"
    "These frames are a simulated drop, not a measurement; the trial is marked\n"
    "synthetic. Use --require-camera to refuse instead.\n" + "=" * 72)


def _sample(args: argparse.Namespace) -> dict:
    """Projectile, medium and drop height: given, the synthetic default, or unknown."""
    synthetic = args.camera in ("synthetic", "auto")
    catalogue = lab_catalogue(args)
    if args.projectile is not None and args.projectile not in catalogue.projectile_slugs():
        raise ValueError(f"unknown --projectile {args.projectile!r}; one of "
                         f"{catalogue.projectile_slugs()}")
    if args.medium is not None and args.medium not in catalogue.medium_slugs():
        raise ValueError(f"unknown --medium {args.medium!r}; one of {catalogue.medium_slugs()}")
    given = {"projectile": args.projectile, "medium": args.medium,
             "drop_height": args.drop_height}
    if synthetic:
        given = {key: DEFAULT_SAMPLE[key] if value is None else value
                 for key, value in given.items()}
    # a lab catalogue's materials go to the camera as objects (the paper's as slugs)
    given["projectile_ref"] = given["projectile"] if given["projectile"] in (
        None, *fitting.PROJECTILES) else catalogue.projectile(given["projectile"]).to_fitting()
    given["medium_ref"] = given["medium"] if given["medium"] in (
        None, *fitting.MEDIA) else catalogue.medium(given["medium"]).to_fitting()
    return given


def _hold_start_s(args: argparse.Namespace, sample: dict) -> float | None:
    """The synthetic camera's ``t_start_s`` that shows the rod at rest for ``--hold`` s."""
    hold = args.hold if args.hold is not None else (
        SYNTHETIC_HOLD_S if args.trigger == "motion" else None)
    if hold is None:
        return None
    if not hold >= 0:
        raise ValueError(f"--hold must be >= 0, got {hold}")
    v0 = math.sqrt(2.0 * fitting.G_CM_S2 * float(sample["drop_height"]))
    return -(v0 / fitting.G_CM_S2) - float(hold)  # contact at t = 0, release at -v0/g


def _camera_options(args: argparse.Namespace) -> dict:
    sample = _sample(args)
    options = {"projectile": sample["projectile_ref"], "medium": sample["medium_ref"],
               "free_fall_cm": sample["drop_height"]}
    synthetic = args.camera in ("synthetic", "auto")
    if synthetic:
        options["frame_rate_hz"] = args.frame_rate or 20_000.0
        options["seed"] = args.seed
        start = _hold_start_s(args, sample)
        if start is not None:
            options["t_start_s"] = start
        for name, value in (("exposure_s", args.exposure), ("bit_depth", args.bit_depth),
                            ("rows", args.rows), ("cols", args.cols)):
            if value is not None:
                options[name] = value
    elif args.frame_rate is not None:
        options["frame_rate_hz"] = args.frame_rate
    if not args.camera.startswith("synthetic"):
        options["cm_per_px"] = args.cm_per_px
        options["stripe_pitch_cm"] = args.stripe_pitch
    if not synthetic and args.projectile is None:
        # the file's own sample, or unknown (_mark_unknown), never a default steel ball
        options = {k: v for k, v in options.items()
                   if k not in ("projectile", "medium", "free_fall_cm")}
    if args.camera == "auto":
        # the real-camera part of auto ignores the synthetic-only options
        options = {k: v for k, v in options.items() if v is not None}
    return options


def _mark_unknown(recording, args: argparse.Namespace) -> None:
    """A recording whose sample names no projectile says "unknown" (with what was given)."""
    sample = recording.meta.setdefault("sample", {})
    if not sample.get("projectile"):
        sample["projectile"] = "unknown"
        for key, value in (("medium", args.medium), ("free_fall_cm", args.drop_height)):
            if value is not None and sample.get(key) is None:
                sample[key] = value


def _is_synthetic(camera) -> bool:
    return isinstance(camera, acquisition.SyntheticCamera) or str(
        getattr(camera, "source", "")).startswith("synthetic")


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
        "synthetic": str(meta.get("source") or "").startswith("synthetic"),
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
    if not args.trigger_timeout > 0:
        return _fail(f"--trigger-timeout must be > 0 seconds, got {args.trigger_timeout}")
    if args.require_camera and args.camera == "synthetic":
        return _fail("--require-camera contradicts --camera synthetic")
    progress_bar = None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            camera = acquisition.open_camera(args.camera, **_camera_options(args))
        if _is_synthetic(camera) and args.camera == "auto" and args.require_camera:
            camera.close()
            reasons = "; ".join(str(w.message) for w in caught)
            return _fail("no real camera answered and --require-camera forbids the synthetic"
                         " fallback" + (f" ({reasons})" if reasons else ""))
        for warning in caught:
            print(f"impactlab acquire: warning: {warning.message}", file=sys.stderr)
        if _is_synthetic(camera) and args.camera == "auto":
            print(SYNTHETIC_BANNER, file=sys.stderr)
        with camera:
            if args.exposure is not None and args.camera not in ("synthetic", "auto"):
                camera.configure(exposure_s=args.exposure)
            if args.trigger == "motion":
                rate = getattr(camera, "frame_rate_hz", None) or args.frame_rate
                if not rate:
                    return _fail("--trigger motion needs the frame rate to time out; give "
                                 "--frame-rate")
                timeout_frames = max(1, math.ceil(args.trigger_timeout * float(rate)))
                camera.arm(trigger=acquisition.MotionTrigger(), pre_trigger_frames=args.pre_trigger,
                           timeout_frames=timeout_frames)
            if not args.no_progress:

                progress_bar = tqdm(total=args.frames, unit="frame", desc="acquire",
                                    file=sys.stderr, leave=False)

            def progress(done: int, total: int) -> None:
                if progress_bar is not None:
                    progress_bar.total = total
                    progress_bar.update(done - progress_bar.n)

            try:
                recording = camera.record(args.frames, progress=progress)
            except acquisition.TriggerTimeout as error:
                return _fail(f"no motion trigger within --trigger-timeout {args.trigger_timeout:g} s"
                             f" ({error}); is the rod in view and released?")
    except (acquisition.CameraUnavailable, acquisition.RecordingFormatError,
            FileNotFoundError, ValueError, TypeError) as error:
        return _fail(str(error))
    finally:
        if progress_bar is not None:
            progress_bar.close()
    if not _is_synthetic(camera):
        _mark_unknown(recording, args)
    sample = recording.meta.setdefault("sample", {})
    for key in ("projectile", "medium"):  # lab slugs, not the objects' names
        if getattr(args, key) is not None:
            sample[key] = getattr(args, key)
    if args.output is not None:
        recording.save(args.output)
    summary = _summary(recording, args)
    if args.store is not None:

        store = TrialStore(args.store)
        trial_id = store.create_trial(TrialMeta.from_recording(recording).to_dict())
        store.put_recording(trial_id, recording)
        summary["trial_id"] = trial_id
        summary["store"] = str(args.store)
    if args.json:
        print(dumps(summary))
    else:
        where = ", ".join(filter(None, [summary["output"], summary.get("trial_id") and
                                        f"trial {summary['trial_id']} in {args.store}"]))
        print(f"recorded {summary['n_frames']} frames {tuple(summary['shape'])} "
              f"{summary['dtype']} from {summary['source']}"
              f"{' (SYNTHETIC)' if summary['synthetic'] else ''} "
              f"(dropped {summary['dropped_frames']}) -> {where}")
        if "truth" in summary:
            truth = summary["truth"]
            print(f"truth: v0 = {truth['v0_cm_s']:.2f} cm/s, k = {truth['k']:.4g} g/s^2, "
                  f"d1 = {truth['d1']:.4g} cm, final depth = {truth['final_depth_cm']:.4f} cm")
        if (recording.meta.get("sample") or {}).get("projectile") in (None, "unknown"):
            print("projectile unknown: set it with `impactlab trials edit TRIAL --projectile ...`"
                  " before `impactlab fit`")
    return 0
