"""The committed sample recordings: golden numbers, truth, size, reproducibility."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fitting
from acquisition import read_recording, synthetic_recording
from tests.acquisition.conftest import fundamental_shift_px

SAMPLES = Path(__file__).resolve().parents[2] / "sample_frames"

# file: (projectile, free fall cm, frame rate Hz, frames, contact index, v0 cm/s,
#        final depth cm, sum of all counts)
GOLDEN = {
    "steel_beads_h5.h5": ("steel_ball_2p54cm", 5.0, 8000.0, 618, 75, 98.99494936611666,
                          3.640522472099442, 98243984),
    "steel_beads_h20.h5": ("steel_ball_2p54cm", 20.0, 16000.0, 1080, 130, 197.9898987322333,
                           5.288942606626565, 170341731),
    "pp_beads_h10.h5": ("hollow_pp_ball", 10.0, 15000.0, 444, 54, 140.0, 0.8684752054268869,
                        70515547),
    "alcyl_beads_h10.h5": ("aluminum_cylinder_1p27x10p16cm", 10.0, 15000.0, 567, 68, 140.0,
                           1.714947769872257, 90023911),
}


def test_sizes_and_readme():
    sizes = {name: (SAMPLES / name).stat().st_size for name in GOLDEN}
    assert sum(sizes.values()) <= 8e6
    assert all(0.5e6 < size < 2.5e6 for size in sizes.values())
    readme = (SAMPLES / "README.md").read_text()
    for name in GOLDEN:
        assert f"| {name} |" in readme


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_numbers_and_truth(name):
    projectile, height, rate, n, contact, v0, depth, total = GOLDEN[name]
    recording = read_recording(SAMPLES / name)
    truth, sample = recording.meta["truth"], recording.meta["sample"]
    assert recording.frames.shape == (n, 160, 20) and recording.frames.dtype == np.uint8
    assert int(recording.frames.sum(dtype=np.int64)) == total
    assert recording.meta["frame_rate_hz"] == rate and recording.meta["bit_depth"] == 8
    assert truth["contact_index"] == contact
    assert truth["v0_cm_s"] == pytest.approx(v0, rel=1e-12)
    assert truth["v0_cm_s"] == pytest.approx(np.sqrt(2 * fitting.G_CM_S2 * height), rel=1e-12)
    assert truth["final_depth_cm"] == pytest.approx(depth, rel=1e-12)
    k, d1 = fitting.predict_drag(fitting.PROJECTILES[projectile], fitting.MEDIA["glass_beads"])
    assert (truth["k"], truth["d1"]) == pytest.approx((k, d1), rel=1e-12)
    mass = fitting.PROJECTILES[projectile].mass_g
    assert fitting.final_depth(v0, m=mass, k=k, d1=d1) == pytest.approx(depth, rel=1e-10)
    assert sample["projectile"] == projectile and sample["medium"] == "glass_beads"
    assert sample["free_fall_cm"] == height
    assert truth["z_cm"][-1] == -depth and truth["t_s"][contact - 1] < truth["t_contact_s"]


def test_sample_stripes_move_with_the_truth():
    recording = read_recording(SAMPLES / "steel_beads_h20.h5")
    pitch_px = recording.meta["stripe_pitch_cm"] / recording.meta["cm_per_px"]
    estimate = fundamental_shift_px(recording.frames, pitch_px, column=10)
    z = recording.meta["truth"]["z_cm"]
    error = estimate + (z - z[0]) / recording.meta["cm_per_px"]
    assert np.sqrt(np.mean(error**2)) < 0.25  # one noisy 8-bit column, 160 rows


def test_sample_is_reproducible():
    stored = read_recording(SAMPLES / "pp_beads_h10.h5")
    again = synthetic_recording("hollow_pp_ball", "glass_beads", free_fall_cm=10.0,
                                frame_rate_hz=15000.0, seed=13, rows=160, cols=20,
                                rod_width_px=10.0, bit_depth=8, cm_per_px=0.0035,
                                stripe_pitch_cm=0.03)
    np.testing.assert_array_equal(again.frames, stored.frames)
    np.testing.assert_array_equal(again.timestamps_s, stored.timestamps_s)
