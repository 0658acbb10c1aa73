"""``impactlab figures``: the paper's Figs. 1-5 from a store, as PNG, SVG or PDF (cached)."""

from __future__ import annotations

import argparse
from pathlib import Path

from api.campaign import figure_state, selection_summary, write_store_figures
from api.core import NotFound
from api.store import TrialStore, select_trials

from ._format import dumps
from ._options import add_data_dir, add_json, data_dir, fail

HELP = "Write figures reproducing the paper's Figs. 1-5 from a trial store (PNG, SVG or PDF)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_data_dir(parser)
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default: <data-dir>/figures)")
    parser.add_argument("--only", action="append", default=[], metavar="FIG",
                        choices=["fig1", "fig2", "fig3", "fig4", "fig5"],
                        help="only this figure (repeatable)")
    parser.add_argument("--format", default="png", choices=["png", "svg", "pdf"],
                        help="png (150 dpi) or svg/pdf (vector, for publication); default png")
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
    store = TrialStore(directory)
    out = args.out if args.out is not None else directory / "figures"
    try:
        paths = write_store_figures(store, out, names=args.only or None, fmt=args.format,
                                    model=args.model, n_workers=args.workers)
    except NotFound as error:
        return fail("figures", f"{error} in {directory}; run `impactlab reprocess` first", 1)
    summary = selection_summary(figure_state(store, select_trials(store)))
    if args.json:
        print(dumps({"figures": {key: str(path) for key, path in paths.items()},
                     "format": args.format, **summary}))
    else:
        for key, path in paths.items():
            print(f"{key}: {path}")
        left = ", ".join(f"{n} {reason}" for reason, n in sorted(summary["left_out"].items()))
        print(f"{summary['n_trials']} trials drawn" + (f"; left out: {left}" if left else "")
              + (f"; {summary['n_synthetic']} synthetic (not measurements)"
                 if summary["n_synthetic"] else ""))
    return 0
