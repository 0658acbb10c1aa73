"""Errors at the scale of a short view: the warp correction follows the view, the stated model holds.

In a 64-row view the map learns the print at the first pass's positions,
whose print-induced error varies over one view; the frames' stretch shows
that warp and the warp correction removes it, in shift bins of at most a
quarter of the view (``_estimate_rodmap.warp_bin``). With 64 px bins (the
setting's default, kept in views of 256 rows or more) the errors of the
demo's drops kept a band of wavelengths of two views: the half variogram
along the rod rose from the white error's ~3 mpx^2 to ~22 at 64 px and
fell again at 128 px. Checked on seeded 64x16 px drops of acquisition's
synthetic camera (the demo's), against the truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.velocimetry.demo_drops import track_demo_drop
from velocimetry._estimate_rodmap import warp_bin



def test_warp_bins_are_at_most_a_quarter_of_the_view():
    assert warp_bin(64.0, 64) == 16.0
    assert warp_bin(64.0, 128) == 32.0
    assert warp_bin(64.0, 256) == 64.0  # long views keep the setting's bins
    assert warp_bin(64.0, 512) == 64.0
    assert warp_bin(8.0, 64) == 8.0  # a finer setting is kept


def _drop(projectile, free_fall_cm, seed, **settings):
    """(error px, rod position px, white px, slow parts (var px^2, length px)) of a tracked demo drop,
    over the frames before the stop."""
    rec, result = track_demo_drop(projectile, free_fall_cm, seed, **settings)
    truth = rec.meta["truth"]
    c = result.cm_per_px
    ok = np.flatnonzero(result.valid)
    ok = ok[ok < int(truth["stop_index"])]
    z_true = np.interp(result.t_s[ok], truth["t_s"], truth["z_cm"])
    model = result.error_model
    parts = [(var / c**2, length / c) for var, length in zip(model.corr_var_cm2, model.corr_length_cm)]
    return (result.z_cm[ok] - z_true) / c, -result.z_cm[ok] / c, model.white_err_cm[ok] / c, parts


def _half_variograms(drop, lag_px):
    """(actual, stated) mean half squared difference of errors ``lag_px`` of travel apart."""
    error, position, white, parts = drop
    order = np.argsort(position)
    error, position, white = error[order], position[order], white[order]
    j = np.searchsorted(position, position + lag_px)
    i = np.flatnonzero(j < position.size)
    j = j[i]
    distance = position[j] - position[i]
    actual = np.mean((error[j] - error[i]) ** 2) / 2
    stated = np.mean((white[i] ** 2 + white[j] ** 2) / 2
                     + sum(var * -np.expm1(-distance / length) for var, length in parts))
    return float(actual), float(stated)


@pytest.fixture(scope="module")
def drops():
    # the 1.27 cm steel ball from 3 cm was the worst of seed 0's demo drops (3.9x the stated RMS
    # difference at 64 px with 64 px bins)
    return [_drop("steel_ball_1p27cm", 3.0, 7101), _drop("steel_ball_2p54cm", 15.0, 7102),
            _drop("aluminum_cylinder_1p27x5p08cm", 15.0, 7103)]


@pytest.mark.slow
def test_no_band_of_errors_at_two_views(drops):
    # actual at 64 and 128 px over that at 8 px: measured 1.2-1.9 (64 px bins: 3.8-9.5 at 64 px)
    for drop in drops:
        short, _ = _half_variograms(drop, 8.0)
        for lag_px in (64.0, 128.0):
            actual, _ = _half_variograms(drop, lag_px)
            assert actual < 2.5 * short, lag_px


@pytest.mark.slow
def test_stated_model_holds_at_the_views_scale(drops):
    # pooled sqrt(actual / stated), measured 0.98, 0.99, 1.08, 1.01 (64 px bins: 0.97, 1.25, 1.59, 1.03)
    for lag_px in (16.0, 32.0, 64.0, 128.0):
        actual = stated = 0.0
        for drop in drops:
            a, s = _half_variograms(drop, lag_px)
            actual, stated = actual + a, stated + s
        assert 0.8 <= math.sqrt(actual / stated) <= 1.25, lag_px


def test_the_print_part_is_stated_only_without_a_warp_correction(drops):
    # without a warp correction (map_iterations 0) the print the map misses stays in the shifts and
    # its part (print_error_var) is stated beside the map's noise, over half the view (32 px); with
    # one, only the map's noise: measured 7.0 and 0.09 mpx^2
    view = 64 / 2
    corrected = dict((round(length), var) for var, length in drops[1][3])[view]
    bare = dict((round(length), var) for var, length in
                _drop("steel_ball_2p54cm", 15.0, 7102, map_iterations=0)[3])[view]
    assert bare > 10.0 * corrected
