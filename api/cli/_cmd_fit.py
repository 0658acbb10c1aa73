"""``impactlab fit``: fit the force law (k, d1) to recording files or stored trials.

A TARGET that is an existing file is tracked (``--preset``/``--set``), its
impact located and v(depth) fitted with Eq. (2); any other TARGET is a trial id
in the store, whose track (latest or ``--track-version``) is fitted (a new
fit version, unless an identical fit of the same track version, model and
metadata version is stored: that one is shown, ``"reused": true``). ``--joint`` also fits all
targets together (k and d1 shared).

Every fit carries a verdict (``status``: ok, warning, failed; ``reasons``),
shown in the table. ``--json`` prints one object whatever the number of
targets: ``{"results": [{"target", "kind", "status", "reasons", "fit", ...}],
"joint": {...} or null}``, fits in the units-in-names vocabulary (``k_g_s2``,
``d1_cm``, ``v0_cm_s``, ``f0_dyn``; :func:`api.core.fit_json`). Exit codes: 0 every fit ok or warning, 1 some
target failed (verdict failed or not fitted), 2 usage or input error.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import acquisition
import fitting
from api.core import StoreError, TrialMeta, fit_json, restore_nonfinite
from api.pipeline import (
    fit_stored_trial,
    fit_stored_trials,
    judge_track,
    judged_fit,
    recording_mass_g,
    track_recording,
)
from api.store import TrialStore

from ._format import (dumps, exit_status, format_number, format_reasons, format_table,
                      format_with_error, verdict_cell)
from ._options import (EXIT_USAGE, add_catalogue, add_json, add_targets, as_flags, data_dir,
                       fail, lab_catalogue, track_settings)

HELP = "Fit k and d1 of the force law to recordings (files) or stored trials."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_targets(parser)
    parser.add_argument("--track-version", type=int, default=None,
                        help="stored trials: fit this track version (default latest)")
    parser.add_argument("--model", default="auto",
                        help="fit model: auto, or the terms (e.g. inertial+friction)")
    parser.add_argument("--mass-g", type=float, default=None,
                        help="files: projectile mass [g] when the recording lacks it")
    parser.add_argument("--projectile", default=None,
                        help="files: the projectile (paper's or --catalogue slug) when the "
                             "recording lacks its mass")
    add_catalogue(parser)
    parser.add_argument("--joint", action="store_true",
                        help="also fit all targets jointly (same projectile and medium)")
    add_json(parser)


def _fit_file(path: Path, args, settings) -> dict:

    recording = acquisition.read_recording(path)
    mass_g = args.mass_g
    if mass_g is None and args.projectile is not None:
        mass_g = lab_catalogue(args).projectile(args.projectile).mass_g
    if mass_g is None:
        mass_g = recording_mass_g(recording)
    if mass_g is None:
        raise ValueError("the recording has no projectile mass; give --mass-g or --projectile")
    calibration = {"cm_per_px": float(args.cm_per_px)} if args.cm_per_px else None
    track = track_recording(recording, settings, calibration=calibration)
    meta = TrialMeta.from_recording(recording).to_dict()
    verdict = judge_track(track, recording, meta, calibration)
    fit, segment = judged_fit(track, mass_g=mass_g, model=args.model,
                              recording_meta={**recording.meta, **(calibration or {})},
                              free_fall_cm=(recording.meta.get("sample") or {}).get("free_fall_cm"),
                              track_verdict=verdict.to_dict())
    truth = recording.meta.get("truth") or {}
    return {
        "target": str(path), "kind": "file", "status": fit["status"], "reasons": fit["reasons"],
        "mass_g": mass_g, "fit": fit_json(fit),
        "truth": fit_json({key: truth.get(key) for key in ("k", "d1", "v0_cm_s", "final_depth_cm")
                           if key in truth}),
        "_segment": segment,
    }


def _fit_trial(store, trial_id: str, args) -> dict:

    before = set(store.list_fits(trial_id))
    version = fit_stored_trial(store, trial_id, track_version=args.track_version, model=args.model)
    fit = store.read_fit(trial_id, version)
    truth = store.read_trial(trial_id)["meta"].get("truth") or {}
    return {"target": trial_id, "kind": "trial", "status": fit.get("status"),
            "reasons": fit.get("reasons") or [], "fit_version": version,
            "reused": version in before,
            "mass_g": fit.get("mass_g"), "fit": fit,
            "truth": fit_json({key: truth.get(key) for key in ("k", "d1") if key in truth})}


def _not_fitted(target: str, kind: str, error: Exception) -> dict:
    message = as_flags(str(error))
    return {"target": target, "kind": kind, "status": "failed",
            "reasons": [{"code": "not_fitted", "severity": "failed", "message": message}],
            "error": message, "fit": None, "truth": {}}


def _joint(results, store, args) -> dict:

    if all(r["kind"] == "trial" for r in results):
        return fit_stored_trials(store, [r["target"] for r in results],
                                 track_versions={r["target"]: r["fit"]["track_version"]
                                                 for r in results},
                                 model=args.model)
    if any(r["kind"] == "trial" for r in results):
        raise ValueError("--joint needs all targets to be files or all to be trial ids")
    masses = {round(float(r["mass_g"]), 9) for r in results}
    if len(masses) != 1:
        raise ValueError("--joint needs one projectile mass for all targets")
    segments = [(r["_segment"]["depth_cm"], r["_segment"]["speed_cm_s"],
                 r["_segment"]["speed_err_cm_s"], r["_segment"].get("depth_err_cm"))
                for r in results]
    return fitting.fit_trials(segments, m=masses.pop(), model=args.model)


def run(args: argparse.Namespace) -> int:

    try:
        settings = track_settings(args)
    except ValueError as error:
        return fail("fit", str(error))
    store, results = None, []
    for target in args.targets:
        is_file = Path(target).is_file()
        try:
            if is_file:
                results.append(_fit_file(Path(target), args, settings))
                continue
            if store is None:
                directory = data_dir(args)
                if not (directory / "index.sqlite").is_file():
                    return fail("fit", f"{target!r} is not a file and there is no trial store "
                                       f"at {directory}")
                store = TrialStore(directory)
            results.append(_fit_trial(store, target, args))
        except (StoreError, ValueError, OSError, acquisition.RecordingFormatError) as error:
            results.append(_not_fitted(target, "file" if is_file else "trial", error))
    joint = None
    if args.joint and all(r["fit"] is not None for r in results):  # else: the failures say why
        try:
            joint = fit_json(_joint(results, store, args))
        except (StoreError, ValueError) as error:
            return fail("fit", str(error), EXIT_USAGE)
    for result in results:
        result.pop("_segment", None)
    if args.json:
        return _print_json(results, joint, exit_status(results))
    rows = []
    for r in results:
        fit = restore_nonfinite(r["fit"] or {})  # a stored d1 = inf shows as inf, not "-"
        stderr = fit.get("stderr") or {}
        rows.append({
            "target": r["target"], "status": verdict_cell(r), "model": fit.get("model", "-"),
            "v0 [cm/s]": format_with_error(fit.get("v0_cm_s"), stderr.get("v0_cm_s")),
            "k [g/s^2]": format_with_error(fit.get("k_g_s2"), stderr.get("k_g_s2")),
            "d1 [cm]": format_with_error(fit.get("d1_cm"), stderr.get("d1_cm")),
            "k truth": format_number(r["truth"].get("k_g_s2")),
            "d1 truth": format_number(r["truth"].get("d1_cm")),
            "depth [cm]": format_number((fit.get("impact") or {}).get("depth_cm")),
        })
    print(format_table(rows, ["target", "status", "model", "v0 [cm/s]", "k [g/s^2]", "d1 [cm]",
                              "k truth", "d1 truth", "depth [cm]"]))
    reasons = format_reasons(results)
    if reasons:
        print("\n" + reasons)
    if joint is not None:
        joint = restore_nonfinite(joint)
        stderr = joint.get("stderr") or {}
        print(f"\njoint: k = {format_with_error(joint.get('k_g_s2'), stderr.get('k_g_s2'))} g/s^2, "
              f"d1 = {format_with_error(joint.get('d1_cm'), stderr.get('d1_cm'))} cm, "
              f"consistent: {joint.get('consistent')}")
    return exit_status(results)


def _print_json(results, joint, code: int) -> int:
    for result in results:
        result.pop("_segment", None)
    print(dumps({"results": results, "joint": joint}))
    return code
