"""The analysis with the tracks' stated noise: the same joint fit as the pipeline's, cached apart."""

from __future__ import annotations

import math

import fitting
import pytest

from api.campaign import analyse_store
from api.campaign._analysis import STATED_NOISE, trial_result
from api.campaign._joint import joint_cache_path, joint_fit
from api.core import read_fit_json
from api.pipeline import fit_stored_trials, impact_segment
from api.store import TrialStore, select_trials


def _groups(store, stated_noise):
    grouped = {}
    for trial_id in select_trials(store):
        result = trial_result(store, trial_id, stated_noise=stated_noise)
        grouped.setdefault((result.projectile, result.medium), []).append(result)
    return grouped


def test_trials_carry_the_pipelines_segment_noise(quick_campaign):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    for trial_id in select_trials(store):
        plain = trial_result(store, trial_id)
        noisy = trial_result(store, trial_id, stated_noise=True)
        assert plain.segment_noise is None and plain.scale_rel_err == 0.0
        segment, _ = impact_segment(store.read_track(trial_id, plain.track_version))
        assert isinstance(noisy.segment_noise, fitting.SegmentNoise)
        assert noisy.segment_noise.size == noisy.segment_depth_cm.size
        assert noisy.scale_rel_err == segment["scale_rel_err"]
        # the stored impact is the one the pipeline locates again: the same samples
        assert noisy.segment_depth_cm.tolist() == plain.segment_depth_cm.tolist()
        assert noisy.segment_speed_cm_s.tolist() == plain.segment_speed_cm_s.tolist()


def test_joint_fit_with_stated_noise_is_fit_stored_trials(quick_campaign):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    for members in _groups(store, stated_noise=True).values():
        ours = read_fit_json(joint_fit(members))
        pipeline = read_fit_json(fit_stored_trials(store, [t.trial_id for t in members]))
        for name in ("k_g_s2", "d1_cm", "consistency_pvalue"):
            assert ours[name] == pytest.approx(pipeline[name], rel=1e-9, abs=1e-12), name
        assert ours["v0_cm_s"] == pytest.approx(pipeline["v0_cm_s"], rel=1e-9)


def test_stated_noise_changes_the_test_and_the_cache_name(quick_campaign):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    assert STATED_NOISE is False  # the demo's default (see the constant's docstring)
    plain = analyse_store(store)
    noisy = analyse_store(store, stated_noise=True)
    assert [g.projectile for g in plain.groups] == [g.projectile for g in noisy.groups]
    plain_groups = _groups(store, stated_noise=False)
    for group in noisy.groups:
        assert all(t.segment_noise is not None for t in group.trials)
        p = group.consistency_pvalue
        assert p is not None and 0.0 <= p <= 1.0 and math.isfinite(group.k)
        members = plain_groups[(group.projectile, group.medium)]
        assert joint_cache_path(data_dir, list(group.trials), "auto") != joint_cache_path(
            data_dir, members, "auto")
    for group in plain.groups:
        assert all(t.segment_noise is None for t in group.trials)
