"""``impactlab reprocess``: re-run velocimetry and fits over a store's trials.

New track and fit versions are added with provenance (settings, software
version, time); raw recordings are never touched. Runs on local processes by
default or on a Dask distributed cluster (``--scheduler``), and resumes an
interrupted run with the same settings without redoing finished trials.
"""

from __future__ import annotations

import argparse

from api.core import NotFound
from api.jobs import default_workers, run_reprocess
from api.store import TrialStore, select_trials

from ._format import dumps, format_table, verdict_cell
from ._options import add_data_dir, add_json, add_track_settings, data_dir, fail, track_settings

HELP = "Re-run velocimetry and fits over stored trials with new settings (resumable)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_data_dir(parser)
    parser.add_argument("--trial", dest="trial_ids", action="append", default=[],
                        metavar="TRIAL_ID", help="only this trial (repeatable)")
    parser.add_argument("--projectile", help="only trials of this projectile slug")
    parser.add_argument("--medium", help="only trials into this medium slug")
    parser.add_argument("--min-free-fall", type=float, metavar="CM", help="free fall >= CM")
    parser.add_argument("--max-free-fall", type=float, metavar="CM", help="free fall <= CM")
    add_track_settings(parser)
    parser.add_argument("--model", default="auto", help="force-law fit model (default auto)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default 2; 1 runs in this process)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on this Dask distributed scheduler (needs impactlab[dask])")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_json(parser)


def run(args: argparse.Namespace) -> int:

    try:
        settings = track_settings(args)
    except ValueError as error:
        return fail("reprocess", str(error))
    workers = default_workers() if args.workers is None else args.workers
    if workers < 1:
        return fail("reprocess", f"`--workers` must be >= 1, got {workers}")
    directory = data_dir(args)
    if not (directory / "index.sqlite").is_file():
        return fail("reprocess", f"no trial store at {directory}")
    store = TrialStore(directory)
    try:
        trial_ids = select_trials(
            store, trial_ids=args.trial_ids, projectile=args.projectile, medium=args.medium,
            free_fall_min_cm=args.min_free_fall, free_fall_max_cm=args.max_free_fall,
        )
    except NotFound as error:
        return fail("reprocess", str(error))
    if not trial_ids:
        return fail("reprocess", "no trial with a recording matches", code=1)
    try:
        report = run_reprocess(
            store, trial_ids, settings, model=args.model, n_workers=workers,
            scheduler=args.scheduler, progress=not args.no_progress,
        )
    except RuntimeError as error:  # e.g. dask missing or scheduler unreachable
        return fail("reprocess", str(error), code=1)
    verdicts = {}
    for outcome in report.outcomes:
        if outcome.fit_version:
            fit = store.read_fit(outcome.trial_id, outcome.fit_version)
            verdicts[outcome.trial_id] = {"status": fit.get("status"),
                                          "reasons": fit.get("reasons") or []}
    if args.json:
        print(dumps({**report.to_dict(), "verdicts": verdicts}))
    else:
        rows = [
            {"trial": o.trial_id, "status": o.status, "track": o.track_version or "-",
             "fit": o.fit_version or "-",
             "verdict": verdict_cell(verdicts.get(o.trial_id) or {}), "error": o.error or ""}
            for o in report.outcomes
        ]
        print(format_table(rows, ["trial", "status", "track", "fit", "verdict", "error"]))
        print(
            f"\n{report.count('done')} processed, {report.count('skipped')} already done, "
            f"{report.count('failed')} failed; settings {report.settings} "
            f"(hash {report.settings_hash}); journal {report.journal_path}"
        )
    failed_fit = any(v["status"] == "failed" for v in verdicts.values())
    return 1 if report.count("failed") or failed_fit else 0
