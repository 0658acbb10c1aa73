"""``impactlab trials``: list, show, correct, export and delete stored trials.

    impactlab trials list [--fit-status failed] [--synthetic | --real]
    impactlab trials show TRIAL
    impactlab trials edit TRIAL --projectile delrin_ball --drop-height 12 --notes "..."
    impactlab trials export TRIAL --out DIR      # track-<n>.csv/.h5, fit-<n>.json, trial.json
    impactlab trials export --all-fits fits.csv  # one row per stored fit, every trial
    impactlab trials delete TRIAL --yes

``edit`` writes a new metadata version (the old ones are kept: ``show``
lists them); tracks and fits made before are then marked stale. Exported
and listed z is from the surface once a fit located the contact
(``z_origin``: ``surface``), else from the first frame (``first_frame``).
``--json`` prints one object per action. Exit codes: 0 done, 1 not found,
2 usage error.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from dataclasses import replace
from pathlib import Path

from api.core import NotFound, TrialMeta, read_fit_json, restore_nonfinite
from api.store import TrialStore

from ._export import csv_cell, track_csv
from ._format import dumps, format_number, format_table
from ._options import add_catalogue, add_data_dir, data_dir, fail, lab_catalogue

HELP = "List, show, correct (edit), export or delete stored trials."

FIT_COLUMNS = ("trial_id", "fit_version", "track_version", "status", "reasons", "stale",
               "synthetic", "projectile", "medium", "free_fall_cm", "mass_g", "model", "k_g_s2",
               "k_err_g_s2", "d1_cm", "d1_err_cm", "v0_cm_s", "v0_err_cm_s", "f0_dyn",
               "depth_cm", "redchi", "n_points", "meta_version", "created")
"""Columns of the campaign-wide fits CSV (units in the names; empty = unknown or inf d1)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    common = argparse.ArgumentParser(add_help=False)
    add_data_dir(common)
    common.add_argument("--json", action="store_true", help="print JSON (for scripts)")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    listing = actions.add_parser("list", parents=[common], help="List trials (oldest first).")
    listing.add_argument("--projectile", help="only this projectile slug")
    listing.add_argument("--medium", help="only this medium slug")
    listing.add_argument("--fit-status", choices=("ok", "warning", "failed"),
                         help="only trials whose latest fit has this verdict")
    source = listing.add_mutually_exclusive_group()
    source.add_argument("--synthetic", dest="synthetic", action="store_true", default=None,
                        help="only synthetic-camera trials")
    source.add_argument("--real", dest="synthetic", action="store_false",
                        help="only trials recorded by a real camera or from a file")
    listing.add_argument("--limit", type=int, default=1000)
    show = actions.add_parser("show", parents=[common], help="A trial, its results and history.")
    show.add_argument("trial_id", metavar="TRIAL")
    edit = actions.add_parser("edit", parents=[common],
                              help="Correct a trial's metadata (a new metadata version).")
    edit.add_argument("trial_id", metavar="TRIAL")
    edit.add_argument("--projectile", help="projectile slug (see `impactlab predict --list`)")
    edit.add_argument("--medium", help="medium slug")
    edit.add_argument("--drop-height", type=float, metavar="CM",
                      help="free-fall height above the surface [cm]")
    edit.add_argument("--cm-per-px", type=float, help="image scale [cm/px]")
    edit.add_argument("--stripe-pitch", type=float, metavar="CM", help="stripe pitch [cm]")
    edit.add_argument("--frame-rate", type=float, metavar="HZ", help="capture frame rate [Hz]")
    edit.add_argument("--g", type=float, help="gravity [cm/s^2]")
    edit.add_argument("--notes", help="free text (replaces the notes)")
    add_catalogue(edit)
    export = actions.add_parser("export", parents=[common],
                                help="Write a trial's tracks and fits, or every fit as one CSV.")
    export.add_argument("trial_id", metavar="TRIAL", nargs="?")
    export.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="directory for one trial's files (default ./<TRIAL>)")
    export.add_argument("--all-fits", type=Path, default=None, metavar="CSV",
                        help="write every stored fit of every trial to this CSV file")
    delete = actions.add_parser("delete", parents=[common], help="Delete a trial and its files.")
    delete.add_argument("trial_id", metavar="TRIAL")
    delete.add_argument("--yes", action="store_true", help="really delete (required)")


def _store(args) -> TrialStore | None:
    directory = data_dir(args)
    return TrialStore(directory) if (directory / "index.sqlite").is_file() else None


def _trial(trial: dict) -> dict:
    """A listed trial with its latest fit summary in the fit vocabulary (also of old stores)."""
    latest = trial.get("latest_fit")
    return {**trial, "latest_fit": None if latest is None else read_fit_json(latest)}


def _row(trial: dict) -> dict:
    meta = trial["meta"]
    latest = _trial(trial)["latest_fit"] or {}
    status = latest.get("status") or "-"
    if latest.get("stale"):
        status += " (stale)"
    return {
        "trial": trial["trial_id"], "created": trial["created"][:19],
        "projectile": (meta.get("projectile") or {}).get("slug") or (
            "custom" if meta.get("projectile") else "unknown"),
        "medium": (meta.get("medium") or {}).get("slug") or (
            "custom" if meta.get("medium") else "unknown"),
        "drop [cm]": format_number(meta.get("free_fall_cm")),
        "source": "SYNTHETIC" if trial.get("synthetic") else (
            (trial.get("recording") or {}).get("source") or "-"),
        "tracks": len(trial["tracks"]), "fits": len(trial["fits"]), "fit status": status,
        "k [g/s^2]": format_number(latest.get("k_g_s2")),
    }


def _list(store, args) -> int:
    filters = {"projectile": args.projectile, "medium": args.medium,
               "fit_status": args.fit_status, "synthetic": args.synthetic}
    trials = [_trial(t) for t in store.list_trials(limit=args.limit, **filters)]
    if args.json:
        print(dumps({"trials": trials, "count": store.count_trials(**filters)}))
    elif trials:
        rows = [_row(t) for t in trials]
        print(format_table(rows, list(rows[0])))
    else:
        print("no trials")
    return 0


def _show(store, args) -> int:
    trial = _trial(store.read_trial(args.trial_id))
    out = {**trial, "track_versions": store.track_summaries(args.trial_id, "tracks"),
           "fit_versions": store.track_summaries(args.trial_id, "fits"),
           "history": store.meta_history(args.trial_id)}
    if args.json:
        print(dumps(out))
        return 0
    print(format_table([_row(trial)], list(_row(trial))))
    print(f"\nmetadata (version {trial['meta_version']}):")
    print(json.dumps({k: v for k, v in trial["meta"].items() if k != "truth"}, indent=2))
    for kind in ("track", "fit"):
        versions = out[f"{kind}_versions"]
        if versions:
            print(f"\n{kind}s:")
            print(format_table([{"version": v["version"], "created": v["created"][:19],
                                 "status": v.get("status") or "-",
                                 "meta version": v.get("meta_version", 1),
                                 "stale": "stale" if v.get("stale") else ""}
                                for v in versions],
                               ["version", "created", "status", "meta version", "stale"]))
    if len(out["history"]) > 1:
        print(f"\n{len(out['history']) - 1} earlier metadata version(s); `--json` shows them")
    return 0


def _edit(store, args) -> int:
    record = TrialMeta.from_dict(store.read_trial(args.trial_id)["meta"])
    changes: dict = {}
    catalogue = lab_catalogue(args)
    if args.projectile is not None:
        changes["projectile"] = catalogue.projectile(args.projectile)
    if args.medium is not None:
        changes["medium"] = catalogue.medium(args.medium)
    if args.drop_height is not None:
        if not args.drop_height >= 0:
            raise ValueError(f"--drop-height must be >= 0, got {args.drop_height}")
        changes["free_fall_cm"] = float(args.drop_height)
    if args.g is not None:
        if not args.g > 0:
            raise ValueError(f"--g must be > 0, got {args.g}")
        changes["g_cm_s2"] = float(args.g)
    if args.notes is not None:
        changes["notes"] = args.notes
    camera = {name: value for name, value in (("cm_per_px", args.cm_per_px),
                                               ("stripe_pitch_cm", args.stripe_pitch),
                                               ("frame_rate_hz", args.frame_rate))
              if value is not None}
    for name, value in camera.items():
        if not value > 0:
            raise ValueError(f"`{name}` must be > 0, got {value}")
    if camera:
        changes["camera"] = replace(record.camera, **camera)
    if not changes:
        raise ValueError("nothing to change; give --projectile, --medium, --drop-height, "
                         "--cm-per-px, --stripe-pitch, --frame-rate, --g or --notes")
    version = store.update_trial_meta(args.trial_id, replace(record, **changes).to_dict())
    trial = store.read_trial(args.trial_id)
    if args.json:
        print(dumps(trial))
    else:
        print(f"trial {args.trial_id}: metadata version {version} "
              f"({', '.join(sorted(changes))} changed); earlier tracks and fits are stale")
    return 0


def _latest_impact(store, trial_id: str, track_version: int) -> dict | None:
    """The contact of the newest fit of this track version (None before any fit)."""
    for summary in reversed(store.track_summaries(trial_id, "fits")):
        if summary.get("track_version") in (None, track_version):
            fit = store.read_fit(trial_id, summary["version"])
            if fit.get("track_version") == track_version:
                return fit.get("impact")
    return None


def _export_trial(store, trial_id: str, out: Path) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    trial = _trial(store.read_trial(trial_id))
    written = []
    (out / "trial.json").write_text(dumps({**trial, "history": store.meta_history(trial_id)}),
                                    encoding="utf-8")
    written.append(str(out / "trial.json"))
    for version in trial["tracks"]:
        track = store.read_track(trial_id, version)
        shutil.copyfile(store.trial_dir(trial_id) / f"track-{version}.h5",
                        out / f"track-{version}.h5")
        (out / f"track-{version}.csv").write_text(
            track_csv(track, _latest_impact(store, trial_id, version)), encoding="utf-8")
        written += [str(out / f"track-{version}.h5"), str(out / f"track-{version}.csv")]
    for version in trial["fits"]:
        (out / f"fit-{version}.json").write_text(dumps(store.read_fit(trial_id, version)),
                                                 encoding="utf-8")
        written.append(str(out / f"fit-{version}.json"))
    return written


def fit_rows(store) -> list[dict]:
    """Every stored fit of every trial as a :data:`FIT_COLUMNS` row."""
    rows = []
    for trial in store.list_trials(limit=10**9):
        meta = trial["meta"]
        for version in trial["fits"]:
            fit = restore_nonfinite(store.read_fit(trial["trial_id"], version))  # d1 inf: "inf"
            stderr = fit.get("stderr") or {}
            rows.append({
                "trial_id": trial["trial_id"], "fit_version": version,
                "track_version": fit.get("track_version"), "status": fit.get("status"),
                "reasons": ";".join(r["code"] for r in fit.get("reasons") or []
                                    if r.get("severity") in ("warning", "failed")),
                "stale": fit.get("stale"), "synthetic": trial.get("synthetic"),
                "projectile": (meta.get("projectile") or {}).get("slug"),
                "medium": (meta.get("medium") or {}).get("slug"),
                "free_fall_cm": meta.get("free_fall_cm"), "mass_g": fit.get("mass_g"),
                "model": fit.get("model"), "k_g_s2": fit.get("k_g_s2"),
                "k_err_g_s2": stderr.get("k_g_s2"), "d1_cm": fit.get("d1_cm"),
                "d1_err_cm": stderr.get("d1_cm"), "v0_cm_s": fit.get("v0_cm_s"),
                "v0_err_cm_s": stderr.get("v0_cm_s"), "f0_dyn": fit.get("f0_dyn"),
                "depth_cm": (fit.get("impact") or {}).get("depth_cm"),
                "redchi": fit.get("redchi"), "n_points": fit.get("n_points"),
                "meta_version": fit.get("meta_version", 1), "created": fit.get("created"),
            })
    return rows


def _export(store, args) -> int:
    if args.all_fits is not None:
        rows = fit_rows(store)
        args.all_fits.parent.mkdir(parents=True, exist_ok=True)
        with open(args.all_fits, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(FIT_COLUMNS)
            for row in rows:
                writer.writerow([csv_cell(row[name]) for name in FIT_COLUMNS])
        written = [str(args.all_fits)]
        summary = {"fits_csv": str(args.all_fits), "n_fits": len(rows)}
    else:
        summary = {}
        written = []
    if args.trial_id is not None:
        out = args.out if args.out is not None else Path(args.trial_id)
        files = _export_trial(store, args.trial_id, out)
        written += files
        summary.update({"trial_id": args.trial_id, "out": str(out), "files": files})
    if args.trial_id is None and args.all_fits is None:
        raise ValueError("give TRIAL and/or --all-fits CSV")
    print(dumps(summary) if args.json else "\n".join(written))
    return 0


def _delete(store, args) -> int:
    if not args.yes:
        raise ValueError(f"deleting trial {args.trial_id} removes its recording, tracks and fits;"
                         " add --yes")
    store.delete_trial(args.trial_id)
    print(dumps({"deleted": args.trial_id}) if args.json else f"deleted trial {args.trial_id}")
    return 0


def run(args: argparse.Namespace) -> int:

    store = _store(args)
    command = f"trials {args.action}"
    if store is None:
        return fail(command, f"no trial store at {data_dir(args)}")
    action = {"list": _list, "show": _show, "edit": _edit, "export": _export,
              "delete": _delete}[args.action]
    try:
        return action(store, args)
    except NotFound as error:
        return fail(command, str(error), 1)
    except (KeyError, ValueError) as error:  # unknown slugs, bad values
        return fail(command, str(error).strip("'\""))

