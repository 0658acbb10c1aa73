"""``impactlab process``: velocimetry on recording files or stored trials.

A TARGET that is an existing file is read with ``acquisition.read_recording``
and tracked with its own calibration; any other TARGET is a trial id in the
store (``--data-dir``), which gets a new track version.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import acquisition
from api.core import StoreError
from api.pipeline import process_trial, track_as_dict, track_recording
from api.store import TrialStore

from ._format import dumps, format_number, format_table
from ._options import add_json, add_targets, data_dir, fail, track_settings

HELP = "Track the striped rod in recordings (files) or stored trials (adds a track version)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_targets(parser)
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


def _process_file(path: Path, settings: dict, cm_per_px) -> dict:

    track = track_recording(acquisition.read_recording(path), settings,
                           calibration={"cm_per_px": float(cm_per_px)} if cm_per_px else None)
    return {"target": str(path), "kind": "file", "summary": summarize_track(track_as_dict(track)),
            "track": track.to_dict()}


def _process_trial(store, trial_id: str, settings: dict) -> dict:

    version = process_trial(store, trial_id, settings=settings)
    track = store.read_track(trial_id, version)
    return {"target": trial_id, "kind": "trial", "track_version": version,
            "summary": summarize_track(track), "track": track}


def run(args: argparse.Namespace) -> int:

    try:
        settings = track_settings(args)
    except ValueError as error:
        return fail("process", str(error))
    store = None
    results = []
    for target in args.targets:
        try:
            if Path(target).is_file():
                results.append(_process_file(Path(target), settings, args.cm_per_px))
            else:
                if store is None:
                    directory = data_dir(args)
                    if not (directory / "index.sqlite").is_file():
                        return fail("process", f"{target!r} is not a file and there is no trial store at {directory}")
                    store = TrialStore(directory)
                results.append(_process_trial(store, target, settings))
        except (StoreError, ValueError, OSError) as error:
            return fail("process", f"{target}: {error}", code=1)
    if args.json:
        print(dumps(results if len(results) > 1 else results[0]))
        return 0
    rows = [{
        "target": r["target"], "version": r.get("track_version", "-"),
        "frames": r["summary"]["n_frames"], "valid": r["summary"]["n_valid"],
        "z range [cm]": f"{format_number(r['summary']['z_min_cm'])} .. {format_number(r['summary']['z_max_cm'])}",
        "max |v| [cm/s]": format_number(r["summary"]["max_speed_cm_s"]),
    } for r in results]
    print(format_table(rows, ["target", "version", "frames", "valid", "z range [cm]", "max |v| [cm/s]"]))
    return 0
