"""``impactlab fit``: k and d1 from recording files and stored trials, per trial and jointly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import acquisition
from api import cli as _cli
from api.store import TrialStore

SAMPLE_FILES = sorted((Path(__file__).resolve().parents[3] / "sample_frames").glob("*.h5"))


def _close(value, truth, error, *, n_sigma=4.0, rtol=0.05):
    return abs(value - truth) <= max(rtol * abs(truth), n_sigma * (error or 0.0))


def _record(path: Path, height: float, seed: int) -> Path:
    acquisition.synthetic_recording(
        "steel_ball_2p54cm", "glass_beads", free_fall_cm=height, seed=seed,
        rows=64, cols=16, rod_width_px=8.0).save(path)
    return path


def _run_json(capsys, *argv):
    code = _cli.main(["fit", *argv, "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return json.loads(captured.out)


def test_file_fit_recovers_the_truth(tmp_path, capsys):
    path = _record(tmp_path / "drop.h5", 20.0, 1)
    out = _run_json(capsys, str(path))
    (result,) = out["results"]
    assert out["joint"] is None
    fit, truth = result["fit"], result["truth"]
    assert result["status"] == fit["status"] == "warning"
    assert [r["code"] for r in result["reasons"]] == ["synthetic_source"]
    assert _close(fit["k_g_s2"], truth["k_g_s2"], fit["stderr"]["k_g_s2"])
    assert _close(fit["d1_cm"], truth["d1_cm"], fit["stderr"]["d1_cm"])
    assert fit["v0_cm_s"] == pytest.approx(truth["v0_cm_s"], rel=0.01)
    assert not {"k", "d1", "v0", "f0"} & (set(fit) | set(fit["stderr"]) | set(truth))
    assert fit["impact"]["depth_cm"] == pytest.approx(truth["final_depth_cm"], rel=0.03)


def test_joint_fit_of_files(tmp_path, capsys):
    paths = [str(_record(tmp_path / f"drop{i}.h5", h, i)) for i, h in enumerate((5.0, 30.0))]
    out = _run_json(capsys, *paths, "--joint")
    assert [f["target"] for f in out["results"]] == paths
    joint, truth = out["joint"], out["results"][0]["truth"]
    assert _close(joint["k_g_s2"], truth["k_g_s2"], joint["stderr"]["k_g_s2"])
    assert _close(joint["d1_cm"], truth["d1_cm"], joint["stderr"]["d1_cm"])
    assert len(joint["v0_cm_s"]) == 2
    assert [f["d1_cm"] is not None for f in joint["per_trial"]] == [True, True]


def test_stored_trials_are_fitted_and_joined(quick_campaign, capsys):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trials = [t for t in store.list_trials() if t["meta"]["projectile"]["slug"] == "delrin_ball"]
    ids = [t["trial_id"] for t in trials]
    out = _run_json(capsys, *ids, "--data-dir", str(data_dir), "--joint")
    # the demo fitted the same track with the same model: no identical new version
    assert [(f["fit_version"], f["reused"]) for f in out["results"]] == [(1, True), (1, True)]
    for tid in ids:
        assert store.list_fits(tid) == [1]
    truth = trials[0]["meta"]["truth"]
    assert _close(out["joint"]["k_g_s2"], truth["k"], out["joint"]["stderr"]["k_g_s2"])
    assert out["joint"]["trial_ids"] == ids


def test_text_output_lists_fit_and_truth(tmp_path, capsys):
    path = _record(tmp_path / "drop.h5", 10.0, 2)
    assert _cli.main(["fit", str(path)]) == 0
    out = capsys.readouterr().out
    assert "k [g/s^2]" in out and "d1 truth" in out
    assert "warning (synthetic_source)" in out
    truth = acquisition.read_recording(path).meta["truth"]
    assert f"{truth['k']:.4g}" in out


def test_missing_mass_needs_the_option(tmp_path, capsys):
    recording = acquisition.synthetic_recording(
        "delrin_ball", "glass_beads", free_fall_cm=5.0, rows=64, cols=16, rod_width_px=8.0)
    meta = {key: value for key, value in recording.meta.items() if key != "sample"}
    bare = acquisition.Recording(recording.frames, recording.timestamps_s, recording.frame_ids, meta)
    bare.save(tmp_path / "bare.h5")
    assert _cli.main(["fit", str(tmp_path / "bare.h5")]) == 1
    out = capsys.readouterr().out
    assert "FAILED (not_fitted)" in out
    assert "bare.h5: failed: the recording has no projectile mass; give --mass-g or --projectile" in out
    out = _run_json(capsys, str(tmp_path / "bare.h5"), "--mass-g",
                    str(recording.meta["sample"]["mass_g"]))
    fit = out["results"][0]["fit"]
    assert _close(fit["k_g_s2"], recording.meta["truth"]["k"], fit["stderr"]["k_g_s2"])


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=[p.name for p in SAMPLE_FILES])
def test_sample_frames_fit_their_truth(path, capsys):
    recording = acquisition.read_recording(path)
    truth = recording.meta.get("truth") or {}
    assert "k" in truth and recording.meta["sample"]["mass_g"] > 0
    fit = _run_json(capsys, str(path))["results"][0]["fit"]
    assert np.isfinite(fit["k_g_s2"])
    assert _close(fit["k_g_s2"], truth["k"], fit["stderr"]["k_g_s2"], rtol=0.1)
