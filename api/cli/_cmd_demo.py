"""``impactlab demo``: a small synthetic campaign from camera to the paper's scaling laws.

No camera and no server: the synthetic camera drops several of the paper's
projectiles into its media from several heights; the trials are stored,
tracked, fitted one by one and jointly per projectile and medium, and the
fitted k and d1 are compared with the truth and the scaling laws (Eqs. 9-10).
Rerunning with the same --data-dir reuses what was already done.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from api.campaign import PAPER_EXPONENTS, SCALING_LABELS, run_campaign

from ._format import dumps, format_table, format_with_error
from ._format import format_number as num
from ._options import add_json, fail

HELP = "Run a small synthetic campaign end to end and print fitted k, d1 and scaling exponents."

DEFAULT_DATA_DIR = Path("impactlab-data") / "demo"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data-dir", type=Path, default=DEFAULT_DATA_DIR,
                        help=f"trial store for the campaign (default ./{DEFAULT_DATA_DIR})")
    parser.add_argument("--quick", action="store_true",
                        help="a tiny campaign (2 projectiles, 2 media, 2 heights)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")
    add_json(parser)


def group_rows(analysis) -> list[dict]:
    """One row per projectile+medium: joint fit, truth and scaling-law prediction."""
    rows = []
    for group in analysis.groups:
        rows.append({
            "projectile": group.projectile,
            "medium": group.medium,
            "n_trials": len(group.trials),
            "k": group.k, "k_err": group.k_err, "k_truth": group.truth_k,
            "k_scaling": group.predicted_k,
            "d1": group.d1, "d1_err": group.d1_err, "d1_truth": group.truth_d1,
            "d1_scaling": group.predicted_d1,
            "consistent": group.consistent,
            "trials": [
                {"trial_id": t.trial_id, "free_fall_cm": t.free_fall_cm, "v0_cm_s": t.v0_cm_s,
                 "depth_cm": t.depth_cm, "k": t.fit.get("k"), "d1": t.fit.get("d1"),
                 "stderr": t.fit.get("stderr")}
                for t in group.trials
            ],
        })
    return rows


def exponent_rows(analysis) -> list[dict]:

    rows = []
    for name, paper in PAPER_EXPONENTS.items():
        fit = analysis.scalings.get(name)
        rows.append({
            "name": name, "law": SCALING_LABELS[name], "paper": paper,
            "exponent": None if fit is None else fit.exponent,
            "exponent_err": None if fit is None else fit.exponent_err,
            "n_points": 0 if fit is None else int(fit.x.size),
        })
    return rows


def _text(groups, exponents, report, paths, data_dir, elapsed_s) -> str:

    table = format_table(
        [{
            "projectile": g["projectile"], "medium": g["medium"], "n": g["n_trials"],
            "k fit [g/s^2]": format_with_error(g["k"], g["k_err"]),
            "k truth": num(g["k_truth"]), "k scaling": num(g["k_scaling"]),
            "d1 fit [cm]": format_with_error(g["d1"], g["d1_err"]),
            "d1 truth": num(g["d1_truth"]), "d1 scaling": num(g["d1_scaling"]),
            "k,d1 const": "yes" if g["consistent"] else "no",
        } for g in groups],
        ["projectile", "medium", "n", "k fit [g/s^2]", "k truth", "k scaling",
         "d1 fit [cm]", "d1 truth", "d1 scaling", "k,d1 const"],
    )
    scaling = format_table(
        [{"power law": e["law"], "fitted exponent": format_with_error(e["exponent"], e["exponent_err"], 3),
          "paper": f"{e['paper']:+g}", "points": e["n_points"]} for e in exponents],
        ["power law", "fitted exponent", "paper", "points"],
    )
    lines = [
        "Joint fits (k, d1 shared per projectile+medium; v0 per trial):",
        table,
        "",
        "Scaling exponents (Figs. 3-4; paper Eqs. 9-10):",
        scaling,
        "",
        f"trials: {len(report.outcomes)} ({report.count('done')} processed now, "
        f"{report.count('skipped')} reused, {report.count('failed')} failed)",
        f"data: {data_dir} (trial store; `impactlab figures --data-dir {data_dir}` redraws)",
    ]
    for key, path in paths.items():
        lines.append(f"figure {key}: {path}")
    lines.append(f"done in {elapsed_s:.0f} s")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:

    if args.workers < 1:
        return fail("demo", f"`--workers` must be >= 1, got {args.workers}")
    start = time.monotonic()
    analysis, report, paths = run_campaign(
        args.data_dir, quick=args.quick, n_workers=args.workers,
        progress=not args.no_progress, figures=not args.no_figures,
    )
    elapsed = time.monotonic() - start
    groups = group_rows(analysis)
    exponents = exponent_rows(analysis)
    if args.json:
        print(dumps({
            "data_dir": str(args.data_dir), "groups": groups, "exponents": exponents,
            "figures": {key: str(path) for key, path in paths.items()},
            "reprocess": report.to_dict(), "elapsed_s": elapsed,
        }))
    else:
        print(_text(groups, exponents, report, paths, args.data_dir, elapsed))
    return 1 if report.count("failed") else 0
