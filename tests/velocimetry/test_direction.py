"""The `direction` setting: temporal aliasing of fast motion (over half a pitch per frame).

A shift of s per frame and s - pitch per frame give the same frames and are
equally smooth, so only the declared direction can tell them apart.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tests.stripes import render_stripes
from velocimetry import track
from velocimetry._phase import initial_step_px

ROWS, COLS, ROD = 256, 16, (4, 12)
DT = 2e-4  # s, a 5 kHz camera


def _frames(shifts, rng, *, pitch, snr, edge=0.5):
    return render_stripes(
        shifts, rows=ROWS, cols=COLS, rod_cols=ROD, pitch_px=pitch, dark=80, bright=160,
        noise_sigma=80.0 / snr, rng=rng, edge_sigma_px=edge, dtype=np.float32,
    )


def _motion(speed_pitch, pitch, n=60, accel_pitch=0.001):
    """Shifts (px) at ``speed_pitch`` pitches per frame, accelerating, from a non-zero phase."""
    i = np.arange(n)
    return 0.37 + pitch * (speed_pitch * i + 0.5 * accel_pitch * i**2)


def _quiet_track(frames, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a correctly tracked, declared motion raises no warning
        return track(frames, frame_interval_s=DT, cm_per_px=1.0, **kw)


CASES = [  # pitch/frame, pitch px, SNR, preset
    (0.55, 8.6, 20.0, "balanced"),
    (0.55, 13.71, 5.0, "fast"),
    (0.66, 8.6, 50.0, "fast"),
    (0.66, 5.3, 10.0, "balanced"),
    (0.66, 11.37, 100.0, "accurate"),
    (0.85, 8.6, 20.0, "balanced"),
    (0.85, 13.71, 50.0, "fast"),
    (0.85, 6.7, 10.0, "balanced"),
]


@pytest.mark.parametrize("speed,pitch,snr,preset", CASES)
@pytest.mark.parametrize("direction,sign", [("down", 1.0), ("up", -1.0)])
def test_fast_motion_in_the_declared_direction(speed, pitch, snr, preset, direction, sign, rng):
    shifts = sign * _motion(speed, pitch)
    tr = _quiet_track(_frames(shifts, rng, pitch=pitch, snr=snr), preset=preset, direction=direction)
    z_true = -(shifts - shifts[0])
    assert tr.valid.all()
    assert np.abs(tr.z_cm - z_true).max() < 0.1 + 8 * np.nanmax(tr.z_err_cm)
    v_true = -sign * pitch * (speed + 0.001 * np.arange(shifts.size)) / DT
    assert np.abs(tr.v_cm_s - v_true)[5:-5].max() < 0.01 * np.abs(v_true).max()
    assert tr.settings["direction"] == direction and tr.quality["direction"] == direction
    assert tr.quality["initial_step_pitch"] == pytest.approx(sign * speed, abs=0.01)
    assert tr.quality["direction_violations"] == 0 and tr.quality["aliasing_risk"] is False


def test_default_direction_is_down_and_resolves_the_5khz_defect(rng):
    """The integration case: 0.66 pitch/frame falling, first pair without prediction."""
    pitch = 8.6
    shifts = _motion(0.66, pitch)
    tr = _quiet_track(_frames(shifts, rng, pitch=pitch, snr=20.0))
    assert tr.settings["direction"] == "down" and tr.settings["direction_margin"] == 0.1
    np.testing.assert_allclose(tr.z_cm, -(shifts - shifts[0]), atol=0.05)


@pytest.mark.parametrize("direction", ["down", "up"])
@pytest.mark.parametrize("snr", [5.0, 50.0])
def test_at_rest_stays_at_zero(direction, snr, rng):
    frames = _frames(np.full(80, 2.2), rng, pitch=8.6, snr=snr)
    tr = _quiet_track(frames, direction=direction)
    assert np.abs(tr.z_cm).max() < 8 * np.nanmax(tr.z_err_cm)
    assert np.abs(tr.z_cm).max() < 0.1
    assert tr.quality["direction_violations"] == 0


def test_any_warns_of_aliasing_and_tracks_the_alias(rng):
    """direction="any" keeps the nearest-phase start: 0.66 p/frame becomes -0.34 p/frame."""
    pitch = 8.6
    shifts = _motion(0.66, pitch, accel_pitch=0.0)
    frames = _frames(shifts, rng, pitch=pitch, snr=20.0)
    with pytest.warns(RuntimeWarning, match="aliasing risk.*direction='any'"):
        tr = track(frames, frame_interval_s=DT, cm_per_px=1.0, direction="any")
    assert tr.quality["aliasing_risk"] is True
    assert tr.quality["initial_step_pitch"] == pytest.approx(0.66 - 1.0, abs=0.01)
    np.testing.assert_allclose(tr.z_cm, -(shifts - shifts[0]) + pitch * np.arange(shifts.size), atol=0.05)
    assert any("aliasing risk" in note for note in tr.quality["warnings"])


def test_any_below_the_risk_is_quiet(rng):
    pitch = 8.6
    shifts = -_motion(0.2, pitch)  # rising, slowly enough for "any"
    tr = _quiet_track(_frames(shifts, rng, pitch=pitch, snr=20.0), direction="any")
    np.testing.assert_allclose(tr.z_cm, -(shifts - shifts[0]), atol=0.05)
    assert tr.quality["aliasing_risk"] is False and tr.quality["direction_violations"] == 0


def test_motion_against_the_declared_direction_is_flagged(rng):
    """A rod rising slowly under direction="down": tracked, but every step is flagged."""
    pitch = 8.6
    shifts = -0.05 * pitch * np.arange(40)
    frames = _frames(shifts, rng, pitch=pitch, snr=50.0)
    with pytest.warns(RuntimeWarning, match=r"39 step\(s\) against direction='down'"):
        tr = track(frames, frame_interval_s=DT, cm_per_px=1.0)
    np.testing.assert_allclose(tr.z_cm, -shifts, atol=0.05)
    assert tr.quality["direction_violations"] == 39
    assert tr.quality["direction_violation_indices"] == list(range(1, 40))
    assert tr.valid.all()  # flagged, not discarded


@pytest.mark.filterwarnings("ignore:1 outlier frame")
def test_a_jerk_backwards_is_flagged(rng):
    """A fall that jumps back by 0.3 pitch once: kept, but the step is flagged."""
    pitch = 8.6
    shifts = 0.1 * pitch * np.arange(60)
    shifts[30:] -= 0.4 * pitch  # frame 29 -> 30 moves -0.3 pitch
    frames = _frames(shifts, rng, pitch=pitch, snr=50.0)
    with pytest.warns(RuntimeWarning, match=r"1 step\(s\) against direction='down' beyond the noise"):
        tr = track(frames, frame_interval_s=DT, cm_per_px=1.0)
    # the frame before the jump sits off the line through its neighbours: an outlier
    assert np.flatnonzero(~tr.valid).tolist() == [29] and tr.quality["outliers"] == 1
    np.testing.assert_allclose(tr.z_cm[tr.valid], -(shifts - shifts[0])[tr.valid], atol=0.05)
    assert tr.quality["direction_violations"] == 1
    assert tr.quality["direction_violation_indices"] == [30]


@pytest.mark.parametrize(
    "direction,step,expected",
    [
        ("down", 0.0, 0.0), ("down", -0.05, -0.05), ("down", -0.34, 0.66), ("down", -0.15, 0.85),
        ("down", 0.45, 0.45), ("up", 0.05, 0.05), ("up", 0.34, -0.66), ("up", 0.15, -0.85),
    ],
)
def test_initial_step_window(direction, step, expected):
    """The first step lies in [-0.1 p, 0.9 p) for "down" and (-0.9 p, 0.1 p] for "up"."""
    pitch = 8.6
    wrapped = np.mod(step * pitch * np.arange(5) + 1.0 + pitch / 2, pitch) - pitch / 2
    t = (np.arange(5) * DT).tolist()
    got = initial_step_px(wrapped.tolist(), t, pitch, direction=direction, margin=0.1, steps=4)
    assert got == pytest.approx(expected * pitch, abs=1e-9)
    assert initial_step_px(wrapped.tolist(), t, pitch, direction="any", margin=0.1, steps=4) is None


def test_direction_settings_are_checked(rng):
    frames = _frames(np.linspace(0, 2, 20), rng, pitch=8.6, snr=50.0)
    ok = dict(frame_interval_s=DT, cm_per_px=1.0)
    with pytest.raises(ValueError, match="`direction` must be 'down', 'up' or 'any', got 'sideways'"):
        track(frames, direction="sideways", **ok)
    with pytest.raises(ValueError, match=r"`direction_margin` must be a number in \[0, 0.5\), got 0.5"):
        track(frames, direction_margin=0.5, **ok)
    with pytest.raises(ValueError, match="`direction_margin`"):
        track(frames, direction_margin=True, **ok)
