"""``impactlab demo``: the synthetic campaign recovers the truth and the paper's exponents."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import fitting
from api import cli as _cli
from api.campaign import QUICK_HEIGHTS_CM, campaign_specs
from api.cli._cmd_demo import demo_data_dir
from api.store import TrialStore


def _close(value, truth, error, *, n_sigma=4.0, rtol=0.02):
    tolerance = max(rtol * abs(truth), n_sigma * (error or 0.0))
    return abs(value - truth) <= tolerance


def test_quick_campaign_covers_the_planned_drops(quick_campaign):
    data_dir, output = quick_campaign
    specs = campaign_specs(quick=True)
    groups = {(g["projectile"], g["medium"]): g for g in output["groups"]}
    assert set(groups) == {(s.projectile, s.medium) for s in specs}
    for group in groups.values():
        assert group["n_trials"] == len(QUICK_HEIGHTS_CM)
        assert sorted(t["free_fall_cm"] for t in group["trials"]) == list(QUICK_HEIGHTS_CM)
    store = TrialStore(data_dir)
    assert store.count_trials() == len(specs)
    assert output["reprocess"]["failed"] == 0
    assert output["left_out"] == []  # every quick drop's fit is usable (none failed or stale)


def test_joint_fits_recover_the_drawn_truth(quick_campaign):
    _, output = quick_campaign
    for group in output["groups"]:
        # the truth is drawn about the scaling laws (fitting.scattered_drag), not on them
        truth = fitting.scattered_drag(group["projectile"], group["medium"], seed=0)
        assert (group["k_truth_g_s2"], group["d1_truth_cm"]) == (truth.k, truth.d1)
        assert group["k_truth_g_s2"] != pytest.approx(group["k_scaling_g_s2"], rel=1e-6)
        assert _close(group["k_g_s2"], group["k_truth_g_s2"], group["k_err_g_s2"]), group
        assert _close(group["d1_cm"], group["d1_truth_cm"], group["d1_err_cm"]), group
        assert group["k_err_g_s2"] > 0 and group["d1_err_cm"] > 0


def test_quick_verdicts_are_constant_where_the_scenes_are(quick_campaign):
    # --quick has constant-coefficient scenes only: every verdict expected "constant"
    _, output = quick_campaign
    for group in output["groups"]:
        assert group["shallow"] is False and group["expected_consistent"] is True
        assert group["verdict_agrees"] == group["consistent"]
        assert group["in_scaling_fit"] == group["consistent"]


def test_exponents_contain_the_drawn_truths(quick_campaign):
    _, output = quick_campaign
    exponents = {e["name"]: e for e in output["exponents"]}
    assert {name: e["paper"] for name, e in exponents.items()} == {
        "d1_vs_density": 1.0, "k_vs_density": -0.5, "d1_vs_mu": -1.0, "k_vs_mu": 1.0}
    n_constant = sum(1 for g in output["groups"] if g["consistent"])
    for e in exponents.values():
        if e["exponent"] is None:  # too few constant groups for this panel
            continue
        assert e["n_points"] <= n_constant
        assert e["exponent_err"] > 0
        assert abs(e["exponent"] - e["truth_exponent"]) <= 3.0 * e["exponent_err"], e
        assert e["contains_truth"] is True


def test_figures_are_written_as_pngs(quick_campaign):
    data_dir, output = quick_campaign
    assert sorted(output["figures"]) == ["fig1", "fig2", "fig3", "fig4", "fig5"]
    for path in output["figures"].values():
        copied = data_dir / "figures" / path.rsplit("/", 1)[-1]
        head = copied.read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n"
        assert copied.stat().st_size > 5_000


def test_rerun_reuses_every_trial(quick_campaign, capsys):
    data_dir, _ = quick_campaign
    n = len(campaign_specs(quick=True))
    assert _cli.main(["demo", "--quick", "--no-progress", "--no-figures", "--workers", "1",
                      "--data-dir", str(data_dir)]) == 0
    text = capsys.readouterr().out
    assert f"trials: {n} (0 processed now, {n} reused, 0 failed)" in text
    assert "Joint fits" in text and "Scaling exponents" in text
    for law in ("d1/Dp' vs rho_p/rho_g", "k Dp'/(m g) vs rho_p/rho_g"):
        assert law in text
    assert TrialStore(data_dir).count_trials() == n


def test_impactlab_data_dir_is_respected_and_data_dir_wins(quick_campaign, tmp_path,
                                                           monkeypatch, capsys):
    data_dir, _ = quick_campaign
    n = len(campaign_specs(quick=True))
    env_root = tmp_path / "env"
    shutil.copytree(data_dir, env_root / "demo")
    monkeypatch.setenv("IMPACTLAB_DATA_DIR", str(env_root))
    monkeypatch.chdir(tmp_path)
    assert _cli.main(["demo", "--quick", "--no-progress", "--no-figures", "--workers", "1"]) == 0
    text = capsys.readouterr().out
    assert f"data: {env_root / 'demo'} " in text
    assert f"trials: {n} (0 processed now, {n} reused, 0 failed)" in text
    assert not (tmp_path / "impactlab-data").exists()
    # --data-dir wins over the environment
    assert _cli.main(["demo", "--quick", "--no-progress", "--no-figures", "--workers", "1",
                      "--json", "--data-dir", str(data_dir)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["data_dir"] == str(data_dir) and out["reprocess"]["skipped"] == n
    monkeypatch.delenv("IMPACTLAB_DATA_DIR")
    assert demo_data_dir(None) == Path("impactlab-data") / "demo"


def test_rerun_reads_the_stored_impacts(quick_campaign, monkeypatch, capsys):
    # a rerun on a complete store records, tracks and locates nothing
    data_dir, first = quick_campaign
    import acquisition
    import fitting as _fitting

    def _refuse(*args, **kwargs):
        raise AssertionError("a rerun must not record or locate an impact again")

    monkeypatch.setattr(acquisition, "synthetic_recording", _refuse)
    monkeypatch.setattr(_fitting, "locate_impact", _refuse)
    assert _cli.main(["demo", "--quick", "--no-progress", "--no-figures", "--workers", "1",
                      "--json", "--data-dir", str(data_dir)]) == 0
    again = json.loads(capsys.readouterr().out)
    assert [(g["k_g_s2"], g["consistent"]) for g in again["groups"]] == [
        (g["k_g_s2"], g["consistent"]) for g in first["groups"]]


def test_bad_worker_count_is_refused(tmp_path, capsys):
    assert _cli.main(["demo", "--workers", "0", "--data-dir", str(tmp_path)]) == 2
    assert "`--workers` must be >= 1, got 0" in capsys.readouterr().err
    assert _cli.main(["demo", "--seed", "-2", "--data-dir", str(tmp_path)]) == 2
    assert "`--seed` must be >= 0, got -2" in capsys.readouterr().err
    assert not (tmp_path / "index.sqlite").exists()


def test_within_tolerance_helper():
    from api.campaign import within

    assert within(1.04, 1.0, None)
    assert not within(1.2, 1.0, 0.01)
    assert within(1.2, 1.0, 0.1)
    assert not within(math.inf, 1.0, 0.1)


def test_the_verdict_summary_sets_the_agreements_beside_chance():
    from api.cli._cmd_demo import verdict_summary

    def group(expected, agrees):
        return {"expected_consistent": expected, "verdict_agrees": agrees}

    groups = [group(False, True)] * 4 + [group(True, True)] * 8 + [group(True, False), group(None, None)]
    assert verdict_summary(groups) == (
        "verdicts agreeing with the truth: 12 of 13 (at the 5 % level, honest errors call a constant "
        "group not constant 1 time in 20: ~0.5 of these 9 by chance)")
    assert verdict_summary([group(False, True)]) == "verdicts agreeing with the truth: 1 of 1"
    assert verdict_summary([]) == "verdicts agreeing with the truth: 0 of 0"


def test_holm_controls_the_family_and_the_summary_reports_it():
    from api.cli._cmd_demo import holm_not_constant, verdict_summary

    # known answers: m = 4 at 5 %: 0.001 < 0.0125, 0.012 < 0.0167, 0.03 > 0.025 stops (0.04 too)
    assert holm_not_constant([0.03, 0.001, 0.04, 0.012], 0.05) == [False, True, False, True]
    assert holm_not_constant([0.2, 0.5], 0.05) == [False, False]
    assert holm_not_constant([], 0.05) == []
    # one p at the family's first threshold is not below it
    assert holm_not_constant([0.025, 0.9], 0.05) == [False, False]
    # the family-wise false alarms of constant groups stay below the level (seeded uniform p-values)
    rng = np.random.default_rng(7)
    alarms = np.mean([any(holm_not_constant(rng.uniform(size=9), 0.05)) for _ in range(4000)])
    assert 0.03 < alarms < 0.05 + 3 * np.sqrt(0.05 * 0.95 / 4000)

    def group(expected, p):
        consistent = p >= 0.05
        return {"expected_consistent": expected, "verdict_agrees": consistent == expected,
                "consistency_pvalue": p}

    # the demo's seed 0: four light groups far below, one constant group's false alarm at 0.045
    groups = ([group(False, p) for p in (6e-68, 4e-50, 3.5e-6, 1.4e-10)]
              + [group(True, p) for p in (0.36, 0.37, 0.61, 0.096, 0.045, 0.97, 0.83, 0.19, 0.33)])
    assert verdict_summary(groups).endswith(
        "~0.5 of these 9 by chance); family-wise (Holm, 5 % over the 13 groups): 13 of 13")
    # a light group Holm cannot tell from constant counts against it
    weak = groups[:3] + [group(False, 0.01)] + groups[4:]
    assert verdict_summary(weak).endswith("family-wise (Holm, 5 % over the 13 groups): 12 of 13")
