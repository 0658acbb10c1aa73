"""``impactlab fit``: fit the force law (k, d1) to recording files or stored trials.

A TARGET that is an existing file is tracked (``--preset``/``--set``), its
impact located and v(depth) fitted with Eq. (2); any other TARGET is a trial id
in the store, whose track (latest or ``--track-version``) gets a new fit
version. ``--joint`` also fits all targets together (k and d1 shared).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import acquisition
import fitting
from api.core import StoreError
from api.pipeline import (
    fit_segment,
    fit_stored_trial,
    fit_stored_trials,
    recording_mass_g,
    track_recording,
)
from api.store import TrialStore

from ._format import dumps, format_number, format_table, format_with_error
from ._options import add_json, add_targets, data_dir, fail, track_settings

HELP = "Fit k and d1 of the force law to recordings (files) or stored trials."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_targets(parser)
    parser.add_argument("--track-version", type=int, default=None,
                        help="stored trials: fit this track version (default latest)")
    parser.add_argument("--model", default="auto",
                        help="fit model: auto, or the terms (e.g. inertial+friction)")
    parser.add_argument("--mass-g", type=float, default=None,
                        help="files: projectile mass [g] when the recording lacks it")
    parser.add_argument("--joint", action="store_true",
                        help="also fit all targets jointly (same projectile and medium)")
    add_json(parser)


def _fit_file(path: Path, args, settings) -> dict:

    recording = acquisition.read_recording(path)
    mass_g = args.mass_g if args.mass_g is not None else recording_mass_g(recording)
    if mass_g is None:
        raise ValueError("the recording has no projectile mass; give --mass-g")
    track = track_recording(recording, settings,
                            calibration={"cm_per_px": float(args.cm_per_px)} if args.cm_per_px else None)
    fit, segment, impact = fit_segment(track, mass_g=mass_g, model=args.model)
    truth = recording.meta.get("truth") or {}
    return {
        "target": str(path), "kind": "file", "mass_g": mass_g,
        "fit": {**fit.to_dict(), "impact": impact, "n_points": int(segment["depth_cm"].size)},
        "truth": {key: truth.get(key) for key in ("k", "d1", "v0_cm_s", "final_depth_cm")
                  if key in truth},
        "_segment": segment,
    }


def _fit_trial(store, trial_id: str, args) -> dict:

    version = fit_stored_trial(store, trial_id, track_version=args.track_version, model=args.model)
    fit = store.read_fit(trial_id, version)
    truth = store.read_trial(trial_id)["meta"].get("truth") or {}
    return {"target": trial_id, "kind": "trial", "fit_version": version, "mass_g": fit.get("mass_g"),
            "fit": fit, "truth": {key: truth.get(key) for key in ("k", "d1") if key in truth}}


def _joint(results, store, args) -> dict:

    if all(r["kind"] == "trial" for r in results):
        return fit_stored_trials(store, [r["target"] for r in results],
                                 track_versions={r["target"]: r["fit"]["track_version"] for r in results},
                                 model=args.model)
    if any(r["kind"] == "trial" for r in results):
        raise ValueError("--joint needs all targets to be files or all to be trial ids")
    masses = {round(float(r["mass_g"]), 9) for r in results}
    if len(masses) != 1:
        raise ValueError("--joint needs one projectile mass for all targets")
    segments = [(r["_segment"]["depth_cm"], r["_segment"]["speed_cm_s"], r["_segment"]["speed_err_cm_s"],
                 r["_segment"].get("depth_err_cm")) for r in results]
    return fitting.fit_trials(segments, m=masses.pop(), model=args.model).to_dict()


def run(args: argparse.Namespace) -> int:

    try:
        settings = track_settings(args)
    except ValueError as error:
        return fail("fit", str(error))
    store, results = None, []
    try:
        for target in args.targets:
            if Path(target).is_file():
                results.append(_fit_file(Path(target), args, settings))
                continue
            if store is None:
                directory = data_dir(args)
                if not (directory / "index.sqlite").is_file():
                    return fail("fit", f"{target!r} is not a file and there is no trial store at {directory}")
                store = TrialStore(directory)
            results.append(_fit_trial(store, target, args))
        joint = _joint(results, store, args) if args.joint else None
    except (StoreError, ValueError, OSError) as error:
        return fail("fit", str(error), code=1)
    for result in results:
        result.pop("_segment", None)
    if args.json:
        payload = {"fits": results} if len(results) > 1 or joint else results[0]
        if joint is not None:
            payload["joint"] = joint
        print(dumps(payload))
        return 0
    rows = []
    for r in results:
        fit, stderr = r["fit"], r["fit"].get("stderr") or {}
        rows.append({
            "target": r["target"], "model": fit.get("model"),
            "v0 [cm/s]": format_with_error(fit.get("v0"), stderr.get("v0")),
            "k [g/s^2]": format_with_error(fit.get("k"), stderr.get("k")),
            "d1 [cm]": format_with_error(fit.get("d1"), stderr.get("d1")),
            "k truth": format_number(r["truth"].get("k")), "d1 truth": format_number(r["truth"].get("d1")),
            "depth [cm]": format_number((fit.get("impact") or {}).get("depth_cm")),
        })
    print(format_table(rows, ["target", "model", "v0 [cm/s]", "k [g/s^2]", "d1 [cm]",
                              "k truth", "d1 truth", "depth [cm]"]))
    if joint is not None:
        stderr = joint.get("stderr") or {}
        print(f"\njoint: k = {format_with_error(joint.get('k'), stderr.get('k'))} g/s^2, "
              f"d1 = {format_with_error(joint.get('d1'), stderr.get('d1'))} cm, "
              f"consistent: {joint.get('consistent')}")
    return 0
