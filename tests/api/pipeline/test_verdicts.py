"""Verdicts on tracks and fits: known mistakes (wrong frame rate, wrong scale, aliasing,
a fit that did not converge) give the status and the reason that name them."""

from __future__ import annotations

import numpy as np
import pytest

import velocimetry
from api.pipeline import fit_verdict, judged_fit, track_as_dict, track_verdict
from tests.api.support import drop_recording

CM_PER_PX = 0.0035  # the synthetic camera's scale


@pytest.fixture(scope="module")
def drop():
    """A 5 cm synthetic drop, relabelled as a camera recording (no synthetic reason)."""
    recording = drop_recording(free_fall_cm=5.0, seed=1)
    meta = {**recording.meta, "source": "file:drop.h5"}
    return recording, meta


def _track(recording, *, time_scale=1.0, cm_per_px=CM_PER_PX):
    track = velocimetry.track(recording.frames, timestamps_s=recording.timestamps_s * time_scale,
                              cm_per_px=cm_per_px)
    return {**track_as_dict(track), "quality": track.quality, "cm_per_px": cm_per_px}


def _fit(recording, meta, arrays, *, free_fall_cm=5.0):
    fit, _ = judged_fit(arrays, mass_g=recording.meta["sample"]["mass_g"],
                        recording_meta=meta, free_fall_cm=free_fall_cm)
    return fit


def _codes(verdict):
    return [(r["code"], r["severity"]) for r in verdict["reasons"]]


def test_a_clean_drop_is_ok(drop):
    recording, meta = drop
    arrays = _track(recording)
    assert track_verdict(arrays, recording_meta=meta, free_fall_cm=5.0).to_dict() == {
        "status": "ok", "reasons": []}
    fit = _fit(recording, meta, arrays)
    assert (fit["status"], fit["reasons"]) == ("ok", [])


def test_the_synthetic_source_is_a_warning(drop):
    recording, _ = drop
    verdict = track_verdict(_track(recording), recording_meta=recording.meta, free_fall_cm=5.0)
    assert verdict.to_dict() == {"status": "warning", "reasons": [{
        "code": "synthetic_source", "severity": "warning",
        "message": "the recording comes from the synthetic camera, not a measurement"}]}


def test_a_playback_rate_is_an_implausible_frame_rate(drop):
    # the file says 10 kHz, the camera ran at 20 kHz: speeds come out halved
    recording, meta = drop
    arrays = _track(recording, time_scale=2.0)
    verdict = track_verdict(arrays, recording_meta={**meta, "frame_rate_hz": 10000.0},
                            free_fall_cm=5.0).to_dict()
    assert verdict["status"] == "failed"
    assert _codes(verdict) == [("frame_rate_implausible", "failed")]
    assert "capture rate was ~2e+04 Hz" in verdict["reasons"][0]["message"]


def test_a_wrong_frame_rate_shows_in_the_free_fall_and_is_named(drop):
    # timestamps 1.2x too short: a = 1.44 g, v0 1.2x the drop height's
    recording, meta = drop
    arrays = _track(recording, time_scale=1 / 1.2)
    fit = _fit(recording, {**meta, "frame_rate_hz": 24000.0}, arrays)
    assert fit["status"] == "failed"
    assert ("free_fall_not_g", "failed") in _codes(fit)
    message = next(r["message"] for r in fit["reasons"] if r["code"] == "free_fall_not_g")
    assert "points to the frame rate: about 2" in message
    rate = float(message.split("about ")[1].split(" Hz")[0])
    assert rate == pytest.approx(20000.0, rel=0.03)


def test_a_wrong_calibration_shows_in_the_free_fall_and_is_named(drop):
    recording, meta = drop
    arrays = _track(recording, cm_per_px=1.5 * CM_PER_PX)
    fit = _fit(recording, {**meta, "cm_per_px": 1.5 * CM_PER_PX}, arrays)
    assert fit["status"] == "failed"
    message = next(r["message"] for r in fit["reasons"] if r["code"] == "free_fall_not_g")
    assert "points to the calibration" in message
    scale = float(message.split("about ")[1].split(" cm/px")[0])
    assert scale == pytest.approx(CM_PER_PX, rel=0.03)
    # without the drop height the message gives both readings
    fit = _fit(recording, {**meta, "cm_per_px": 1.5 * CM_PER_PX}, arrays, free_fall_cm=None)
    message = next(r["message"] for r in fit["reasons"] if r["code"] == "free_fall_not_g")
    assert "Hz if the calibration is right or" in message and "cm/px if the frame rate is right" in message


def test_a_slow_camera_aliases():
    # 100 Hz against a 0.03 cm pitch: a 20 cm drop moves 66 pitches per frame
    t_s = np.arange(40) * 0.01
    arrays = {"t_s": t_s, "v_cm_s": np.full(40, -1.37), "valid": np.ones(40, bool),
              "quality": {"max_step_pitch": 0.4}, "cm_per_px": CM_PER_PX}
    verdict = track_verdict(arrays, recording_meta={"source": "file:x.mp4", "frame_rate_hz": 100.0,
                                                    "stripe_pitch_cm": 0.03},
                            free_fall_cm=20.0).to_dict()
    assert _codes(verdict) == [("aliasing_risk", "failed")]
    assert verdict["reasons"][0]["message"].startswith(
        "the rod moves 66 stripe pitches per frame at 100 Hz (from the free fall from the drop height)")


def test_few_samples_and_a_failed_fit():
    verdict = fit_verdict({"success": False, "message": "maximum number of function evaluations",
                           "identifiable": False, "redchi": 6e6}, n_points=4).to_dict()
    assert verdict["status"] == "failed"
    assert _codes(verdict) == [("not_converged", "failed"), ("unidentifiable", "warning"),
                               ("too_few_samples", "failed")]
    assert verdict["reasons"][0]["message"] == (
        "the fit did not converge: maximum number of function evaluations")
    converged = fit_verdict({"success": True, "identifiable": True, "redchi": 6e6},
                            n_points=12).to_dict()
    assert _codes(converged) == [("poor_fit", "warning"), ("too_few_samples", "warning")]


def test_repeated_timestamps_fail():
    t_s = np.array([0.0, 1e-4, 1e-4, 3e-4] + [4e-4 + 1e-4 * i for i in range(30)])
    arrays = {"t_s": t_s, "v_cm_s": np.zeros(t_s.size), "valid": np.ones(t_s.size, bool)}
    verdict = track_verdict(arrays, recording_meta={"source": "file:x.avi"}).to_dict()
    assert _codes(verdict) == [("timestamps_not_increasing", "failed")]
    assert verdict["reasons"][0]["message"].startswith("1 timestamp step(s) are zero or backward")
