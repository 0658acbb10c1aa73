"""The fast preset's shortcuts give the general path's answers (within stated tolerances).

Speed lives in benchmarks/bench_velocimetry.py; these tests check that each
shortcut computes what it replaces: the adjugate 3x3 solve against LAPACK,
the cumulative nonzero count against ``count_nonzero``, learn_map's blocks
on the thread pool against one block, the float32 profile division against
the float64 one, the pitch refined near a guess against the full
periodogram search, and the fast preset with its shortcuts (quick_pitch,
warm_frames) against the same preset without them on a seeded realistic
print, with honest errors and identical chunked and streamed results.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from acquisition import realistic_scene
from tests.stripes import render_stripes
from velocimetry import PRESETS, column_profiles, stripe_pitch_px, track
from velocimetry import _parallel, _register
from velocimetry._pitch import refine_pitch_px


def _quiet_track(frames, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return track(frames, **kw)


def test_solve3_matches_lapack_solve_and_inverse(rng):
    n = 500
    # condition numbers up to 1e4 of the scaled matrix; the rows' scales very different (as offset,
    # gain and shift are: 1, ~30, ~0.05)
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    spectrum = 10.0 ** rng.uniform(0.0, 4.0, (n, 3))
    scales = np.array([1.0, 30.0, 0.05])
    normal = scales[:, None] * (q * spectrum[:, None, :]) @ q.transpose(0, 2, 1) * scales[None, :]
    grad = rng.normal(size=(n, 3))
    upper = tuple(normal[:, i, j] for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))
    ridged, delta, inv22 = _register._solve3(upper, grad)
    ridge = 1e-12 * np.abs(normal[:, (0, 1, 2), (0, 1, 2)]).max(axis=1) + 1e-30
    reference = normal + ridge[:, None, None] * np.eye(3)
    expected = np.linalg.solve(reference, grad[..., None])[..., 0]
    np.testing.assert_allclose(delta, expected, rtol=1e-8)
    np.testing.assert_allclose(inv22, np.linalg.inv(reference)[:, 2, 2], rtol=1e-8)
    quad = _register._quadratic3(ridged, delta)
    np.testing.assert_allclose(quad, np.einsum("ni,nij,nj->n", delta, reference, delta), rtol=1e-10)


def test_solve3_keeps_an_unseen_frame_at_its_start():
    zeros = tuple(np.zeros(2) for _ in range(6))
    _, delta, _ = _register._solve3(zeros, np.zeros((2, 3)))
    assert np.all(np.isfinite(delta)) and np.all(delta == 0.0)


@pytest.mark.parametrize("knots_per_px", [1, 2, 8])
def test_confidence_count_equals_count_nonzero(rng, knots_per_px):
    size, length = 4000, 96
    seen = rng.integers(0, 3, size).astype(float)
    seen[:500] = 0.0  # a stretch of the rod no frame saw
    rodmap = _register.RodMap(-3.0, knots_per_px, rng.normal(size=size), seen, seen / (seen + 1.0))
    shift = rng.uniform(-size / knots_per_px + length + 8, 0.0, 300)
    counts = rodmap.confidence_count(shift, length)
    np.testing.assert_array_equal(counts, np.count_nonzero(rodmap.sample_confidence(shift, length), axis=1))


def _learn_inputs(rng, n, length=128):
    shift = np.sort(rng.uniform(0.0, 300.0, n))
    x = np.arange(length)
    profiles = 100 + 40 * np.cos(2 * np.pi * (x[None, :] - shift[:, None]) / 7.3) + rng.normal(0, 2, (n, length))
    light = 1.0 + 0.1 * np.linspace(-1, 1, length)
    origin, size = _register.map_extent(shift, length, 2)
    return profiles, shift, np.zeros(n), np.full(n, 1.0), light, origin, size


@pytest.mark.parametrize("n", [200, 1100])
def test_learn_map_on_the_pool_equals_one_thread(rng, monkeypatch, n):
    args = _learn_inputs(rng, n)
    pooled = _register.learn_map(*args, 2)
    monkeypatch.setattr(_register, "workers", lambda: 1)
    monkeypatch.setattr(_parallel, "workers", lambda: 1)
    single = _register.learn_map(*args, 2)
    if n > _register._CHUNK:  # blocks of _CHUNK frames whatever the workers: identical sums
        np.testing.assert_array_equal(pooled.coef, single.coef)
    else:  # two blocks instead of one: the same sums in another order
        np.testing.assert_allclose(pooled.coef, single.coef, rtol=0, atol=1e-9 * np.abs(single.coef).max())
    np.testing.assert_array_equal(pooled.seen, single.seen)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("roi", [(0, 64, 3, 27), (5, 60, 0, 7), (0, 64, 0, 40)])
def test_float32_profiles_are_the_float64_means_rounded(rng, dtype, roi):
    top = 255 if dtype == np.uint8 else 4095
    frames = rng.integers(0, top + 1, (37, 64, 40)).astype(dtype)
    out = column_profiles(frames, roi, out=np.empty((37, roi[1] - roi[0]), np.float32))
    exact = frames[:, roi[0]:roi[1], roi[2]:roi[3]].astype(np.float64).mean(axis=2)
    np.testing.assert_array_equal(out, exact.astype(np.float32))


def test_pitch_refined_near_a_guess_equals_the_full_search(rng):
    x = np.arange(512)
    shift = rng.uniform(0, 50, 64)
    profiles = (100 + 30 * np.cos(2 * np.pi * (x[None, :] - shift[:, None]) / 8.4137)
                + 10 * np.cos(4 * np.pi * (x[None, :] - shift[:, None]) / 8.4137) + rng.normal(0, 3, (64, 512)))
    full = stripe_pitch_px(profiles)
    guess = stripe_pitch_px(profiles[::4])  # a guess from fewer profiles, as quick_pitch takes it
    assert abs(refine_pitch_px(profiles, guess) / full - 1.0) < 1e-9
    assert abs(full / 8.4137 - 1.0) < 1e-4


def test_fast_presets_shortcuts_are_on():
    fast = PRESETS["fast"]
    assert fast["quick_pitch"] and fast["warm_frames"] < fast["map_frames"]
    for name in ("balanced", "accurate"):  # the other presets keep the general path
        assert not PRESETS[name]["quick_pitch"] and PRESETS[name]["warm_frames"] is None


@pytest.fixture(scope="module")
def dropped_scene():
    return realistic_scene("steel-5cm-dropped", seed=12, n_frames=600)


@pytest.mark.slow
def test_fast_shortcuts_answer_as_the_general_path(dropped_scene):
    scene, rec = dropped_scene, dropped_scene.recording
    kw = dict(timestamps_s=rec.timestamps_s, cm_per_px=scene.cm_per_px, preset="fast")
    quick = _quiet_track(rec.frames, **kw)
    general = _quiet_track(rec.frames, quick_pitch=False, warm_frames=None, **kw)
    crlb = np.sqrt(np.mean(scene.crlb_px**2))
    for tr in (quick, general):
        error = -tr.z_cm / scene.cm_per_px - scene.shift_px
        centred = error[tr.valid] - error[tr.valid].mean()
        assert np.sqrt(np.mean(centred**2)) / crlb < 1.6  # measured 1.0-1.1 (target 2.5)
        honesty = np.sqrt(np.mean(error[tr.valid] ** 2) / np.mean((tr.z_err_cm[tr.valid] / scene.cm_per_px) ** 2))
        assert 0.7 < honesty < 1.35  # one scene, one draw of the slow errors (benchmark: 0.8-1.25 pooled)
    # the two answers differ by less than the bound: the shortcuts change the map's noise, not the estimate
    both = quick.valid & general.valid
    difference = (quick.z_cm - general.z_cm)[both] / scene.cm_per_px
    assert np.sqrt(np.mean((difference - difference.mean()) ** 2)) < 0.7 * crlb
    assert abs(quick.quality["pitch_px"] / general.quality["pitch_px"] - 1.0) < 1e-5


def test_fast_stream_equals_in_memory(rng):
    n = 400
    shifts = 0.4 * np.arange(n) + 0.001 * np.arange(n) ** 2
    frames = render_stripes(shifts, rows=256, cols=16, rod_cols=(4, 12), pitch_px=8.37, dark=80, bright=160,
                            noise_sigma=2.0, rng=rng, edge_jitter_px=0.1, dtype=np.uint8)
    kw = dict(frame_interval_s=1e-4, cm_per_px=0.01, preset="fast", roi=(0, 256, 4, 12))
    reference = _quiet_track(frames, **kw)
    streamed = _quiet_track(iter(list(frames)), chunk_frames=96, **kw)
    for name in ("z_cm", "z_err_cm", "v_cm_s", "valid"):
        np.testing.assert_array_equal(getattr(reference, name), getattr(streamed, name), err_msg=name)
    assert reference.quality["pitch_px"] == streamed.quality["pitch_px"]


def test_background_work_gives_the_same_result_on_any_number_of_workers(monkeypatch):
    job = _parallel.background(np.add, 2, 3)
    assert job.result() == 5
    monkeypatch.setattr(_parallel, "workers", lambda: 1)
    assert _parallel.background(np.add, 2, 3).result() == 5  # run at once, same answer


def test_track_runs_its_pipeline_on_one_blas_thread(monkeypatch):
    """track's own pool plus a threaded BLAS oversubscribes the cores: inside the pipeline
    every BLAS has one thread, and its threads are back afterwards."""
    from threadpoolctl import threadpool_info, threadpool_limits

    import velocimetry._track as track_module

    seen = []
    real = track_module.measure

    def spy(*args, **kwargs):
        seen.extend(lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas")
        return real(*args, **kwargs)

    monkeypatch.setattr(track_module, "measure", spy)
    x = np.arange(256)[None, :, None] - 0.3 * np.arange(8)[:, None, None]
    frames = np.broadcast_to(100 + 60 * np.cos(2 * np.pi * x / 7.3), (8, 256, 4))
    with threadpool_limits(limits=2, user_api="blas"):
        track_module.track(frames, frame_interval_s=1e-4, cm_per_px=0.01, preset="fast")
        after = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
    assert seen and set(seen) == {1}  # numpy's wheels bring OpenBLAS
    assert set(after) == {2}


@pytest.mark.parametrize("n", [90, 700, 2500])
def test_register_blocks_do_not_change_the_answer(rng, monkeypatch, n):
    """register's blocks (small on one thread, up to 1,024 frames on the pool: register_chunk) hold
    whole frames: every per-frame result is the same whatever the blocks, the pooled stretch too
    (to rounding: its per-block sums are added in another grouping)."""
    profiles, shift, offset, gain, light, origin, size = _learn_inputs(rng, n)
    rodmap = _register.learn_map(profiles, shift, offset, gain, light, origin, size, 2)
    start = shift + rng.normal(0.0, 0.05, n)

    def run(threads):
        monkeypatch.setattr(_register, "workers", lambda: threads)
        monkeypatch.setattr(_parallel, "workers", lambda: threads)
        return _register.register(profiles, start, offset, gain, light, rodmap, steps=2)

    pooled, single = run(2), run(1)
    assert _register.register_chunk(n) == 256  # (workers still patched to 1)
    monkeypatch.setattr(_register, "workers", lambda: 2)
    assert _register.register_chunk(n) == min(1024, max(64, -(-n // 2)))
    for name in ("shift_px", "shift_err_px", "offset", "gain", "noise", "frame_stretch", "map_share", "stretch_var"):
        np.testing.assert_array_equal(getattr(pooled, name), getattr(single, name), err_msg=name)
    assert pooled.stretch == pytest.approx(single.stretch, rel=1e-12, abs=1e-15)
    # and it registered: from 0.05 px off to within the stated errors (twice: the map's own noise)
    assert np.sqrt(np.mean((pooled.shift_px - shift) ** 2)) < 2.0 * np.median(pooled.shift_err_px)
