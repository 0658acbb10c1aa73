"""``impactlab figures``: PNG figures reproducing the paper's Figs. 1-5 from a store."""

from __future__ import annotations

import argparse
from pathlib import Path

from api.campaign import analyse_store, write_figures
from api.store import TrialStore

from ._format import dumps
from ._options import add_data_dir, add_json, data_dir, fail

HELP = "Write PNG figures reproducing the paper's Figs. 1-5 from a trial store."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_data_dir(parser)
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default: <data-dir>/figures)")
    parser.add_argument("--only", action="append", default=[], metavar="FIG",
                        choices=["fig1", "fig2", "fig3", "fig4", "fig5"],
                        help="only this figure (repeatable)")
    parser.add_argument("--model", default="auto", help="joint-fit model (default auto)")
    parser.add_argument("--workers", type=int, default=2,
                        help="processes reading the trials (default 2; 1 in this process)")
    add_json(parser)


def run(args: argparse.Namespace) -> int:

    directory = data_dir(args)
    if not (directory / "index.sqlite").is_file():
        return fail("figures", f"no trial store at {directory}")
    if args.workers < 1:
        return fail("figures", f"`--workers` must be >= 1, got {args.workers}")
    analysis = analyse_store(TrialStore(directory), model=args.model, n_workers=args.workers)
    if not analysis.trials:
        return fail("figures", f"no fitted trials in {directory}; run `impactlab reprocess` first", 1)
    out = args.out if args.out is not None else directory / "figures"
    paths = write_figures(analysis, out, names=args.only or None)
    if args.json:
        print(dumps({"figures": {key: str(path) for key, path in paths.items()},
                     "n_trials": len(analysis.trials), "n_groups": len(analysis.groups)}))
    else:
        for key, path in paths.items():
            print(f"{key}: {path}")
    return 0
