"""track() on generated stripes with known sub-pixel motion."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.stripes import render_stripes
from velocimetry import PRESETS, crlb_px, displacements_px, track

ROWS, COLS, ROD = 256, 16, (4, 12)


def _frames(shifts, rng, *, pitch=8.37, snr=50.0, dtype=np.uint8, **kw):
    sigma = 80.0 / snr
    return render_stripes(
        shifts, rows=ROWS, cols=COLS, rod_cols=ROD, pitch_px=pitch, dark=80, bright=160,
        noise_sigma=sigma, rng=rng, dtype=dtype, **kw,
    )


def _bound(pitch, snr, shift=0.3, **kw):
    clean = render_stripes(
        [shift - 1e-4, shift + 1e-4], rows=ROWS, cols=COLS, rod_cols=ROD, pitch_px=pitch,
        dark=80, bright=160, dtype=float, **kw,
    )
    slope = (clean[1, :, ROD[0]:ROD[1]].mean(1) - clean[0, :, ROD[0]:ROD[1]].mean(1)) / 2e-4
    return crlb_px(slope, 80.0 / snr, n_columns=ROD[1] - ROD[0])


def _assert_no_phase_bias(err, shifts, limit=0.002):
    """Mean error in each quarter of the sub-pixel phase is below ``limit`` px."""
    phase = np.mod(shifts, 1.0)
    for lo in (0.0, 0.25, 0.5, 0.75):
        sel = (phase >= lo) & (phase < lo + 0.25)
        assert abs(err[sel].mean()) < limit


@pytest.mark.parametrize("preset", ["fast", "balanced", "accurate"])
@pytest.mark.parametrize("pitch,edge", [(5.3, 0.5), (8.37, 0.0), (13.71, 1.0)])
def test_recovers_falling_motion(preset, pitch, edge, rng):
    n = 120
    t_s = np.arange(n) * 2e-5
    shifts = 0.5 * 2000.0 * t_s**2 / 0.01 + 0.2 * np.arange(n) + 0.13  # px, accelerating fall
    frames = _frames(shifts, rng, pitch=pitch, edge_sigma_px=edge, dtype=np.float32)
    tr = track(frames, frame_interval_s=2e-5, cm_per_px=0.01, preset=preset)
    z_true = -(shifts - shifts[0]) * 0.01
    tol = 5 * _bound(pitch, 50.0, edge_sigma_px=edge) * 0.01 * (3 if preset == "fast" else 1.3)
    assert tr.valid.all()
    assert np.abs(tr.z_cm - z_true).max() < max(tol, 2e-5)
    v_true = -(2000.0 * t_s + 0.2 * 0.01 / 2e-5)
    assert np.abs(tr.v_cm_s - v_true)[10:-10].max() < 0.05 * abs(v_true).max()
    assert tr.settings["preset"] == preset
    json.dumps(tr.to_dict())


def test_accurate_reaches_the_bound_without_phase_bias(rng):
    pitch, snr, n = 8.37, 20.0, 400
    shifts = np.linspace(0.0, 3.0, n)  # sweeps every sub-pixel phase
    frames = _frames(shifts, rng, pitch=pitch, snr=snr, dtype=np.float32)
    shift, _ = displacements_px(frames, frame_interval_s=1e-5, preset="accurate")
    err = shift - shifts
    err -= err.mean()  # the reference frame's own error is common to all
    bound = _bound(pitch, snr)
    assert np.std(err) < 1.2 * bound
    _assert_no_phase_bias(err, shifts)


def test_no_sign_dependent_bias(rng):
    """Rising and falling patterns: no bias toward zero shift (the drift source)."""
    n = 200
    up = np.linspace(0, 2.0, n)
    for sign in (1.0, -1.0):
        frames = _frames(sign * up, rng, snr=100.0, dtype=np.float32)
        shift = displacements_px(frames, frame_interval_s=1e-5, preset="accurate")[0]
        err = shift - sign * up
        slope = np.polyfit(up, err, 1)[0]
        assert abs(slope * up[-1]) < 0.002
        assert abs(err.mean()) < 0.002


def test_no_drift_over_many_pitches(rng):
    n = 1500
    shifts = 0.37 * np.arange(n)  # 555 px: the whole pattern passes the window
    frames = render_stripes(
        shifts, rows=ROWS, cols=COLS, rod_cols=ROD, pitch_px=9.61, dark=80, bright=160,
        noise_sigma=4.0, rng=rng, edge_jitter_px=0.05, dtype=np.uint8,
    )
    shift, err = displacements_px(frames, frame_interval_s=1e-5, preset="balanced")
    e = shift - shifts
    # the error stays bounded (irregularities + noise), no random walk
    assert np.abs(e[-100:].mean() - e[1:100].mean()) < 0.02
    assert np.abs(e).max() < 0.05


def test_dropped_frames_via_timestamps(rng):
    n = 150
    keep = np.ones(n, dtype=bool)
    keep[[40, 41, 42, 90]] = False  # 4 dropped frames
    t_all = np.arange(n) * 2e-5
    shifts_all = 0.35 * np.arange(n) * (8.37 / 8.37)
    frames = _frames(shifts_all[keep], rng)
    tr = track(frames, timestamps_s=t_all[keep], cm_per_px=0.01)
    np.testing.assert_allclose(tr.z_cm, -(shifts_all[keep] - shifts_all[0]) * 0.01, atol=3e-4)
    assert tr.quality["dropped_frames"] == 4
    np.testing.assert_allclose(tr.t_s, t_all[keep])


def test_shift_near_half_pitch_per_frame(rng):
    pitch = 8.37
    shifts = 0.45 * pitch * np.arange(60)
    tr = track(_frames(shifts, rng, pitch=pitch), frame_interval_s=1e-5, cm_per_px=1.0)
    np.testing.assert_allclose(tr.z_cm, -shifts, atol=0.02)


def test_zero_motion(rng):
    frames = _frames(np.zeros(50), rng)
    tr = track(frames, frame_interval_s=1e-5, cm_per_px=0.01, preset="accurate")
    assert np.abs(tr.z_cm).max() < 5 * 0.01 * _bound(8.37, 50.0) * 1.5
    assert np.abs(tr.v_cm_s).max() < 10 * np.nanmax(tr.v_err_cm_s)


def test_calibration_from_stripe_pitch(rng):
    frames = _frames(np.linspace(0, 4, 40), rng, pitch=11.37, edge_sigma_px=0.5)
    tr = track(frames, frame_interval_s=1e-5, stripe_pitch_cm=0.1137)
    assert tr.cm_per_px == pytest.approx(0.01, rel=5e-5)
    assert tr.settings["calibration"] == "stripe_pitch_cm"


def test_errors_are_honest(rng):
    """Normalised z and v errors have unit spread over seeded runs."""
    pitch, n = 8.37, 101
    t_s = np.arange(n) * 2e-5
    shifts = 0.3 * np.arange(n) + 0.5 * 1e6 * t_s**2
    zn, vn, an = [], [], []
    for _ in range(12):
        frames = _frames(shifts, rng, pitch=pitch, snr=10.0, dtype=np.float32)
        tr = track(frames, frame_interval_s=2e-5, cm_per_px=1.0, preset="balanced")
        z_true = -(shifts - shifts[0])
        v_true = -(0.3 / 2e-5 + 1e6 * t_s)
        zn.extend((tr.z_cm - z_true)[1:] / tr.z_err_cm[1:])
        vn.extend(((tr.v_cm_s - v_true) / tr.v_err_cm_s)[::10])
        an.extend(((tr.a_cm_s2 - (-1e6)) / tr.a_err_cm_s2)[::10])
    assert np.std(zn) == pytest.approx(1.0, abs=0.15)
    assert np.std(vn) == pytest.approx(1.0, abs=0.25)
    assert np.std(an) == pytest.approx(1.0, abs=0.25)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int32, np.float32, np.float64])
def test_dtypes(dtype, rng):
    shifts = np.linspace(0, 2, 30)
    frames = _frames(shifts, rng, dtype=dtype)
    tr = track(frames, frame_interval_s=1e-5, cm_per_px=1.0, preset="fast")
    np.testing.assert_allclose(tr.z_cm, -shifts, atol=0.03)


def test_uneven_light_and_flicker(rng):
    n = 100
    shifts = np.linspace(0, 5, n)
    light = 1.0 + 0.3 * np.cos(np.linspace(0, np.pi, ROWS))
    gain = 1.0 + 0.1 * rng.standard_normal(n)
    frames = _frames(shifts, rng, snr=100.0, dtype=np.float32, illumination=light, frame_gain=gain)
    shift, _ = displacements_px(frames, frame_interval_s=1e-5, preset="accurate")
    assert np.abs(shift - shifts).max() < 0.005


def test_blank_and_saturated_frames_are_invalid(rng):
    frames = _frames(np.linspace(0, 3, 60), rng)
    frames[10] = 0
    frames[20] = 255
    with pytest.warns(RuntimeWarning, match="blank, saturated"):
        tr = track(frames, frame_interval_s=1e-5, cm_per_px=1.0)
    assert not tr.valid[10] and not tr.valid[20]
    assert np.isnan(tr.z_cm[10]) and np.isnan(tr.z_cm[20])
    assert tr.valid.sum() == 58 and np.isfinite(tr.z_cm[tr.valid]).all()
    assert tr.quality["blank_frames"] == 2 and tr.quality["saturated_frames"] == 1


def test_very_low_snr_warns(rng):
    frames = _frames(np.linspace(0, 2, 80), rng, snr=1.5, dtype=np.float32)
    with pytest.warns(RuntimeWarning, match="very low SNR"):
        tr = track(frames, frame_interval_s=1e-5, cm_per_px=1.0, low_snr=3.0, roi=ROD)
    assert tr.quality["low_snr"] is True
    assert tr.quality["snr"] == pytest.approx(1.5, rel=0.3)


def test_snr_estimate(rng):
    frames = _frames(np.linspace(0, 2, 80), rng, snr=20.0, dtype=np.float32)
    tr = track(frames, frame_interval_s=1e-5, cm_per_px=1.0, preset="accurate")
    assert tr.quality["snr"] == pytest.approx(20.0, rel=0.15)


def test_overrides_recorded_and_checked(rng):
    frames = _frames(np.linspace(0, 2, 30), rng)
    tr = track(frames, frame_interval_s=1e-5, cm_per_px=1.0, preset="fast", sg_window=9)
    assert tr.settings["sg_window"] == 9 and tr.settings["estimator"] == PRESETS["fast"]["estimator"]
    with pytest.raises(TypeError, match="unknown setting"):
        track(frames, frame_interval_s=1e-5, cm_per_px=1.0, bogus=1)
    with pytest.raises(ValueError, match="`sg_window`"):
        track(frames, frame_interval_s=1e-5, cm_per_px=1.0, sg_window=1)
    with pytest.raises(ValueError, match="`preset`"):
        track(frames, frame_interval_s=1e-5, cm_per_px=1.0, preset="slow")


def test_bad_input(rng):
    frames = _frames(np.linspace(0, 2, 10), rng, dtype=np.float32)
    ok = dict(frame_interval_s=1e-5, cm_per_px=1.0)
    with pytest.raises(ValueError, match="`cm_per_px` and `stripe_pitch_cm`"):
        track(frames, frame_interval_s=1e-5)
    with pytest.raises(ValueError, match="`frame_interval_s` and `timestamps_s`"):
        track(frames, cm_per_px=1.0)
    with pytest.raises(ValueError, match="at least 2 frames"):
        track(frames[:1], **ok)
    with pytest.raises(ValueError, match="3-D"):
        track(frames[0], **ok)
    bad = frames.copy()
    bad[3, 5, 5] = np.nan
    with pytest.raises(ValueError, match="`frames` must be finite"):
        track(bad, **ok)
    with pytest.raises(TypeError, match="`frames`"):
        track(frames.astype(complex), **ok)
    with pytest.raises(ValueError, match="`frame_interval_s` must be finite and > 0"):
        track(frames, frame_interval_s=-1e-3, cm_per_px=1.0)
    with pytest.raises(ValueError, match="`timestamps_s` must be strictly increasing"):
        track(frames, timestamps_s=np.zeros(10), cm_per_px=1.0)
    with pytest.raises(ValueError, match="`roi`"):
        track(frames, roi=(0, 999, 0, 4), **ok)


@pytest.mark.parametrize("preset,factor", [("fast", 3.0), ("accurate", 1.2)])
def test_integer_pitch_sharp_stripes_no_peak_locking(preset, factor, rng):
    """Pitch exactly 8 px: a learned template is degenerate; the square-wave one is not."""
    n = 400
    shifts = np.linspace(0.0, 3.0, n)
    frames = _frames(shifts, rng, pitch=8.0, snr=20.0, dtype=np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        shift, _ = displacements_px(frames, frame_interval_s=1e-5, preset=preset, pitch_px=8.0)
    err = shift - shifts
    err -= err.mean()
    assert np.std(err) < factor * _bound(8.0, 20.0)
    _assert_no_phase_bias(err, shifts)


@pytest.mark.parametrize("preset", ["fast", "balanced"])
def test_pitch_error_is_corrected_from_the_frames(preset, rng):
    n = 600
    shifts = 0.6 * np.arange(n)  # 360 px of travel: a pitch error would scale it
    frames = _frames(shifts, rng, pitch=8.37, snr=20.0, dtype=np.float32)
    tr = track(frames, frame_interval_s=1e-5, cm_per_px=1.0, pitch_px=8.3712, preset=preset)  # 1.4e-4 long
    assert tr.settings["pitch_px"] == pytest.approx(8.37, rel=1e-5)
    assert abs(tr.z_cm[-1] + shifts[-1]) < 0.01


@pytest.mark.filterwarnings("ignore:pitch .* samples few phases")
@settings(max_examples=12)
@given(
    offset=st.floats(-20.0, 20.0),
    speed=st.floats(-1.2, 1.2),
    pitch=st.floats(5.0, 20.0),
)
def test_shift_equivariance(offset, speed, pitch):
    """Any start position, speed (either sign, declared) and pitch: the motion comes back."""
    rng = np.random.default_rng(7)
    shifts = offset + speed * np.arange(24)
    frames = render_stripes(
        shifts, rows=160, cols=8, rod_cols=(2, 6), pitch_px=pitch, dark=80, bright=160,
        edge_sigma_px=0.5, noise_sigma=2.0, rng=rng, dtype=np.float32,
    )
    direction = "down" if speed >= 0 else "up"
    shift, err = displacements_px(frames, frame_interval_s=1e-5, preset="balanced", direction=direction)
    np.testing.assert_allclose(shift, shifts - shifts[0], atol=max(0.02, 8 * float(np.nanmax(err))))


def test_integer_pitch_is_reported(rng):
    frames = _frames(np.linspace(0.0, 3.0, 60), rng, pitch=8.0, snr=20.0, dtype=np.float32)
    with pytest.warns(RuntimeWarning, match="few phases of the period"):
        tr = track(frames, frame_interval_s=1e-5, cm_per_px=1.0, preset="balanced")
    assert tr.quality["estimator"] == "rodmap:square-template"


def test_rod_map_removes_print_irregularities(rng):
    """The presets learn the rod's own printing errors; a periodic template is bounded by them."""
    n = 500
    shifts = 0.37 * np.arange(n)
    frames = render_stripes(
        shifts, rows=ROWS, cols=COLS, rod_cols=ROD, pitch_px=9.61, dark=80, bright=160,
        noise_sigma=1.0, rng=rng, edge_jitter_px=0.15, edge_sigma_px=0.5, dtype=np.float32,
    )
    rms = {}
    for name, kw in {"periodic": dict(preset="balanced", estimator="template"),
                     "balanced": dict(preset="balanced"), "accurate": dict(preset="accurate")}.items():
        shift, _ = displacements_px(frames, frame_interval_s=1e-5, **kw)
        e = shift - shifts
        rms[name] = float(np.std(e - e.mean()))
    assert rms["accurate"] < 0.4 * rms["periodic"]
    assert rms["balanced"] < 0.4 * rms["periodic"]
