"""The warp correction's walk in a long view: stated in z_err as an offset of the later frames.

The last warp correction integrates the frames' stretch along the rod from
the first frame, so its noise moves every later frame by one draw that grows
with the distance travelled, and a rest at the end of a fall holds it for all
its frames. In views of 512 rows or more it was not stated (stop 21), and the
frames at the stop of a fall sat ~3.6x (in variance) further from the truth
than z_err said; it is now stated beside the per-frame error
(``_measure.walk_offset_err``), leaving the positions as they were.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest

from acquisition import realistic_scene
from tests.stripes import render_stripes
from velocimetry import track
from velocimetry._measure import measure, walk_offset_err
from velocimetry._track import _prepare


def test_walk_offset_is_the_calibrated_walk_in_a_long_view_only():
    walk = np.array([0.0, 1e-3, 2e-3, 4e-3])
    index = np.array([0, 2, 3, 5])
    out = walk_offset_err(walk, index, 6, 1.5, 512)
    np.testing.assert_array_equal(out, [0.0, 0.0, 1.5e-3, 3e-3, 0.0, 6e-3])
    # a shorter view states the walk in the per-frame error instead; no warp correction: no walk
    np.testing.assert_array_equal(walk_offset_err(walk, index, 6, 1.5, 511), np.zeros(6))
    np.testing.assert_array_equal(walk_offset_err(None, index, 6, 1.5, 1024), np.zeros(6))


@functools.cache
def _long_view_frames():
    rng = np.random.default_rng(5)
    shifts = 2.5 * np.arange(240) - 0.004 * np.arange(240) ** 2  # px: slowing, ~370 px of travel
    return shifts, render_stripes(shifts, rows=512, cols=8, rod_cols=(2, 6), pitch_px=8.37, dark=60,
                                  bright=160, noise_sigma=6.0, rng=rng, dtype=np.float32)


def test_z_err_of_a_long_view_holds_the_walk_beside_the_per_frame_error():
    shifts, frames = _long_view_frames()
    source, t_s, roi, settings = _prepare(frames, 5e-5, None, None, "balanced", {})
    result = measure(source, t_s, roi, settings)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = track(frames, frame_interval_s=5e-5, cm_per_px=1.0, preset="balanced")
    ok = tr.valid
    offset = result.offset_err_px[ok]
    assert np.all(np.isnan(result.offset_err_px[~ok]))
    # zero at the first frame, growing with the distance travelled, not in the per-frame error
    assert offset[0] == 0.0 and offset[-1] > 0.0
    assert np.all(np.diff(offset) >= 0.0)  # a one-way motion: the walk only accumulates
    expected = np.sqrt(result.shift_err_px[ok] ** 2 + result.origin_err_px**2 + offset**2)
    np.testing.assert_allclose(tr.z_err_cm[ok], expected, rtol=1e-12)
    np.testing.assert_array_equal(-tr.z_cm[ok], result.shift_px[ok])  # the positions are not touched
    assert np.all(tr.z_err_cm[ok] ** 2 - result.shift_err_px[ok] ** 2 - result.origin_err_px**2 > 0.5 * offset**2)


def test_error_model_of_a_long_view_has_the_walk_part():
    shifts, frames = _long_view_frames()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = track(frames, frame_interval_s=5e-5, cm_per_px=1.0, preset="balanced", state_error_model=True)
    d = -tr.z_cm[tr.valid]
    travel = float(np.max(d) - np.min(d))
    lengths = np.array(tr.error_model.corr_length_cm)
    walk = np.flatnonzero(np.isclose(lengths, 2.0 * travel))  # the walk's part: (rate x travel, 2 x travel)
    assert walk.size == 1
    assert tr.error_model.corr_var_cm2[walk[0]] > 0.0


STOP_SCENES = ("steel-40cm", "steel-85cm")
STOP_SEEDS = range(300, 312)
STOP_FRAMES = 1200  # the 40 cm drop stops at ~1,165 frames: the last frames are at the stop
LATE_FRAMES = 200


@pytest.mark.slow
def test_the_frames_at_the_stop_of_a_fall_are_within_their_z_err_pooled_over_seeds():
    """The last frames' mean error against the truth, squared and pooled, over what z_err states.

    Under the stated model each track's late mean is a normal deviate of the
    stated variance (z_err^2 less the white part, which averages out over the
    late frames), so the pooled ratio is a chi-square over ~24 draws (2 scenes
    x 12 seeds; the presets share each draw) divided by its dof: its 0.1 %
    and 99.9 % points are ~0.4 and ~2.1. Without the walk it was 3.57 (every
    preset; 2.0-4.8 per scene and preset); with it 1.28.
    """
    actual = stated = 0.0
    for name in STOP_SCENES:
        for seed in STOP_SEEDS:
            scene = realistic_scene(name, seed=seed, n_frames=STOP_FRAMES)
            rec, c = scene.recording, scene.cm_per_px
            for preset in ("fast", "balanced", "accurate"):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    tr = track(rec.frames, timestamps_s=rec.timestamps_s, cm_per_px=c, preset=preset,
                               state_error_model=True)
                ok = tr.valid
                error = (-tr.z_cm / c - scene.shift_px)[ok][-LATE_FRAMES:]
                z_err = (tr.z_err_cm / c)[ok][-LATE_FRAMES:]
                white = (tr.error_model.white_err_cm / c)[ok][-LATE_FRAMES:]
                actual += np.mean(error) ** 2
                stated += np.mean(z_err**2 - white**2) + np.mean(white**2) / error.size
    assert 0.4 < actual / stated < 2.1
