"""``impactlab demo``: a small synthetic campaign from camera to the paper's scaling laws.

No camera and no server: the synthetic camera drops several of the paper's
projectiles into its media from several heights; each pair's true k and d1
are drawn about the scaling laws (Eqs. 9-10) and the scenes in the paper's
shape-effect region (rho_p < 2 rho_g or d < Dp/2) have shallow-penetration
physics (``api.campaign._truth``). The trials are stored, tracked, fitted
one by one and jointly per projectile and medium; the demo prints the
fitted k and d1 beside the truth and the laws, the consistency verdicts
beside the verdicts the truth calls for, and the exponents of the constant
groups beside those of the drawn truths and the paper's. The store is
``--data-dir``, else ``$IMPACTLAB_DATA_DIR/demo``, else
``./impactlab-data/demo``; a rerun on it reuses what was already done.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import fitting

from api.campaign import COVERAGE, PAPER_EXPONENTS, SCALING_LABELS, SHALLOW_MODES, run_campaign
from api.core import Settings

from ._format import dumps, format_table, format_with_error
from ._format import format_number as num
from ._options import add_json, fail

HELP = "Run a small synthetic campaign end to end and print fitted k, d1 and scaling exponents."

DEMO_SUBDIR = "demo"


def demo_data_dir(data_dir: Path | None) -> Path:
    """``--data-dir``, else ``$IMPACTLAB_DATA_DIR/demo``, else ``./impactlab-data/demo``."""
    if data_dir is not None:
        return Path(data_dir)
    return Path(Settings.from_env().data_dir) / DEMO_SUBDIR


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="trial store for the campaign (default $IMPACTLAB_DATA_DIR/demo, "
                             "else ./impactlab-data/demo)")
    parser.add_argument("--quick", action="store_true",
                        help="a tiny workflow check (2 projectiles into glass beads, the steel "
                             "ball into 2 media, 2 heights; constant-coefficient scenes)")
    parser.add_argument("--seed", type=int, default=0,
                        help="campaign seed: drawn k, d1 and camera noise (default 0)")
    parser.add_argument("--shallow", choices=SHALLOW_MODES, default=None,
                        help="scenes with shallow-penetration physics: in the paper's "
                             "shape-effect region (default), all or none (--quick: none)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")
    add_json(parser)


def _contains(interval, target) -> bool | None:
    if interval is None or target is None or not all(math.isfinite(v) for v in interval):
        return None
    return interval[0] <= target <= interval[1]


def _verdict(consistent: bool | None) -> str:
    return "-" if consistent is None else ("constant" if consistent else "not constant")


def group_rows(analysis) -> list[dict]:
    """One row per projectile+medium: joint fit, truth, scaling law, verdict and expected verdict."""
    rows = []
    scaled = {id(g) for g in analysis.scaling_groups}
    for group in analysis.groups:
        expected = group.expected_consistent
        rows.append({
            "projectile": group.projectile,
            "medium": group.medium,
            "n_trials": len(group.trials),
            "k_g_s2": group.k, "k_err_g_s2": group.k_err, "k_truth_g_s2": group.truth_k,
            "k_scaling_g_s2": group.predicted_k,
            "d1_cm": group.d1, "d1_err_cm": group.d1_err, "d1_truth_cm": group.truth_d1,
            "d1_scaling_cm": group.predicted_d1,
            "consistent": group.consistent,
            "consistency_pvalue": group.consistency_pvalue,
            "region": group.region,
            "shallow": any(bool(t.shallow) for t in group.trials),
            "expected_consistent": expected,
            "verdict_agrees": None if expected is None else expected == group.consistent,
            "in_scaling_fit": id(group) in scaled,
            "trials": [
                {"trial_id": t.trial_id, "free_fall_cm": t.free_fall_cm, "v0_cm_s": t.v0_cm_s,
                 "depth_cm": t.depth_cm, "depth_over_diameter": t.depth_cm / t.diameter_cm,
                 "shallow": t.shallow, "region": t.region, "k_g_s2": t.fit.get("k_g_s2"),
                 "d1_cm": t.fit.get("d1_cm"), "stderr": t.fit.get("stderr"),
                 "synthetic": t.synthetic}
                for t in group.trials
            ],
        })
    return rows


def exponent_rows(analysis) -> list[dict]:
    """One row per power law: fitted exponent, the drawn truths' exponent, the paper's."""
    rows = []
    for name, paper in PAPER_EXPONENTS.items():
        fit = analysis.scalings.get(name)
        truth = analysis.truth_scalings.get(name)
        exponent = None if fit is None else fit.exponent
        error = None if fit is None else fit.exponent_err
        interval = None if fit is None else fit.interval()
        truth_exponent = None if truth is None or not math.isfinite(truth[0]) else truth[0]
        rows.append({
            "name": name, "law": SCALING_LABELS[name], "paper": paper,
            "exponent": exponent, "exponent_err": error,
            "interval": None if interval is None else list(interval),
            "coverage": COVERAGE, "dof": None if fit is None else fit.dof,
            "truth_exponent": truth_exponent,
            "contains_truth": _contains(interval, truth_exponent),
            "contains_paper": _contains(interval, paper),
            "n_points": 0 if fit is None else int(fit.x.size),
        })
    return rows


def left_out_rows(analysis) -> list[dict]:
    """The trials the analysis left out (failed, stale or older-track fits; unreadable)."""
    return ([{"trial_id": t, "reason": r} for t, r in analysis.left_out]
            + [{"trial_id": t, "reason": r} for t, r in analysis.skipped])


def holm_not_constant(pvalues, level: float) -> list[bool]:
    """Holm's step-down test of a family of consistency p-values: which groups are not constant.

    The smallest p is tested at ``level / m``, the next at ``level / (m - 1)``
    and so on, stopping at the first that passes: the chance of calling any
    constant group of the family not constant stays below ``level`` (each
    group's own test at ``level`` calls ~``level`` of the constant ones so).
    """
    p = [float(v) for v in pvalues]
    out = [False] * len(p)
    for rank, i in enumerate(sorted(range(len(p)), key=p.__getitem__)):
        if not p[i] < level / (len(p) - rank):
            break
        out[i] = True
    return out


def verdict_summary(groups) -> str:
    """How many verdicts agree with the truth, beside the false alarms chance alone gives.

    The consistency test calls a constant group not constant with probability
    ``fitting.CONSISTENCY_LEVEL`` when the errors are honest, so over many
    constant groups about that share disagree (the demo, seeds 0-4: 1 of 45).
    Beside it, with two or more groups of known truth and p-value, the
    agreement of Holm's family-wise test at the same level over those
    groups (:func:`holm_not_constant`), which a campaign's one verdict on
    all its groups would take.
    """
    known = [g for g in groups if g["verdict_agrees"] is not None]
    agree = sum(1 for g in known if g["verdict_agrees"])
    constant = sum(1 for g in known if g["expected_consistent"])
    text = f"verdicts agreeing with the truth: {agree} of {len(known)}"
    level = fitting.CONSISTENCY_LEVEL
    if constant:
        text += (f" (at the {100 * level:g} % level, honest errors call a constant group not "
                 f"constant 1 time in {round(1 / level):d}: ~{level * constant:.1f} of these {constant} "
                 "by chance)")
    tested = [g for g in known if g.get("consistency_pvalue") is not None
              and math.isfinite(float(g["consistency_pvalue"]))]
    if len(tested) >= 2:
        flagged = holm_not_constant([g["consistency_pvalue"] for g in tested], level)
        family = sum(1 for g, no in zip(tested, flagged) if no != bool(g["expected_consistent"]))
        text += (f"; family-wise (Holm, {100 * level:g} % over the {len(tested)} groups): "
                 f"{family} of {len(tested)}")
    return text


def _text(groups, exponents, report, paths, data_dir, elapsed_s, left_out=()) -> str:

    table = format_table(
        [{
            "projectile": g["projectile"], "medium": g["medium"], "n": g["n_trials"],
            "k fit [g/s^2]": format_with_error(g["k_g_s2"], g["k_err_g_s2"]),
            "k truth": num(g["k_truth_g_s2"]), "k scaling": num(g["k_scaling_g_s2"]),
            "d1 fit [cm]": format_with_error(g["d1_cm"], g["d1_err_cm"]),
            "d1 truth": num(g["d1_truth_cm"]), "d1 scaling": num(g["d1_scaling_cm"]),
        } for g in groups],
        ["projectile", "medium", "n", "k fit [g/s^2]", "k truth", "k scaling",
         "d1 fit [cm]", "d1 truth", "d1 scaling"],
    )
    verdicts = format_table(
        [{
            "projectile": g["projectile"], "medium": g["medium"],
            "min d/Dp": num(min(t["depth_over_diameter"] for t in g["trials"])),
            "region": g["region"] or "-", "shallow": "yes" if g["shallow"] else "no",
            "p": num(g["consistency_pvalue"]),
            "k,d1 verdict": _verdict(g["consistent"]),
            "truth calls for": _verdict(g["expected_consistent"]),
            "agree": {None: "-", True: "yes", False: "NO"}[g["verdict_agrees"]],
        } for g in groups],
        ["projectile", "medium", "min d/Dp", "region", "shallow", "p", "k,d1 verdict",
         "truth calls for", "agree"],
    )
    scaling = format_table(
        [{"power law": e["law"], "fitted exponent": format_with_error(e["exponent"], e["exponent_err"], 3),
          "99.7% interval": "-" if not e["interval"] or not all(
              math.isfinite(v) for v in e["interval"])
          else f"[{e['interval'][0]:+.2f}, {e['interval'][1]:+.2f}]",
          "drawn truths": num(e["truth_exponent"]), "paper": f"{e['paper']:+g}",
          "in interval": "/".join(
              {None: "-", True: "yes", False: "NO"}[e[key]] for key in ("contains_truth",
                                                                      "contains_paper")),
          "groups": e["n_points"]} for e in exponents],
        ["power law", "fitted exponent", "99.7% interval", "drawn truths", "paper",
         "in interval", "groups"],
    )
    lines = [
        "Joint fits (k, d1 shared per projectile+medium; v0 per trial; truth drawn about the "
        "scaling laws):",
        table,
        "",
        "Are k and d1 constant over impact speeds? (Fig. 2's circles and crosses; the paper's "
        "shape-effect region is rho_p < 2 rho_g or d < Dp/2; p of the joint fit's consistency "
        f"test, 'not constant' below {fitting.CONSISTENCY_LEVEL:g}):",
        verdicts,
        verdict_summary(groups),
        "",
        "Scaling exponents of the constant groups (Figs. 3-4; paper Eqs. 9-10; unweighted, "
        "errors from the groups' scatter, interval from Student's t; in interval: the drawn "
        "truths' / the paper's exponent):",
        scaling,
        "",
        f"trials: {len(report.outcomes)} ({report.count('done')} processed now, "
        f"{report.count('skipped')} reused, {report.count('failed')} failed)",
        *(["left out of the analysis and figures: " + ", ".join(
            f"{row['trial_id']} ({row['reason']})" for row in left_out)] if left_out else []),
        f"data: {data_dir} (trial store; `impactlab figures --data-dir {data_dir}` redraws)",
    ]
    for key, path in paths.items():
        lines.append(f"figure {key}: {path}")
    lines.append(f"done in {elapsed_s:.0f} s")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:

    if args.workers < 1:
        return fail("demo", f"`--workers` must be >= 1, got {args.workers}")
    if args.seed < 0:
        return fail("demo", f"`--seed` must be >= 0, got {args.seed}")
    data_dir = demo_data_dir(args.data_dir)
    start = time.monotonic()
    analysis, report, paths = run_campaign(
        data_dir, quick=args.quick, seed=args.seed, shallow=args.shallow,
        n_workers=args.workers, progress=not args.no_progress, figures=not args.no_figures,
    )
    elapsed = time.monotonic() - start
    groups = group_rows(analysis)
    exponents = exponent_rows(analysis)
    if args.json:
        print(dumps({
            "data_dir": str(data_dir), "seed": args.seed, "groups": groups, "exponents": exponents,
            "left_out": left_out_rows(analysis),
            "figures": {key: str(path) for key, path in paths.items()},
            "reprocess": report.to_dict(), "elapsed_s": elapsed,
        }))
    else:
        print(_text(groups, exponents, report, paths, data_dir, elapsed, left_out_rows(analysis)))
    return 1 if report.count("failed") else 0
