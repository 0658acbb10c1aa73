"""The synthetic camera: physics of the drop, exact stripe motion, optics effects."""

from __future__ import annotations

import numpy as np
import pytest

import fitting
from acquisition import DropScene, Optics, SyntheticCamera, synthetic_recording
from tests.acquisition.conftest import IDEAL, SMALL, fundamental_shift_px

STEEL, BEADS = "steel_ball_2p54cm", "glass_beads"


def _true_shift_px(recording):
    z = recording.meta["truth"]["z_cm"]
    return -(z - z[0]) / recording.meta["cm_per_px"]


def test_ideal_stripes_move_by_exactly_the_true_displacement(ideal_optics):
    recording = synthetic_recording(STEEL, BEADS, free_fall_cm=10.0, optics=ideal_optics)
    estimate = fundamental_shift_px(recording.frames, ideal_optics.pitch_px, column=8)
    true = _true_shift_px(recording)
    assert true.max() > 1000  # free fall and ~4 cm of penetration
    np.testing.assert_allclose(estimate, true, atol=2e-3)


def test_realistic_stripes_track_the_truth_within_noise():
    recording = synthetic_recording(STEEL, BEADS, free_fall_cm=10.0, rows=256, cols=16,
                                    rod_width_px=8.0, bit_depth=8, seed=4)
    estimate = fundamental_shift_px(recording.frames, recording.meta["optics"]["stripe_pitch_cm"]
                                    / recording.meta["cm_per_px"], column=8)
    error = estimate - _true_shift_px(recording)
    assert np.sqrt(np.mean(error**2)) < 0.06 and np.abs(error).max() < 0.2


def test_motion_blur_alone_does_not_shift_the_stripes():
    optics = Optics(**SMALL, **{**IDEAL, "motion_blur": True})
    recording = synthetic_recording(STEEL, BEADS, free_fall_cm=10.0, optics=optics,
                                    exposure_s=4e-5)
    blurred = recording.frames[:, :, 8]
    sharp = synthetic_recording(STEEL, BEADS, free_fall_cm=10.0, optics=optics.replace(
        motion_blur=False)).frames[:, :, 8]
    truth = recording.meta["truth"]
    moving = np.abs(truth["v_cm_s"]) > 50
    assert np.abs(blurred - sharp)[moving].max() > 0.01  # the blur is there ...
    estimate = fundamental_shift_px(recording.frames, optics.pitch_px, column=8)
    np.testing.assert_allclose(estimate, _true_shift_px(recording), atol=0.01)  # ... unbiased


def test_truth_follows_free_fall_and_the_force_law(ideal_optics):
    recording = synthetic_recording(STEEL, BEADS, free_fall_cm=15.0, optics=ideal_optics)
    truth = recording.meta["truth"]
    g = fitting.G_CM_S2
    assert truth["v0_cm_s"] == pytest.approx(np.sqrt(2 * g * 15.0), rel=1e-12)
    k, d1 = fitting.predict_drag(fitting.PROJECTILES[STEEL], fitting.MEDIA[BEADS])
    mass = fitting.PROJECTILES[STEEL].mass_g
    assert (truth["k"], truth["d1"], truth["mass_g"]) == pytest.approx((k, d1, mass))
    depth = fitting.final_depth(truth["v0_cm_s"], m=mass, k=k, d1=d1)
    assert truth["final_depth_cm"] == pytest.approx(depth, rel=1e-12)
    t, z, v = truth["t_s"], truth["z_cm"], truth["v_cm_s"]
    np.testing.assert_array_equal(t, recording.timestamps_s)
    tau = t - truth["t_contact_s"]
    before = tau < 0
    np.testing.assert_allclose(z[before], -truth["v0_cm_s"] * tau[before] - g * tau[before]**2 / 2,
                               rtol=1e-12, atol=1e-12)
    after = (tau >= 0) & (t < truth["t_stop_s"])
    d_ref, s_ref = fitting.impact_trajectory(tau[after], truth["v0_cm_s"], m=mass, k=k, d1=d1)
    np.testing.assert_allclose(-z[after], d_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(-v[after], s_ref, rtol=1e-9, atol=1e-9)
    resting = t >= truth["t_stop_s"]
    assert resting.sum() >= 20
    np.testing.assert_array_equal(z[resting], -truth["final_depth_cm"])
    np.testing.assert_array_equal(v[resting], 0.0)
    assert truth["contact_index"] == np.searchsorted(t, truth["t_contact_s"])
    sample = recording.meta["sample"]
    assert sample["projectile"] == STEEL and sample["medium"] == BEADS
    assert sample["free_fall_cm"] == 15.0 and sample["mass_g"] == pytest.approx(mass)
    assert sample["mu"] == pytest.approx(fitting.MEDIA[BEADS].mu)


def test_scene_stop_time_is_the_first_zero_speed():
    scene = DropScene(20.0, 70.5, 6.1e4, 8.1)
    t = scene.t_stop_s
    depth, speed = fitting.impact_trajectory(np.array([0.999 * t]), scene.v0_cm_s, m=70.5,
                                             k=6.1e4, d1=8.1)
    assert speed[0] > 0
    z, v = scene.state([-1.0, scene.t_release_s, 0.0, 1.0001 * t])
    np.testing.assert_allclose(z, [20.0, 20.0, 0.0, -scene.final_depth_cm])
    np.testing.assert_allclose(v, [0.0, 0.0, -scene.v0_cm_s, 0.0])
    zero = DropScene(0.0, 70.5, 6.1e4, 8.1)
    assert zero.v0_cm_s == 0 and zero.final_depth_cm > 0 and zero.t_stop_s > 0


def test_deterministic_and_seeded(small_optics):
    kwargs = dict(free_fall_cm=5.0, optics=small_optics, n_frames=40)
    first = synthetic_recording(STEEL, BEADS, seed=1, **kwargs)
    again = synthetic_recording(STEEL, BEADS, seed=1, **kwargs)
    other = synthetic_recording(STEEL, BEADS, seed=2, **kwargs)
    np.testing.assert_array_equal(first.frames, again.frames)
    assert not np.array_equal(first.frames, other.frames)
    with SyntheticCamera(STEEL, BEADS, seed=1, free_fall_cm=5.0, optics=small_optics) as camera:
        np.testing.assert_array_equal(camera.record(40).frames, camera.record(40).frames)


def test_effects_off_make_frames_independent_of_the_seed(ideal_optics):
    a = synthetic_recording(STEEL, BEADS, free_fall_cm=5.0, optics=ideal_optics, seed=1,
                            n_frames=30)
    b = synthetic_recording(STEEL, BEADS, free_fall_cm=5.0, optics=ideal_optics, seed=9,
                            n_frames=30)
    np.testing.assert_array_equal(a.frames, b.frames)
    assert a.frames.dtype == np.float64
    full = ideal_optics.full_scale
    rod = a.frames[:, :, 6:10]
    assert rod.min() >= 0.12 * full - 1e-9 and rod.max() <= 0.72 * full + 1e-9
    np.testing.assert_allclose(a.frames[:, :, :2], 0.03 * full)  # background


@pytest.mark.parametrize(("bits", "dtype"), [(8, np.uint8), (10, np.uint16), (12, np.uint16),
                                             (16, np.uint16)])
def test_quantisation_and_clipping(bits, dtype):
    recording = synthetic_recording(STEEL, BEADS, free_fall_cm=5.0, n_frames=10, rows=64, cols=16,
                                    rod_width_px=8.0, bit_depth=bits, bright_level=1.4)
    assert recording.frames.dtype == dtype and recording.meta["bit_depth"] == bits
    assert recording.frames.max() == 2**bits - 1  # bright stripes clip at full scale
    assert recording.frames.min() > 0


@pytest.mark.parametrize("exact", [False, True])
def test_shot_and_read_noise_match_the_sensor_model(exact):
    # rod held still (released long after the recording), flicker off
    optics = Optics(**SMALL, flicker_amplitude=0.0, flicker_rms=0.0, bit_depth=16,
                    illumination_rows=0.0, illumination_cols=0.0, exact_poisson=exact,
                    background=0.002)  # 32 e: drawn from the Poisson law itself
    recording = synthetic_recording(STEEL, BEADS, free_fall_cm=20.0, n_frames=400,
                                    optics=optics, t_start_s=-1.0, seed=5)
    assert np.all(recording.meta["truth"]["v_cm_s"] == 0)
    frames = recording.frames.astype(float)
    gain_e = optics.full_well_e / optics.full_scale
    mean = frames.mean(axis=0)
    var = frames.var(axis=0, ddof=1)
    expected = (mean * gain_e + optics.read_noise_e**2) / gain_e**2 + 1 / 12
    ratio = var / expected
    assert ratio[:, 6:10].mean() == pytest.approx(1.0, abs=0.03)  # rod
    assert ratio[:, :2].mean() == pytest.approx(1.0, abs=0.03)  # dark background


def test_flicker_and_illumination_profiles():
    recording = synthetic_recording(
        STEEL, BEADS, free_fall_cm=20.0, n_frames=200, t_start_s=-1.0, rows=64, cols=16,
        rod_width_px=8.0, shot_noise=False, read_noise_e=0.0, bit_depth=None,
        flicker_amplitude=0.0, flicker_rms=0.02)
    rod_mean = recording.frames[:, :, 6:10].mean(axis=(1, 2))
    assert np.std(rod_mean) / np.mean(rod_mean) == pytest.approx(0.02, rel=0.2)
    frame = recording.frames[0]
    assert frame[:, 8].mean() > frame[:, 6].mean()  # cylinder shading: brighter at the centre


def test_dropped_frames_and_timestamp_jitter():
    recording = synthetic_recording(STEEL, BEADS, free_fall_cm=5.0, n_frames=2000, rows=32,
                                    cols=8, rod_width_px=4.0, drop_probability=0.02,
                                    timestamp_jitter_s=1e-6, seed=3)
    ids = recording.frame_ids
    missing = int(ids[-1] + 1 - ids.size)
    assert recording.meta["dropped_frames"] == missing and 20 < missing < 70
    assert recording.meta["dropped_frame_gaps"]["method"] == "frame_ids"
    residual = recording.timestamps_s - ids / 20_000.0
    assert np.std(residual) == pytest.approx(1e-6, rel=0.1)
    np.testing.assert_allclose(recording.meta["truth"]["t_s"], ids / 20_000.0)
    assert "jitter" in recording.meta["timestamp_source"]


def test_auto_length_covers_the_rest_and_roi_crops():
    with SyntheticCamera(STEEL, BEADS, free_fall_cm=5.0, rows=64, cols=16,
                         rod_width_px=8.0) as camera:
        camera.configure(roi=(8, 40, 2, 14))
        recording = camera.record()
    truth = recording.meta["truth"]
    assert recording.frames.shape[1:] == (32, 12)
    assert recording.timestamps_s[-1] > truth["t_stop_s"] and recording.timestamps_s[0] < truth[
        "t_contact_s"]
    assert recording.meta["roi"] == [8, 40, 2, 14]


def test_given_drag_parameters_and_no_catalogue():
    recording = synthetic_recording(None, None, free_fall_cm=2.0, mass_g=30.0, k=2e4, d1=3.0,
                                    n_frames=5, rows=32, cols=8, rod_width_px=4.0)
    truth = recording.meta["truth"]
    assert (truth["k"], truth["d1"], truth["mass_g"]) == (2e4, 3.0, 30.0)
    assert recording.meta["sample"]["projectile"] is None


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown projectile 'granite'; known: .*steel_ball_2p54cm"):
        SyntheticCamera("granite", BEADS)
    with pytest.raises(ValueError, match="give `projectile` and `medium`, or both `k` and `d1`"):
        SyntheticCamera(STEEL, None)
    with pytest.raises(ValueError, match="give `projectile` or `mass_g`"):
        SyntheticCamera(None, None, k=1.0, d1=1.0)
    with pytest.raises(ValueError, match="`free_fall_cm` must be >= 0"):
        SyntheticCamera(STEEL, BEADS, free_fall_cm=-1.0)
    with pytest.raises(ValueError, match="`exposure_s` must be <= 1/frame_rate_hz"):
        SyntheticCamera(STEEL, BEADS, exposure_s=1e-3)
    with pytest.raises(ValueError, match="`frame_rate_hz` must be > 0"):
        SyntheticCamera(STEEL, BEADS, frame_rate_hz=0.0)
    with pytest.raises(ValueError, match="`seed` must be a non-negative integer"):
        SyntheticCamera(STEEL, BEADS, seed=-3)
    with pytest.raises(TypeError, match="unexpected keyword"):
        SyntheticCamera(STEEL, BEADS, colour="red")
    with pytest.raises(ValueError, match="`duty_cycle` must be in \\(0, 1\\)"):
        Optics(duty_cycle=1.0)
    with pytest.raises(ValueError, match="`bit_depth` must be 8, 10, 12, 16 or None"):
        Optics(bit_depth=14)
    with pytest.raises(ValueError, match="`edge_blur_px` must be <="):
        Optics(edge_blur_px=3.0)
    with pytest.raises(ValueError, match="`cm_per_px` must be > 0"):
        Optics(cm_per_px=0.0)
    with pytest.raises(ValueError, match="`rows` must be an integer >= 1"):
        Optics(rows=0)


def test_shallow_switch_moves_the_rod_by_the_shallow_law(ideal_optics):
    """shallow=True: the truth follows fitting.shallow_impact_trajectory with the ball's Dp."""
    wood = fitting.PROJECTILES["wood_ball"]
    recording = synthetic_recording("wood_ball", BEADS, free_fall_cm=3.0, optics=ideal_optics,
                                    shallow=True)
    truth = recording.meta["truth"]
    assert truth["shallow"] is True and truth["diameter_cm"] == wood.diameter_cm
    assert truth["shape"] == "sphere"
    law = dict(m=truth["mass_g"], k=truth["k"], d1=truth["d1"], diameter_cm=wood.diameter_cm)
    tau = truth["t_s"] - truth["t_contact_s"]
    after = (tau >= 0) & (truth["t_s"] < truth["t_stop_s"])
    d_ref, s_ref = fitting.shallow_impact_trajectory(tau[after], truth["v0_cm_s"], **law)
    np.testing.assert_allclose(-truth["z_cm"][after], d_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(-truth["v_cm_s"][after], s_ref, rtol=1e-9, atol=1e-9)
    summary = fitting.shallow_impact(truth["v0_cm_s"], **law)
    assert truth["final_depth_cm"] == pytest.approx(summary.final_depth_cm, rel=1e-12)
    # deeper than the constant law (less drag before full immersion); default unchanged
    constant = synthetic_recording("wood_ball", BEADS, free_fall_cm=3.0, optics=ideal_optics)
    assert "shallow" not in constant.meta["truth"]
    assert truth["final_depth_cm"] > constant.meta["truth"]["final_depth_cm"] * 1.05


def test_shallow_scene_needs_a_diameter():
    with pytest.raises(ValueError, match="`diameter_cm` must be a finite number > 0 when `shallow`"):
        DropScene(3.0, 8.15, 2.08e4, 0.934, shallow=True)
    with pytest.raises(ValueError, match="`shape` must be one of"):
        DropScene(3.0, 8.15, 2.08e4, 0.934, shallow=True, diameter_cm=2.54, shape="cone")
    with pytest.raises(ValueError, match="`shallow` needs the projectile's diameter"):
        SyntheticCamera(None, None, mass_g=8.15, k=2.08e4, d1=0.934, shallow=True)
    cylinder = DropScene(3.0, 8.15, 2.08e4, 0.934, shallow=True, diameter_cm=1.27, shape="cylinder")
    assert cylinder.to_dict()["shape"] == "cylinder" and cylinder.t_stop_s > 0
