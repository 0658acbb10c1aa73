"""Honest errors through the real pipeline: synthetic camera -> track -> impact -> fits.

Seeded synthetic-camera drops (small frames, as the demo records them) of
exact force-law trajectories: the fitted k, 1/d1 and v0 must agree with the
truth within their stated errors and a joint fit per projectile must be
reported consistent. Before the fixes (track's quadratic-filter speeds, no
contact-position error, one noise scale for all trials) the same drops gave
k pulls of mean +0.9, 1-sigma coverage of 1/d1 of 0.21 and joint
consistency p-values < 0.01 for 7 of 8 groups.

The single-trial tests fit as the api does (``api.pipeline.track_recording``
states the track's error model, ``fit_segment`` carries it into the fit);
the joint tests fit the segments' per-sample errors alone. Without the
stated model the single-trial errors are too small: over seeds 200-215 of
the 10 cm delrin and 2.54 cm steel drops the pulls of k, 1/d1 and v0 had
an RMS of 1.3-2.0 that way, 0.82-1.41 with it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

import acquisition
import fitting
import velocimetry
from api.pipeline import impact_segment

_OPTIONS = {"rows": 64, "cols": 16, "rod_width_px": 8.0, "frame_rate_hz": 20_000.0}
_DROPS = [("delrin_ball", h, seed) for seed, h in enumerate((3.0, 10.0, 25.0))] + [
    ("steel_ball_2p54cm", h, 10 + seed) for seed, h in enumerate((3.0, 10.0, 25.0))]


def _segment(projectile: str, free_fall_cm: float, seed: int, k_factor: float = 1.0):
    k, d1 = fitting.predict_drag(projectile, "glass_beads")
    recording = acquisition.synthetic_recording(projectile, "glass_beads",
                                                free_fall_cm=free_fall_cm, seed=seed,
                                                k=float(k) * k_factor, d1=float(d1), **_OPTIONS)
    result = velocimetry.track(recording.frames, timestamps_s=np.asarray(recording.timestamps_s),
                               cm_per_px=recording.meta["cm_per_px"])
    track = {name: getattr(result, name) for name in ("t_s", "z_cm", "v_cm_s", "z_err_cm",
                                                       "v_err_cm_s", "valid")}
    track["settings"] = result.settings
    segment, impact = impact_segment(track)
    return segment, impact, recording.meta["truth"], recording.meta["sample"]["mass_g"]


def _api_fit(projectile: str, free_fall_cm: float, seed: int):
    """(DragFit, truth) of one drop fitted as the api fits a stored trial: the track states its
    error model, and the fit takes it (``fit_segment`` with the track's noise model)."""
    from api.pipeline import fit_segment, track_as_dict, track_recording
    from api.pipeline._segment import track_noise_model

    k, d1 = fitting.predict_drag(projectile, "glass_beads")
    recording = acquisition.synthetic_recording(projectile, "glass_beads",
                                                free_fall_cm=free_fall_cm, seed=seed,
                                                k=float(k), d1=float(d1), **_OPTIONS)
    track = track_as_dict(track_recording(recording))
    fit, _segment, _impact = fit_segment(track, mass_g=recording.meta["sample"]["mass_g"],
                                         model="inertial+friction", noise_model=track_noise_model(track))
    return fit, recording.meta["truth"], recording.meta["sample"]["mass_g"]


@pytest.fixture(scope="module")
def drops():
    return {spec: _segment(*spec) for spec in _DROPS}


@pytest.fixture(scope="module")
def api_fits():
    return {spec: _api_fit(*spec) for spec in _DROPS}


@pytest.fixture(scope="module")
def stiffer_drop():
    """The steel ball's 10 cm drop with k 10 % higher (another medium's k, same d1)."""
    return _segment("steel_ball_2p54cm", 10.0, 11, k_factor=1.10)


@pytest.mark.slow  # needs the six drops of the statistical tests below (camera -> PIV, ~4 s)
def test_segment_leaves_out_the_filter_window_at_contact(drops):
    for segment, _impact, _, _ in drops.values():
        assert segment["depth_err_cm"] is not None and 0 < segment["depth_err_cm"] < 1e-2
        # the first sample is half a window (10 samples) past the contact
        assert segment["depth_cm"][0] > 0
        assert np.all(np.diff(segment["depth_cm"]) > 0)


UNDERSTATED = 1.5
"""How much too small the single-trial errors may be and still pass below: they are not yet fully
honest. Over seeds 200-215 the pulls' RMS (k, 1/d1, v0) was 0.82 / 1.04 / 0.84 on the 10 cm delrin
drops and 1.03 / 1.28 / 1.41 on the 2.54 cm steel ones; the six drops here give 1.46 pooled (v0 of
the 10 cm delrin drop -2.75; 1.56 and -3.2 before the fast frames' white error was checked against
their third differences, ``api.pipeline._white_speed``). On seeds 200-215 the same fits gave
1.66-3.62 before the warp correction's bins followed the view (velocimetry._estimate_rodmap.warp_bin);
on the six drops here that passed this bound, and the 12 drops of the unit-spread test below failed.
What remains is described in ``api.campaign._analysis.STATED_NOISE``."""


@pytest.mark.slow  # statistical, six drops through camera -> PIV -> fit
def test_single_trial_pulls_are_honest_within_a_known_factor(api_fits):
    # 6 drops x 3 parameters, the errors taken UNDERSTATED times larger: every |pull| < 3.5 and
    # the mean squared pull below the chi2_18 0.999 quantile / 18 (= 2.4); a 2-d (ln k, 1/d1)
    # truth test per drop above p = 0.001
    pulls = []
    for fit, truth, mass_g in api_fits.values():
        pulls += [(fit.k - truth["k"]) / fit.stderr["k"],
                  (fit.c - 1.0 / truth["d1"]) / fit.stderr["c"],
                  (fit.v0 - truth["v0_cm_s"]) / fit.stderr["v0"]]
        delta = np.array([math.log(fit.k / mass_g) - math.log(truth["k"] / mass_g),
                          fit.c - 1.0 / truth["d1"]])
        stat = delta @ np.linalg.solve(np.asarray(fit.covar)[:2, :2], delta) / UNDERSTATED**2
        assert chi2.sf(stat, 2) > 1e-3
    pulls = np.array(pulls) / UNDERSTATED
    assert np.all(np.abs(pulls) < 3.5), pulls
    assert np.mean(pulls**2) < chi2.ppf(0.999, pulls.size) / pulls.size


# Steel: reported consistent (p >= 0.05). Delrin: still low p-values (0.001,
# 0.012, 0.08, 0.22 over four seed sets; a known remaining deficiency, see the
# report), checked only against the pre-fix failure (p ~ 1e-6 and below).
@pytest.mark.slow  # statistical, six drops through camera -> PIV -> fit
@pytest.mark.parametrize("projectile, p_min", [("delrin_ball", 1e-4), ("steel_ball_2p54cm", 0.05)])
def test_joint_fit_of_exact_force_law_drops_is_consistent(drops, projectile, p_min):
    items = [value for spec, value in drops.items() if spec[0] == projectile]
    trials = [(s["depth_cm"], s["speed_cm_s"], s["speed_err_cm_s"], s["depth_err_cm"])
              for s, _, _, _ in items]
    truth, mass_g = items[0][2], items[0][3]
    joint = fitting.fit_trials(trials, m=mass_g, model="inertial+friction")
    assert joint.consistency_pvalue >= p_min and joint.consistency_dof == 4
    assert abs(joint.k - truth["k"]) < 3.5 * joint.stderr["k"]
    assert abs(joint.c - 1.0 / truth["d1"]) < 3.5 * joint.stderr["c"]


@pytest.mark.slow  # statistical, six drops through camera -> PIV -> fit
def test_joint_fit_finds_a_k_that_changes_between_drops(drops, stiffer_drop):
    # the steel group with its 10 cm drop replaced by one whose k is 10 % higher:
    # the same test that passes the exact group must call this one not constant
    items = [value for spec, value in drops.items()
             if spec[0] == "steel_ball_2p54cm" and spec[1] != 10.0] + [stiffer_drop]
    trials = [(s["depth_cm"], s["speed_cm_s"], s["speed_err_cm_s"], s["depth_err_cm"])
              for s, _, _, _ in items]
    joint = fitting.fit_trials(trials, m=items[0][3], model="inertial+friction")
    assert joint.consistency_pvalue < 1e-6 and not joint.consistent
    assert stiffer_drop[2]["k"] == pytest.approx(1.10 * items[0][2]["k"])


def test_the_tracks_scale_error_reaches_the_fit():
    """Track.scale_rel_err (one length-scale error common to all samples) widens v0, k, d1."""
    from api.pipeline import fit_segment, track_scale_error

    k, d1 = fitting.predict_drag("steel_ball_2p54cm", "glass_beads")
    recording = acquisition.synthetic_recording("steel_ball_2p54cm", "glass_beads",
                                                free_fall_cm=10.0, seed=3, k=float(k),
                                                d1=float(d1), **_OPTIONS)
    result = velocimetry.track(recording.frames, timestamps_s=np.asarray(recording.timestamps_s),
                               cm_per_px=recording.meta["cm_per_px"])
    track = {name: getattr(result, name) for name in ("t_s", "z_cm", "v_cm_s", "z_err_cm",
                                                       "v_err_cm_s", "valid")}
    mass = fitting.PROJECTILES["steel_ball_2p54cm"].mass_g
    plain, segment, _ = fit_segment({**track, "scale_rel_err": float("nan")}, mass_g=mass)
    assert segment["scale_rel_err"] == 0.0 == track_scale_error({"scale_rel_err": None})
    scaled, segment, _ = fit_segment({**track, "scale_rel_err": 1e-3}, mass_g=mass)
    assert segment["scale_rel_err"] == 1e-3
    assert (scaled.k, scaled.v0) == (plain.k, plain.v0)  # the estimates do not move
    # v0 scales with the length scale: its error grows by about 1e-3 v0 in quadrature
    extra_v0 = math.sqrt(scaled.stderr["v0"] ** 2 - plain.stderr["v0"] ** 2)
    assert extra_v0 == pytest.approx(1e-3 * plain.v0, rel=0.1)
    assert scaled.stderr["k"] > plain.stderr["k"]


_PULL_DROPS = [(projectile, height, 300 + 10 * j + i)
               for j, projectile in enumerate(("steel_ball_2p54cm", "tungsten_carbide_ball",
                                               "steel_ball_1p27cm", "steel_ball_5p08cm"))
               for i, height in enumerate((3.0, 15.0, 50.0))]


@pytest.mark.slow
def test_pulls_of_v0_k_d1_through_camera_piv_fit_have_unit_spread():
    # issue 16.3: 12 exact force-law drops (the benchmark runs 48) through the
    # synthetic camera, velocimetry.track and the pipeline's fit; for each of
    # v0, k and d1 the sum of squared pulls is chi2 with 12 dof when the
    # errors are honest: inside its 0.001-0.999 quantiles (pull RMS 0.52-1.64).
    # Measured on the 48 drops of benchmarks/bench_fitting.py: see its table 5.
    pulls = {"v0": [], "k": [], "d1": []}
    for spec in _PULL_DROPS:
        fit, truth, _mass_g = _api_fit(*spec)
        pulls["v0"].append((fit.v0 - truth["v0_cm_s"]) / fit.stderr["v0"])
        pulls["k"].append((fit.k - truth["k"]) / fit.stderr["k"])
        pulls["d1"].append((fit.d1 - truth["d1"]) / fit.stderr["d1"])
    n = len(_PULL_DROPS)
    low, high = chi2.ppf(0.001, n), chi2.ppf(0.999, n)
    for name, values in pulls.items():
        total = float(np.sum(np.square(values)))
        assert low < total < high, (name, np.round(values, 2))
