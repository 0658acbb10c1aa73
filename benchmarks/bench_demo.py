"""The demo campaign's honesty over seeds: per-trial pulls and the joint verdicts.

For each seed, runs ``impactlab demo --seed N`` into its own store (a
finished store is reused: the demo reads its stored fits), then prints, over
the trials of the constant-coefficient groups, the pulls (fit - truth) /
stderr of k, 1/d1 and v0 (spread: standard deviation, 1 when the errors are
honest), the verdicts that agree with the truth, and the constant groups'
consistency p-values: with the demo's test (``api.campaign.STATED_NOISE``)
and, with ``--stated-noise``, the score test on each track's stated noise.
``--white-by-speed`` adds a table of the stated white part against the truth
over the same trials: the variance of the actual errors' third differences
over the stated, by the frames' speed, as velocimetry states it and as the
fits take it (``api.pipeline._white_speed.white_by_speed``).

    python benchmarks/bench_demo.py --seeds 0 1 2 3 4 --stated-noise --white-by-speed
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def run_demo(seed: int, data_dir: Path) -> tuple[dict, float]:
    """The demo's JSON for ``seed`` (run into ``data_dir``) and its wall time."""
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "api.cli._main", "demo", "--data-dir", str(data_dir),
                          "--seed", str(seed), "--no-figures", "--no-progress", "--json"],
                         check=True, capture_output=True, text=True, timeout=3600)
    return json.loads(out.stdout), time.perf_counter() - start


def pulls(report: dict, data_dir: Path) -> dict[str, list[float]]:
    """Pulls of k, c = 1/d1 and v0 of the stored per-trial fits, over the trials of the
    groups the truth calls constant."""
    from api.core import read_fit_json
    from api.store import TrialStore

    store = TrialStore(data_dir)
    out = {"k": [], "c": [], "v0": []}
    for group in report["groups"]:
        if group.get("expected_consistent") is not True:
            continue
        k_true, d1_true = group["k_truth_g_s2"], group["d1_truth_cm"]
        for trial in group["trials"]:
            truth = store.read_trial(trial["trial_id"])["meta"]["truth"]
            version, _ = store.usable_fit(trial["trial_id"])
            fit = read_fit_json(store.read_fit(trial["trial_id"], version))
            err = fit["stderr"]
            out["k"].append((fit["k_g_s2"] - k_true) / err["k_g_s2"])
            if err.get("c_per_cm"):
                out["c"].append((1.0 / fit["d1_cm"] - 1.0 / d1_true) / err["c_per_cm"])
            out["v0"].append((fit["v0_cm_s"] - truth["v0_cm_s"]) / err["v0_cm_s"])
    return out


def stated_noise_pvalues(data_dir: Path) -> list[float]:
    """The constant groups' p-values of the score test on the tracks' stated noise."""
    from api.campaign import analyse_store
    from api.store import TrialStore

    analysis = analyse_store(TrialStore(data_dir), stated_noise=True, n_workers=2)
    return [g.consistency_pvalue for g in analysis.groups
            if g.expected_consistent is True and g.consistency_pvalue is not None]


SPEED_EDGES_PX = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)


def white_by_speed_sums(report: dict, data_dir: Path) -> np.ndarray:
    """(3, classes) sums over the constant groups' trials: actual third differences squared, and
    their stated variance as velocimetry's white part and as the fits' (track_noise_model), by the
    true speed (px per frame, classes SPEED_EDGES_PX; 6 frames at the contact left out)."""
    from api.pipeline._segment import track_noise_model
    from api.store import TrialStore

    store = TrialStore(data_dir)
    edges = np.asarray(SPEED_EDGES_PX)
    sums = np.zeros((3, edges.size))
    for group in report["groups"]:
        if group.get("expected_consistent") is not True:
            continue
        for trial in group["trials"]:
            track = store.read_track(trial["trial_id"])
            model = track.get("error_model")
            if model is None:
                continue
            truth = store.read_recording(trial["trial_id"]).meta["truth"]
            cm_per_px = float(track["cm_per_px"])
            ok = np.flatnonzero(np.asarray(track["valid"], bool))
            t = np.asarray(track["t_s"], float)[ok]
            frame_s = float(np.median(np.diff(t)))
            error = (np.asarray(track["z_cm"], float)[ok] - np.interp(t, truth["t_s"], truth["z_cm"])) / cm_per_px
            speed = np.abs(np.interp(t, truth["t_s"], truth["v_cm_s"])) / cm_per_px * frame_s
            stated = [np.asarray([np.nan if v is None else v for v in model["white_err_cm"]], float)[ok],
                      track_noise_model(track).err_cm]
            i = np.flatnonzero(ok[3:] - ok[:-3] == 3)
            i = i[np.abs(ok[i + 1] - int(truth["contact_index"])) > 6]
            d3 = error[i + 3] - 3 * error[i + 2] + 3 * error[i + 1] - error[i]
            cls = np.digitize(speed[i + 1], edges) - 1
            for row, values in enumerate([None] + stated):
                if values is None:
                    part = d3**2
                else:
                    w2 = (values / cm_per_px) ** 2
                    part = w2[i + 3] + 9 * w2[i + 2] + 9 * w2[i + 1] + w2[i]
                np.add.at(sums[row], cls, part)
    return sums


def print_white_by_speed(sums: np.ndarray) -> None:
    edges = SPEED_EDGES_PX
    labels = [f"{a:g}-{b:g}" for a, b in zip(edges[:-1], edges[1:])] + [f">{edges[-1]:g}"]
    print("\nthird differences of the actual errors over the stated white part, by speed (px/frame)")
    print(f"{'':24s}" + "".join(f"{label:>8s}" for label in labels))
    with np.errstate(invalid="ignore", divide="ignore"):
        for row, name in ((1, "velocimetry's white"), (2, "the fits' (by speed)")):
            print(f"{name:24s}" + "".join(f"{v:8.2f}" for v in sums[0] / sums[row]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--data-root", type=Path, default=Path("bench-output/demo"),
                        help="stores go to DATA_ROOT/seed-N (reused when finished)")
    parser.add_argument("--stated-noise", action="store_true",
                        help="also the score test on the tracks' stated noise")
    parser.add_argument("--white-by-speed", action="store_true",
                        help="also the stated white part against the truth by the frames' speed")
    args = parser.parse_args(argv)
    header = (f"{'seed':>6s} {'trials':>6s} {'k':>5s} {'1/d1':>5s} {'v0':>5s} {'verdicts':>9s} "
              f"{'p mean':>7s} {'p<0.05':>7s}" + (f" {'stated p mean':>13s} {'p<0.05':>7s}" if args.stated_noise else "")
              + f" {'wall s':>7s}")
    print("the demo's constant-coefficient trials: pull spreads (std), verdicts right, constant groups' p")
    print(header)
    print("-" * len(header))
    pooled = {"k": [], "c": [], "v0": []}
    p_all, stated_all, right, total = [], [], 0, 0
    white_sums = 0.0
    for seed in args.seeds:
        data_dir = args.data_root / f"seed-{seed}"
        report, wall = run_demo(seed, data_dir)
        found = pulls(report, data_dir)
        for key in pooled:
            pooled[key].extend(found[key])
        verdicts = [g["verdict_agrees"] for g in report["groups"] if g.get("verdict_agrees") is not None]
        right, total = right + sum(verdicts), total + len(verdicts)
        p = [g["consistency_pvalue"] for g in report["groups"] if g.get("expected_consistent") is True]
        p_all.extend(p)
        line = (f"{seed:6d} {len(found['k']):6d} {np.std(found['k']):5.2f} {np.std(found['c']):5.2f} "
                f"{np.std(found['v0']):5.2f} {sum(verdicts):4d}/{len(verdicts):<4d} {np.mean(p):7.2f} "
                f"{sum(v < 0.05 for v in p):3d}/{len(p):<3d}")
        if args.stated_noise:
            stated = stated_noise_pvalues(data_dir)
            stated_all.extend(stated)
            line += f" {np.mean(stated):13.2f} {sum(v < 0.05 for v in stated):3d}/{len(stated):<3d}"
        print(line + f" {wall:7.1f}")
        if args.white_by_speed:
            white_sums = white_sums + white_by_speed_sums(report, data_dir)
    line = (f"{'all':>6s} {len(pooled['k']):6d} {np.std(pooled['k']):5.2f} {np.std(pooled['c']):5.2f} "
            f"{np.std(pooled['v0']):5.2f} {right:4d}/{total:<4d} {np.mean(p_all):7.2f} "
            f"{sum(v < 0.05 for v in p_all):3d}/{len(p_all):<3d}")
    if args.stated_noise:
        line += f" {np.mean(stated_all):13.2f} {sum(v < 0.05 for v in stated_all):3d}/{len(stated_all):<3d}"
    print(line)
    print(f"(+-{1 / math.sqrt(2 * max(1, len(pooled['k']) - 1)):.2f} on a spread of Gaussian pulls; "
          "p-values of honest errors average 0.5, 5 % below 0.05)")
    if args.white_by_speed:
        print_white_by_speed(white_sums)
    return 0


if __name__ == "__main__":
    sys.exit(main())
