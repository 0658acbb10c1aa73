"""A track's stated error model through the pipeline: impact_segment / fit_segment(noise_model=...).

Known answers on a seeded track (no camera): with a stated fitting.TrackNoise
the impact's position noise is that model, the contact's error its
covariance through the contact's response, and the segment's noise carries
it into the fit; the track's own error_model (Track.error_model, as a track
file stores it) is used the same way; without one the pipeline fits its
residuals as before (the fallback for old and user-supplied tracks, and
velocimetry's tracks today); a model of the wrong length is refused with the
pipeline's InvalidInput.
"""

from __future__ import annotations

import numpy as np
import pytest

import fitting
from api.core import InvalidInput
from api.pipeline import fit_segment, impact_segment, track_as_dict
from api.pipeline._segment import track_noise_model

M_G = 70.0


def _track(rng):
    t = np.arange(-0.01, 0.05, 1e-4)
    depth, _ = fitting.impact_trajectory(np.clip(t, 0.0, None), 150.0, m=M_G, k=6e4, d1=3.0)
    z = np.where(t < 0.0, -150.0 * t - 490.0 * t * t, -depth) + 5e-6 * rng.standard_normal(t.size)
    valid = np.ones(t.size, dtype=bool)
    valid[7] = False  # the model covers the valid samples only
    z[7] = np.nan
    return {"t_s": t, "z_cm": z, "z_err_cm": np.full(t.size, 5e-6), "valid": valid,
            "settings": {"sg_window": 21}}


def test_stated_noise_model_is_used_for_the_contact_and_the_fit(rng):
    track = _track(rng)
    z_valid = track["z_cm"][track["valid"]]
    model = fitting.TrackNoise(1.0, np.full(z_valid.size, 5e-6), z_valid, ((1e-5) ** 2,), (0.05,),
                               ("position",))
    segment, impact = impact_segment(track, noise_model=model)
    contact = segment["noise"].contact
    assert contact.model is model
    variance = contact.weights @ model.times(contact.weights, contact.start)
    assert impact["z_contact_err_cm"] == pytest.approx(np.sqrt(variance), rel=1e-6)
    fit, _, _ = fit_segment(track, mass_g=M_G, model="inertial+friction", noise_model=model)
    white, _, _ = fit_segment(track, mass_g=M_G, model="inertial+friction",
                              noise_model=fitting.TrackNoise(1.0, np.full(z_valid.size, 5e-6), z_valid))
    # the stated slow part (0.1 um over 0.05 cm) makes the errors larger than white noise alone
    assert fit.stderr["k"] > 2.0 * white.stderr["k"]


def test_without_a_model_the_residuals_are_fitted(rng):
    segment, _ = impact_segment(_track(rng))
    assert isinstance(segment["noise"].contact.model, fitting._fit_core.CorrelatedNoise)


def test_a_model_of_the_wrong_length_is_refused(rng):
    with pytest.raises(InvalidInput, match="the noise model describes 3 samples"):
        impact_segment(_track(rng), noise_model=fitting.TrackNoise(1.0, np.ones(3), np.zeros(3)))


def test_the_tracks_own_error_model_is_used(rng):
    # a stored track's error_model (read_track_file's dict, NaN where not valid) becomes a
    # fitting.TrackNoise over the valid samples, with the slow parts along the rod
    track = _track(rng)
    white = np.full(track["t_s"].size, 5e-6)
    white[7] = np.nan
    track["error_model"] = {"white_err_cm": white, "corr_var_cm2": ((1e-5) ** 2,),
                            "corr_length_cm": (0.05,)}
    model = track_noise_model(track)
    z_valid = track["z_cm"][track["valid"]]
    assert model.size == z_valid.size and np.array_equal(model.position_cm, z_valid)
    assert model.corr_axis == ("position",) and model.corr_var == ((1e-5) ** 2,)
    segment, impact = impact_segment(track)
    contact = segment["noise"].contact
    assert isinstance(contact.model, fitting.TrackNoise)
    variance = contact.weights @ model.times(contact.weights, contact.start)
    assert impact["z_contact_err_cm"] == pytest.approx(np.sqrt(variance), rel=1e-6)
    # an explicit model takes precedence over the track's
    explicit = fitting.TrackNoise(1.0, np.full(z_valid.size, 5e-6), z_valid)
    segment, _ = impact_segment(track, noise_model=explicit)
    assert segment["noise"].contact.model is explicit
    track["error_model"]["white_err_cm"] = np.full(3, 5e-6)
    with pytest.raises(InvalidInput, match="the track's error model has 3 samples"):
        impact_segment(track)


def test_a_velocimetry_track_without_an_error_model_falls_back():
    import velocimetry

    d = 0.05 * np.arange(40) ** 2 / 40
    x = np.arange(256)[None, :, None] - d[:, None, None]
    frames = np.broadcast_to(100 + 60 * np.cos(2 * np.pi * x / 7.3), (40, 256, 4))
    arrays = track_as_dict(velocimetry.track(frames, frame_interval_s=1e-4, cm_per_px=0.01,
                                             state_error_model=False))
    assert arrays["error_model"] is None and track_noise_model(arrays) is None
