"""``impactlab process``: velocimetry on recording files or stored trials.

A TARGET that is an existing file is read with ``acquisition.read_recording``
and tracked with its own calibration; any other TARGET is a trial id in the
store (``--data-dir``), which gets a new track version.

Every track carries a verdict (``status``: ok, warning, failed; ``reasons``:
aliasing risk, frame rate implausible for the motion, too few samples,
synthetic source), shown in the table. ``--json`` prints
``{"results": [{"target", "kind", "status", "reasons", "summary", "track", ...}]}``
whatever the number of targets. Exit codes: 0 every track ok or warning,
1 some target failed, 2 usage or input error.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import acquisition
from api.core import StoreError, TrialMeta
from api.pipeline import judge_track, process_trial, track_as_dict, track_recording
from api.store import TrialStore

from ._export import SERIES, locate_contact, track_csv
from ._format import dumps, exit_status, format_number, format_reasons, format_table, verdict_cell
from ._options import add_json, add_targets, as_flags, data_dir, fail, track_settings

HELP = "Track the striped rod in recordings (files) or stored trials (adds a track version)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_targets(parser)
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="files: also write <name>-track.csv (z from the surface once the "
                             "contact is located) and <name>-track.json (track and verdict)")
    add_json(parser)


def summarize_track(arrays: dict) -> dict:
    """Frames, valid frames, z range and peak speed of a track (dict of arrays)."""
    valid = np.asarray(arrays["valid"], dtype=bool)
    z = np.asarray(arrays["z_cm"], dtype=float)[valid]
    v = np.asarray(arrays["v_cm_s"], dtype=float)[valid]
    finite_v = v[np.isfinite(v)]
    return {
        "n_frames": int(valid.size),
        "n_valid": int(valid.sum()),
        "z_min_cm": float(np.min(z)) if z.size else None,
        "z_max_cm": float(np.max(z)) if z.size else None,
        "max_speed_cm_s": float(np.max(np.abs(finite_v))) if finite_v.size else None,
    }


def _save(result: dict, path: Path, out: Path) -> None:
    """Write a file target's track as CSV and JSON into ``out``; record where."""
    out.mkdir(parents=True, exist_ok=True)
    track = {**result["track"]}
    arrays = {name: np.array([np.nan if v is None else v for v in track[name]], dtype=float)
              for name in (*SERIES,)}
    arrays["valid"] = np.asarray(track["valid"], dtype=bool)
    arrays["settings"] = track.get("settings") or {}
    impact = locate_contact(arrays)
    csv_path, json_path = out / f"{path.stem}-track.csv", out / f"{path.stem}-track.json"
    csv_path.write_text(track_csv(arrays, impact), encoding="utf-8")
    json_path.write_text(dumps({key: value for key, value in result.items()}), encoding="utf-8")
    result["files"] = [str(csv_path), str(json_path)]
    result["z_origin"] = "surface" if impact else "first_frame"


def _process_file(path: Path, settings: dict, cm_per_px) -> dict:

    recording = acquisition.read_recording(path)
    calibration = {"cm_per_px": float(cm_per_px)} if cm_per_px else None
    track = track_recording(recording, settings, calibration=calibration)
    verdict = judge_track(track, recording, TrialMeta.from_recording(recording).to_dict(),
                          calibration).to_dict()
    return {"target": str(path), "kind": "file", **verdict,
            "summary": summarize_track(track_as_dict(track)), "track": track.to_dict()}


def _process_trial(store, trial_id: str, settings: dict) -> dict:

    version = process_trial(store, trial_id, settings=settings)
    track = store.read_track(trial_id, version)
    verdict = track.get("verdict") or {}
    return {"target": trial_id, "kind": "trial", "status": verdict.get("status"),
            "reasons": verdict.get("reasons") or [], "track_version": version,
            "summary": summarize_track(track), "track": track}


def run(args: argparse.Namespace) -> int:

    try:
        settings = track_settings(args)
    except ValueError as error:
        return fail("process", str(error))
    store = None
    results = []
    for target in args.targets:
        is_file = Path(target).is_file()
        try:
            if is_file:
                results.append(_process_file(Path(target), settings, args.cm_per_px))
                if args.out is not None:
                    _save(results[-1], Path(target), args.out)
            else:
                if store is None:
                    directory = data_dir(args)
                    if not (directory / "index.sqlite").is_file():
                        return fail("process", f"{target!r} is not a file and there is no trial store at {directory}")
                    store = TrialStore(directory)
                results.append(_process_trial(store, target, settings))
        except (StoreError, ValueError, OSError, acquisition.RecordingFormatError) as error:
            message = as_flags(str(error))
            results.append({"target": target, "kind": "file" if is_file else "trial",
                            "status": "failed", "error": message, "summary": None,
                            "reasons": [{"code": "not_tracked", "severity": "failed",
                                         "message": message}]})
    if args.json:
        print(dumps({"results": results}))
        return exit_status(results)
    rows = []
    for r in results:
        summary = r["summary"] or {}
        rows.append({
            "target": r["target"], "version": r.get("track_version", "-"),
            "status": verdict_cell(r),
            "frames": summary.get("n_frames", "-"), "valid": summary.get("n_valid", "-"),
            "z range [cm]": (f"{format_number(summary.get('z_min_cm'))} .. "
                             f"{format_number(summary.get('z_max_cm'))}"),
            "max |v| [cm/s]": format_number(summary.get("max_speed_cm_s")),
        })
    print(format_table(rows, ["target", "version", "status", "frames", "valid", "z range [cm]",
                              "max |v| [cm/s]"]))
    reasons = format_reasons(results)
    if reasons:
        print("\n" + reasons)
    return exit_status(results)
