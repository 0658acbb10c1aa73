"""The ``impactlab acquire`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acquisition import read_recording
from api.cli import main

SMALL = ["--rows", "32", "--cols", "8", "--no-progress"]


def test_synthetic_to_hdf5(tmp_path, capsys):
    out = tmp_path / "drop.h5"
    code = main(["acquire", "--camera", "synthetic", "--projectile", "hollow_pp_ball",
                 "--medium", "rice", "--drop-height", "4", "--frames", "50", "--frame-rate",
                 "10000", "--bit-depth", "8", "--seed", "3", "--output", str(out), "--json",
                 *SMALL])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    recording = read_recording(out)
    assert len(recording) == summary["n_frames"] == 50
    assert recording.frames.dtype == np.uint8 and recording.frames.shape[1:] == (32, 8)
    assert recording.meta["frame_rate_hz"] == 10000.0
    assert recording.meta["sample"]["projectile"] == "hollow_pp_ball"
    assert recording.meta["truth"]["v0_cm_s"] == pytest.approx(np.sqrt(2 * 980.0 * 4))
    assert summary["truth"]["v0_cm_s"] == pytest.approx(recording.meta["truth"]["v0_cm_s"])


def test_auto_warns_on_stderr(tmp_path, capsys, monkeypatch):
    import acquisition._open as opener

    monkeypatch.setattr(opener, "_open_auto", _auto_without_devices(opener._open_auto))
    code = main(["acquire", "--drop-height", "2", "--frames", "5", "--output",
                 str(tmp_path / "a.h5"), *SMALL])
    assert code == 0
    captured = capsys.readouterr()
    assert "warning: no real camera available" in captured.err
    assert "from synthetic" in captured.out
    assert read_recording(tmp_path / "a.h5").meta["fallback"]["requested"] == "auto"


def _auto_without_devices(open_auto):
    def patched(options):
        return open_auto({**options, "devices": ()})
    return patched


def test_file_camera_into_a_store(tmp_path, capsys):
    source = tmp_path / "src.h5"
    assert main(["acquire", "--camera", "synthetic", "--frames", "20", "--output", str(source),
                 *SMALL]) == 0
    capsys.readouterr()
    store_dir = tmp_path / "store"
    code = main(["acquire", "--camera", f"file:{source}", "--store", str(store_dir), "--json",
                 "--no-progress"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    from api.store import TrialStore

    stored = TrialStore(store_dir).read_recording(summary["trial_id"])
    np.testing.assert_array_equal(stored.frames, read_recording(source).frames)


def test_errors(tmp_path, capsys):
    assert main(["acquire", "--camera", "synthetic", *SMALL]) == 2
    assert "give --output FILE and/or --store DIR" in capsys.readouterr().err
    assert main(["acquire", "--camera", f"file:{tmp_path / 'none'}", "--output",
                 str(tmp_path / "x.h5"), "--no-progress"]) == 2
    assert "no such file or directory" in capsys.readouterr().err
    assert main(["acquire", "--camera", "synthetic", "--projectile", "granite", "--output",
                 str(tmp_path / "x.h5"), *SMALL]) == 2
    assert "unknown --projectile 'granite'" in capsys.readouterr().err
    assert main(["acquire", "--camera", "nikon", "--output", str(tmp_path / "x.h5")]) == 2
    assert "unknown camera source 'nikon'" in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()


def test_motion_trigger_on_a_recorded_file(tmp_path, capsys):
    from acquisition import SyntheticCamera

    probe = SyntheticCamera(free_fall_cm=1.0)
    with SyntheticCamera(free_fall_cm=1.0, t_start_s=probe.scene.t_release_s - 40 / 20_000.0,
                         rows=64, cols=16, rod_width_px=8.0, seed=2) as camera:
        camera.record(200).save(tmp_path / "held.h5")
    out = tmp_path / "cut.h5"
    code = main(["acquire", "--camera", f"file:{tmp_path / 'held.h5'}", "--trigger", "motion",
                 "--pre-trigger", "30", "--frames", "10", "--output", str(out), "--no-progress"])
    assert code == 0
    recording = read_recording(out)
    trigger = recording.meta["trigger"]
    assert len(recording) == 40 and trigger["index"] == 30
    assert 40 < trigger["frame_id"] < 80
    assert recording.meta["truth"]["v_cm_s"][0] == 0.0  # the pre-trigger frames saw it at rest


def test_auto_fallback_is_unmistakable_or_refused(tmp_path, capsys, monkeypatch):
    import acquisition._open as opener

    monkeypatch.setattr(opener, "_open_auto", _auto_without_devices(opener._open_auto))
    store_dir = tmp_path / "store"
    assert main(["acquire", "--drop-height", "2", "--frames", "5", "--store", str(store_dir),
                 "--json", *SMALL]) == 0
    captured = capsys.readouterr()
    assert "NO REAL CAMERA: recording from the SYNTHETIC camera" in captured.err
    summary = json.loads(captured.out)
    assert summary["synthetic"] is True
    from api.store import TrialStore

    assert TrialStore(store_dir).read_trial(summary["trial_id"])["synthetic"] is True
    assert main(["acquire", "--require-camera", "--frames", "5", "--output",
                 str(tmp_path / "r.h5"), *SMALL]) == 2
    err = capsys.readouterr().err
    assert "no real camera answered and --require-camera forbids the synthetic fallback" in err
    assert not (tmp_path / "r.h5").exists()


def test_motion_trigger_on_a_held_synthetic_rod(tmp_path, capsys):
    out = tmp_path / "held.h5"
    assert main(["acquire", "--camera", "synthetic", "--drop-height", "2", "--trigger", "motion",
                 "--pre-trigger", "4", "--frames", "30", "--output", str(out), "--json",
                 *SMALL]) == 0
    summary = json.loads(capsys.readouterr().out)
    recording = read_recording(out)
    assert summary["n_frames"] == len(recording) == 30 + 4
    # the rod rests 2 ms (--hold default under --trigger motion), then falls
    release = recording.meta["truth"]["t_release_s"]
    assert release == pytest.approx(0.002, abs=1e-4)
    # the trigger fires within the first ~millisecond of motion, never before the release
    trigger_t = recording.meta["trigger"]["timestamp_s"]
    assert release < trigger_t < release + 1e-3
    assert recording.timestamps_s[4] == pytest.approx(trigger_t)


def test_trigger_timeout_is_a_clear_error(tmp_path, capsys):
    # the rod rests 1 s; the trigger gives up after 5 ms (100 frames at 20 kHz)
    code = main(["acquire", "--camera", "synthetic", "--drop-height", "2", "--trigger", "motion",
                 "--hold", "1", "--trigger-timeout", "0.005", "--frames", "10", "--output",
                 str(tmp_path / "t.h5"), *SMALL])
    assert code == 2
    err = capsys.readouterr().err
    assert "no motion trigger within --trigger-timeout 0.005 s" in err
    assert main(["acquire", "--camera", "synthetic", "--trigger-timeout", "0", "--output",
                 str(tmp_path / "t.h5"), *SMALL]) == 2
    assert "--trigger-timeout must be > 0 seconds, got 0.0" in capsys.readouterr().err


def test_file_footage_without_a_projectile_is_unknown(tmp_path, capsys):
    source = tmp_path / "bare.h5"
    assert main(["acquire", "--camera", "synthetic", "--frames", "20", "--output", str(source),
                 *SMALL]) == 0
    recording = read_recording(source)
    import acquisition

    meta = {k: v for k, v in recording.meta.items() if k not in ("sample", "truth")}
    acquisition.Recording(recording.frames, recording.timestamps_s, recording.frame_ids,
                          {**meta, "source": "file"}).save(source)
    capsys.readouterr()
    store_dir = tmp_path / "store"
    assert main(["acquire", "--camera", f"file:{source}", "--store", str(store_dir), "--json",
                 "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    from api.store import TrialStore

    trial = TrialStore(store_dir).read_trial(summary["trial_id"])
    assert trial["meta"]["projectile"] is None and trial["synthetic"] is False
    stored = TrialStore(store_dir).read_recording(summary["trial_id"])
    assert stored.meta["sample"]["projectile"] == "unknown"
