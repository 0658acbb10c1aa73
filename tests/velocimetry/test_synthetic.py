"""track() on acquisition's physics-true synthetic recordings (tests may import any package)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import acquisition
from velocimetry import track


@pytest.fixture(scope="module")
def recording():
    return acquisition.synthetic_recording(
        "steel_ball_2p54cm", "glass_beads", free_fall_cm=5.0, n_frames=600, rows=256, cols=24, seed=3
    )


@pytest.mark.parametrize("preset", ["fast", "accurate"])
def test_synthetic_drop_is_tracked(recording, preset):
    truth = recording.meta["truth"]
    z_true = np.asarray(truth["z_cm"])
    v_true = np.asarray(truth["v_cm_s"])
    contact = int(truth["contact_index"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean recording raises no warning
        tr = track(
            recording.frames, timestamps_s=recording.timestamps_s,
            stripe_pitch_cm=recording.meta["stripe_pitch_cm"], preset=preset,
        )
    cm_per_px = recording.meta["cm_per_px"]
    assert tr.cm_per_px == pytest.approx(cm_per_px, rel=2e-4)
    assert tr.valid.all()
    err_px = tr.z_cm / tr.cm_per_px - (z_true - z_true[0]) / cm_per_px
    assert np.abs(err_px).max() < 0.06  # print irregularities bound the error
    # free fall before contact: v to a fraction of a percent
    sl = slice(20, contact - 20)
    assert np.abs(tr.v_cm_s[sl] - v_true[sl]).max() < 0.002 * np.abs(v_true[sl]).max() + 0.1
    assert tr.quality["snr"] == pytest.approx(truth["snr"], rel=0.5)


def test_synthetic_dropped_frames():
    rec = acquisition.synthetic_recording(
        "steel_ball_2p54cm", "glass_beads", free_fall_cm=5.0, n_frames=600, rows=256, cols=24,
        seed=4, drop_probability=0.02,
    )
    truth = rec.meta["truth"]
    z_true = np.asarray(truth["z_cm"])
    tr = track(rec.frames, timestamps_s=rec.timestamps_s, cm_per_px=rec.meta["cm_per_px"])
    assert tr.quality["dropped_frames"] == rec.meta["dropped_frames"] > 0
    err_px = (tr.z_cm - (z_true - z_true[0])) / rec.meta["cm_per_px"]
    assert np.abs(err_px).max() < 0.08


@pytest.mark.parametrize("preset", ["fast", "balanced"])
def test_synthetic_drop_at_5_khz(preset):
    """0.6 pitch per frame in free fall (the integration defect): the default direction tracks it."""
    rec = acquisition.synthetic_recording(
        "steel_ball_2p54cm", "glass_beads", free_fall_cm=5.0, frame_rate_hz=5000.0, rows=256, cols=24, seed=3
    )
    truth = rec.meta["truth"]
    z_true = np.asarray(truth["z_cm"])
    v_true = np.asarray(truth["v_cm_s"])
    cm_per_px = rec.meta["cm_per_px"]
    pitch_px = rec.meta["stripe_pitch_cm"] / cm_per_px
    assert -np.diff(z_true[:2])[0] / cm_per_px > 0.55 * pitch_px  # aliased without a direction
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = track(
            rec.frames, timestamps_s=rec.timestamps_s, stripe_pitch_cm=rec.meta["stripe_pitch_cm"], preset=preset,
        )
    assert tr.settings["direction"] == "down" and tr.valid.all()
    err_px = tr.z_cm / tr.cm_per_px - (z_true - z_true[0]) / cm_per_px
    assert np.abs(err_px).max() < 0.15  # motion blur over 0.3 pitch and print irregularities
    contact = int(truth["contact_index"])
    sl = slice(10, contact - 10)
    assert np.abs(tr.v_cm_s[sl] - v_true[sl]).max() < 0.005 * np.abs(v_true[sl]).max()
    assert tr.quality["direction_violations"] == 0
