"""``impactlab process``: tracks recording files and stored trials."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import acquisition
import velocimetry
from api import cli as _cli
from api.store import TrialStore

SAMPLE_FILES = sorted((Path(__file__).resolve().parents[3] / "sample_frames").glob("*.h5"))


@pytest.fixture
def recording_file(tmp_path) -> Path:
    recording = acquisition.synthetic_recording(
        "steel_ball_2p54cm", "glass_beads", free_fall_cm=10.0, seed=3,
        rows=64, cols=16, rod_width_px=8.0)
    path = tmp_path / "drop.h5"
    recording.save(path)
    return path


def _run_json(capsys, *argv):
    code = _cli.main(["process", *argv, "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    (result,) = json.loads(captured.out)["results"]
    return result


def test_file_track_follows_the_true_motion(recording_file, capsys):
    out = _run_json(capsys, str(recording_file))
    recording = acquisition.read_recording(recording_file)
    truth = recording.meta["truth"]
    assert out["kind"] == "file" and out["summary"]["n_frames"] == len(recording)
    z = np.array([np.nan if v is None else v for v in out["track"]["z_cm"]], dtype=float)
    true_z = np.asarray(truth["z_cm"]) - np.asarray(truth["z_cm"])[0]
    assert np.nanmax(np.abs(z - true_z)) < 0.02  # cm, over a ~6 cm drop
    assert out["summary"]["max_speed_cm_s"] == pytest.approx(
        np.max(np.abs(truth["v_cm_s"])), rel=0.03)


def test_preset_and_overrides_reach_velocimetry(recording_file, capsys):
    out = _run_json(capsys, str(recording_file), "--preset", "fast", "--set", "sg_window=9")
    fast = velocimetry.PRESETS["fast"]
    assert out["track"]["settings"]["pitch_frames"] == fast["pitch_frames"]  # the fast preset
    assert out["track"]["settings"]["sg_window"] == 9


def test_text_output_is_a_table(recording_file, capsys):
    assert _cli.main(["process", str(recording_file)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:5] == ["target", "version", "status", "frames", "valid"]
    assert "warning (synthetic_source)" in lines[2]
    assert lines[2].startswith(str(recording_file))


def test_stored_trial_gets_a_new_track_version(quick_campaign, capsys):
    data_dir, _ = quick_campaign
    store = TrialStore(data_dir)
    trial_id = store.list_trials()[0]["trial_id"]
    out = _run_json(capsys, trial_id, "--data-dir", str(data_dir), "--preset", "fast")
    assert out["kind"] == "trial" and out["track_version"] == 2
    assert store.list_tracks(trial_id) == [1, 2]
    assert store.read_track(trial_id, 2)["provenance"]["requested_settings"] == {"preset": "fast"}
    assert out["summary"]["n_valid"] == int(np.sum(store.read_track(trial_id, 2)["valid"]))


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=[p.name for p in SAMPLE_FILES])
def test_sample_frames_are_tracked(path, capsys):
    out = _run_json(capsys, str(path))
    recording = acquisition.read_recording(path)
    assert out["summary"]["n_frames"] == len(recording)
    assert out["summary"]["n_valid"] >= 0.9 * len(recording)
    truth = recording.meta.get("truth") or {}
    if "z_cm" in truth:
        z = np.array([np.nan if v is None else v for v in out["track"]["z_cm"]], dtype=float)
        true_z = np.asarray(truth["z_cm"]) - np.asarray(truth["z_cm"])[0]
        assert np.nanmedian(np.abs(z - true_z)) < 0.01


def test_unknown_target_without_store(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _cli.main(["process", "missing.h5", "--data-dir", str(tmp_path / "none")]) == 2
    assert "'missing.h5' is not a file and there is no trial store at" in capsys.readouterr().err


def test_unknown_trial_id(quick_campaign, capsys):
    data_dir, _ = quick_campaign
    assert _cli.main(["process", "ffffffffffffffff", "--data-dir", str(data_dir)]) == 1
    assert "ffffffffffffffff: failed: unknown trial 'ffffffffffffffff'" in (
        capsys.readouterr().out)


def test_sample_frames_are_present():
    # the parametrised sample-file tests above would silently vanish without them
    assert [p.name for p in SAMPLE_FILES] == sorted(
        ["alcyl_beads_h10.h5", "pp_beads_h10.h5", "steel_beads_h20.h5", "steel_beads_h5.h5"])


def test_out_saves_the_track_with_z_from_the_surface(recording_file, tmp_path, capsys):
    out = _run_json(capsys, str(recording_file), "--out", str(tmp_path / "saved"))
    assert out["files"] == [str(tmp_path / "saved" / "drop-track.csv"),
                            str(tmp_path / "saved" / "drop-track.json")]
    assert out["z_origin"] == "surface"
    lines = (tmp_path / "saved" / "drop-track.csv").read_text().splitlines()
    assert lines[0] == "# z_origin: surface (z from the surface)"
    assert lines[1] == "t_s,z_cm,v_cm_s,a_cm_s2,z_err_cm,v_err_cm_s,a_err_cm_s2,valid"
    truth = acquisition.read_recording(recording_file).meta["truth"]
    z = np.array([float(line.split(",")[1]) for line in lines[2:]])
    true_z = np.asarray(truth["z_cm"])  # the truth is from the surface already
    assert np.max(np.abs(z - true_z)) < 0.02
    saved = json.loads((tmp_path / "saved" / "drop-track.json").read_text())
    assert saved["status"] == "warning" and saved["summary"] == out["summary"]
