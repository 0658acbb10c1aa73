"""Realistic printed-rod scenes: seeded, with truth and a per-frame Cramer-Rao bound."""

from __future__ import annotations

import numpy as np
import pytest

from acquisition import SCENES, Optics, SyntheticCamera, realistic_scene
from acquisition._optics import StripePrint
from acquisition._scenes import frame_crlb_px, full_well_for_snr, scene_optics
from velocimetry import crlb_px


@pytest.fixture(scope="module")
def drop():
    return realistic_scene("steel-5cm-dropped", seed=3, n_frames=120)


def test_scene_record_is_consistent(drop):
    rec = drop.recording
    assert rec.frames.shape == (120, 512, 48) and rec.frames.dtype == np.uint16  # 12-bit
    assert drop.family == "dropped" and rec.meta["scene"]["name"] == "steel-5cm-dropped"
    np.testing.assert_allclose(drop.z_px * drop.cm_per_px, drop.z_cm)
    np.testing.assert_allclose(drop.shift_px, -(drop.z_px - drop.z_px[0]))
    np.testing.assert_allclose(drop.z_cm, rec.meta["truth"]["z_cm"])
    assert drop.snr == pytest.approx(25.0, rel=1e-6)
    assert np.all(np.diff(rec.frame_ids) >= 1) and rec.frame_ids[-1] > 119  # frames were dropped
    assert np.all(drop.crlb_px > 0) and np.all(np.isfinite(drop.crlb_px))
    assert drop.crlb_cm == pytest.approx(drop.crlb_px * drop.cm_per_px)


def test_print_parameters_are_drawn_in_the_stated_ranges():
    for seed in range(5):
        optics = scene_optics(25.0, 12, np.random.default_rng(seed))
        assert 0.45 <= optics.duty_cycle <= 0.55
        assert 0.01 <= optics.print_jitter_px / optics.pitch_px <= 0.02
        assert 0.02 <= optics.ink_variation <= 0.05
        assert abs(optics.illumination_tilt) <= 0.15 and optics.flicker_rms == 0.005
        assert abs(optics.pitch_px - round(optics.pitch_px)) >= 0.15


@pytest.mark.parametrize("snr,bits", [(5.0, 8), (25.0, 12), (100.0, 8), (100.0, 12)])
def test_full_well_gives_the_snr(snr, bits):
    optics = scene_optics(snr, bits, np.random.default_rng(0))
    from acquisition._optics import stripe_snr

    assert stripe_snr(optics) == pytest.approx(snr, rel=1e-9)
    assert full_well_for_snr(snr, bits) == pytest.approx(optics.full_well_e)


def test_seeded_and_different_per_seed():
    a = realistic_scene("steel-rest-release", seed=1, n_frames=4)
    b = realistic_scene("steel-rest-release", seed=1, n_frames=4)
    c = realistic_scene("steel-rest-release", seed=2, n_frames=4)
    np.testing.assert_array_equal(a.recording.frames, b.recording.frames)
    assert a.params["pitch_px"] != c.params["pitch_px"]


def test_held_at_rest_then_released():
    scene = realistic_scene("steel-rest-release", seed=0, n_frames=400)
    held = int(round(0.01 * 20_000))  # hold_s = 10 ms at 20 kHz
    assert np.all(scene.z_cm[:held - 1] == scene.z_cm[0])
    assert scene.z_cm[held + 5] < scene.z_cm[0] and scene.z_cm[-1] < scene.z_cm[0] - 0.04  # falling


def test_crlb_known_answer_for_gaussian_noise():
    """Read noise only, flat light, no blur: the bound is sigma / sqrt(sum over pixels of slope^2)."""
    optics = Optics(rows=128, cols=8, rod_width_px=8.0, illumination_rows=0.0, illumination_cols=0.0,
                    background=0.0, motion_blur=False, shot_noise=False, bit_depth=None, read_noise_e=40.0,
                    flicker_amplitude=0.0, flicker_rms=0.0, ink_variation=0.03)
    with SyntheticCamera("steel_ball_2p54cm", "glass_beads", free_fall_cm=5.0, optics=optics) as camera:
        t = np.array([0.0, 1e-3])
        bound = frame_crlb_px(camera, t)
        z, _ = camera.scene.state(camera.t_start_s + t)
        shift = -z / optics.cm_per_px
    printed = camera._print
    h = 1e-4
    for i in range(2):
        slope = (printed.row_profile(shift[i] + h, 128) - printed.row_profile(shift[i] - h, 128)) / (2 * h)
        counts = slope * (optics.bright_level - optics.dark_level) * optics.full_scale  # per px of shift
        sigma = optics.read_noise_e * optics.full_scale / optics.full_well_e
        assert bound[i] == pytest.approx(crlb_px(counts, sigma, n_columns=8), rel=1e-5)


def test_ink_variation_moves_with_the_rod_and_is_off_by_default():
    rng = np.random.default_rng(4)
    plain = StripePrint.from_optics(Optics(), np.random.default_rng(4))
    assert plain.ink is None
    inked = StripePrint.from_optics(Optics(ink_variation=0.05), rng)
    np.testing.assert_array_equal(inked.err_lead, plain.err_lead)  # edges drawn first, unchanged
    a = inked.row_profile(np.array([0.0]), 64)[0]
    b = inked.row_profile(np.array([7.0]), 71)[0]
    np.testing.assert_allclose(a, b[7:], atol=1e-12)  # the pattern moves rigidly with the rod
    assert not np.allclose(a, plain.row_profile(np.array([0.0]), 64)[0])


def test_unknown_scene_and_bad_arguments():
    with pytest.raises(ValueError, match="`name` must be one of"):
        realistic_scene("nope")
    with pytest.raises(ValueError, match="`n_frames` must be an integer >= 2"):
        realistic_scene("steel-40cm", n_frames=1)
    with pytest.raises(ValueError, match="`illumination_tilt` must be finite"):
        Optics(illumination_tilt=0.9)
    assert set(s[0] for s in SCENES.values()) == {"fall", "dropped", "rest-release", "snr"}
