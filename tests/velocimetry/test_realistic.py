"""Each preset's accuracy and honesty on small seeded realistic prints (acquisition's scenes).

The scenes are printed rods, not perfect gratings (edge errors of 1-2 % of
the pitch, duty 0.45-0.55, ink variation, camera-fixed light gradients,
flicker, shot + read noise, motion blur), with the per-frame Cramer-Rao
bound kept by the scene. The bounds below are statistical (a few hundred
frames per scene, one seed each), looser than the benchmark's measured
values (benchmarks/bench_velocimetry.py), and fail for the estimators this
project had before the rod map (5-30x the bound, drifting by tens of mpx).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from acquisition import realistic_scene
from velocimetry import track

pytestmark = pytest.mark.slow

LIMITS = {"fast": 2.0, "balanced": 1.45, "accurate": 1.3}  # RMS / CRLB, common offset removed (measured 0.99-1.14)


# steel-85cm (sharp edges, pitch near 9.5 px) and the surface release missed the bound by
# 1.3-2.9x before the peak-locking correction and the last warp correction
@pytest.fixture(scope="module", params=["steel-40cm", "steel-rest-release", "steel-85cm", "steel-surface-release"])
def scene(request):
    return realistic_scene(request.param, seed=11, n_frames=500)


def _errors(scene, preset):
    rec = scene.recording
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = track(rec.frames, timestamps_s=rec.timestamps_s, cm_per_px=scene.cm_per_px, preset=preset)
    error = -tr.z_cm / scene.cm_per_px - scene.shift_px
    return tr, error, tr.z_err_cm / scene.cm_per_px


@pytest.mark.parametrize("preset", ["fast", "balanced", "accurate"])
def test_accuracy_near_the_bound_without_drift(scene, preset):
    tr, error, _ = _errors(scene, preset)
    assert tr.valid.all()
    centred = error - error.mean()
    ratio = np.sqrt(np.mean(centred**2)) / np.sqrt(np.mean(scene.crlb_px**2))
    assert ratio < LIMITS[preset]
    assert np.max(np.abs(centred)) < 0.008  # px: no print-induced excursions (measured 2-5 mpx)
    running = np.convolve(centred, np.ones(101) / 101, mode="valid")
    assert np.max(np.abs(running)) < 0.002  # px (measured 0.13-0.71 mpx)


@pytest.mark.parametrize("preset", ["fast", "balanced", "accurate"])
def test_errors_are_honest(scene, preset):
    _, error, z_err = _errors(scene, preset)
    ratio = np.sqrt(np.mean(error**2)) / np.sqrt(np.mean(z_err**2))
    assert 0.7 < ratio < 1.35  # per scene one origin draw: wider than the benchmark's 0.8-1.25 (measured 0.9-1.02)
    within = np.mean(np.abs(error) <= z_err)
    assert 0.55 < within < 0.82  # measured 0.68-0.74


def test_scale_uncertainty_from_the_pitch(scene):
    rec = scene.recording
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = track(rec.frames, timestamps_s=rec.timestamps_s, stripe_pitch_cm=scene.stripe_pitch_cm,
                   preset="balanced")
        given = track(rec.frames, timestamps_s=rec.timestamps_s, cm_per_px=scene.cm_per_px, preset="balanced")
    assert 0 < tr.scale_rel_err < 2e-4 and given.scale_rel_err == 0.0
    relative = tr.cm_per_px / scene.cm_per_px - 1.0
    assert abs(relative) < 4 * tr.scale_rel_err + 2e-6
    assert tr.to_dict()["scale_rel_err"] == pytest.approx(tr.scale_rel_err)
