"""The demo as a test of the paper (issue 15): verdicts beside the truth, exponents, false alarms.

Both tests run the demo's own path (synthetic camera -> store -> velocimetry
-> fits -> analysis) and are marked slow: the full default campaign (39
drops) takes about 100 CPU-s, the false-alarm check about 40.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import math
import os

import pytest
from scipy.stats import chi2

from api import cli as _cli
from api.campaign import campaign_specs, run_campaign


@pytest.fixture(scope="module")
def full_demo(tmp_path_factory):
    """``impactlab demo --json`` of the full campaign, run once for all xdist workers.

    The workers share the session's root temp directory; the first to take
    the lock runs the demo, the others read its JSON (pytest-xdist's recipe
    for session data, with fcntl instead of filelock).
    """
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent
    done = root / "full-demo.json"
    with open(root / "full-demo.lock", "a+") as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        if not done.is_file():
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                code = _cli.main(["demo", "--json", "--no-progress", "--no-figures",
                                  "--workers", "2", "--data-dir", str(root / "full-demo")])
            assert code == 0, out.getvalue()
            done.write_text(out.getvalue(), encoding="utf-8")
    return json.loads(done.read_text(encoding="utf-8"))


@pytest.mark.slow
def test_full_demo_marks_the_shape_effect_region_not_constant(full_demo):
    groups = full_demo["groups"]
    assert full_demo["reprocess"]["failed"] == 0
    region = [g for g in groups if g["region"]]
    assert {g["projectile"] for g in region} == {
        "hollow_pp_ball", "wood_ball", "delrin_ball", "ptfe_ball"}
    for group in region:  # Fig. 2's crosses: k, d1 depend on impact speed
        assert group["shallow"] and group["expected_consistent"] is False
        assert group["consistent"] is False, group
        assert not group["in_scaling_fit"]
    constant = [g for g in groups if not g["region"]]
    assert len(constant) == 9 and all(g["expected_consistent"] for g in constant)
    assert all(g["in_scaling_fit"] == g["consistent"] for g in constant)


# Before the contact's error was honest (20 kHz, seed 0): 3 of the 9 constant
# groups got p < 0.05, over four such runs 11 of 38. The cause was measured:
# locate_impact's z_contact_err_cm was 1.4-2.4x too small (velocimetry's
# position errors wander, and the contact fit absorbs the wander), and the
# per-trial fits shrank that error with the speed noise inflation.
@pytest.mark.slow
def test_full_demo_constant_groups_are_constant(full_demo):
    constant = [g for g in full_demo["groups"] if not g["region"]]
    # the nominal false-alarm rate is 5 %; P(>= 3 of 9) = 0.8 %
    false_alarms = [g for g in constant if not g["consistent"]]
    assert len(false_alarms) <= 2, [(g["projectile"], g["medium"], g["consistency_pvalue"])
                                    for g in false_alarms]


@pytest.mark.slow
def test_full_demo_exponents_contain_the_generating_values(full_demo):
    outside_paper = []
    for e in full_demo["exponents"]:
        assert e["n_points"] >= 4 and e["dof"] >= 2, e
        low, high = e["interval"]
        assert low < e["exponent"] < high
        # the drawn truths' exponents (the generating values) lie in the 99.7 % interval
        assert low <= e["truth_exponent"] <= high, e
        assert e["contains_truth"] is True
        assert e["contains_paper"] is (low <= e["paper"] <= high)
        if not e["contains_paper"]:
            outside_paper.append(e["name"])
        # non-circular: the drawn truths' exponent is not the paper's
        assert abs(e["truth_exponent"] - e["paper"]) > 1e-3
    # The paper's exponents are the population the truths are drawn about: the
    # scatter-based t interval should contain them in 99.7 % of campaigns. Measured
    # on 300 truth draws of the 9 constant groups: missed in 0.7, 0, 1.3 and 0.3 % of
    # draws (d1-rho, k-rho, d1-mu, k-mu). Seed 0 is such a draw for d1 vs mu: its
    # truths' exponent -0.574 (recovered to 3e-5) lies 6 scatter-sigmas (0.069, from
    # 6 dof) from the paper's -1. So at most one exponent may miss the paper's value.
    assert len(outside_paper) <= 1, outside_paper


@pytest.mark.slow
def test_false_alarms_on_constant_groups_over_seeds(tmp_path):
    # two dense pairs (outside the shape-effect region: constant-coefficient
    # scenes) over four campaign seeds, each from 3, 15 and 50 cm: 8 groups
    pairs = {("steel_ball_2p54cm", "glass_beads"), ("tungsten_carbide_ball", "glass_beads")}
    verdicts = []
    for seed in (1, 2, 3, 4):
        specs = [s for s in campaign_specs(seed=seed) if (s.projectile, s.medium) in pairs]
        assert len(specs) == 6 and not any(s.shallow for s in specs)
        analysis, report, _ = run_campaign(tmp_path / f"seed{seed}", specs=specs, n_workers=1,
                                           progress=False, figures=False)
        assert report.count("failed") == 0
        verdicts += [(seed, g.projectile, g.consistency_pvalue) for g in analysis.groups]
    assert len(verdicts) == 8
    # nominal 5 % per group: P(>= 3 of 8) = 0.6 %
    false_alarms = [v for v in verdicts if v[2] < 0.05]
    assert len(false_alarms) <= 2, verdicts
    # and the p-values look uniform: Fisher's combination (chi2 with 16 dof) above 0.001.
    # Measured with the tracks' stated error model propagated into the fits (velocimetry's
    # Track.error_model, fitting.TrackNoise): none (p 0.50-0.98), Fisher 0.9997 (conservative).
    # With a noise model fitted to each track's residuals instead (fitting.segment_noise
    # before tracks stated theirs): 2 false alarms (p 0.021, 0.008), Fisher 0.14. With the inflation
    # model before it: none (p 0.25-0.98), Fisher 0.93; before the contact's errors included
    # the velocimetry's wandering position error: 2 (p 0.0013, 0.0024), Fisher 0.004
    fisher = -2.0 * sum(math.log(max(v[2], 1e-300)) for v in verdicts)
    assert chi2.sf(fisher, 2 * len(verdicts)) > 1e-3, verdicts
