"""The demo's tracks against their truth: is the stated error model honest at the scales the fits use?

The joint consistency test with the stated noise (``analyse_store(stated_noise=True)``)
is only as honest as that noise. Measured on the demo's 27 constant-coefficient
drops of seed 0 (64x16 px, 20 kHz), the RMS difference of two positions a
distance ``lag`` of rod travel apart, actual over stated:

====================  ====  ====  ====  ====  ====  ====  ====  ====
lag (px)              1     4     8     16    32    64    128   256
====================  ====  ====  ====  ====  ====  ====  ====  ====
pooled over 27        1.03  1.06  0.89  0.90  0.92  1.00  0.92  0.98
before                0.97  0.96  0.83  0.95  1.27  1.60  1.00  1.19
====================  ====  ====  ====  ====  ====  ====  ====  ====

"before": the warp correction's shift bins were 64 px, as long as the view.
The map learns the print at the first pass's positions, whose print-induced
error (the stripes' edge irregularity, 0.12 px per edge, averaged over one
view) varies over one view; the frames' stretch shows that warp, but 64 px
bins, interpolated between their centres, cannot follow wavelengths of two
views: the errors kept a band of wavelengths 85-170 px (the variance of
differences rose to 64 px and fell again at 128), 1.1-25x (median 3.1x)
the stated variance at the view's scale, which the print's stated part
(an exponential of half the view) neither held nor shaped. With bins of a
quarter of the view (``velocimetry._estimate_rodmap.warp_bin``) the band is
gone (half variogram at 64 px 22 -> 3.5 mpx^2, white 2.7), and the print's
part is no longer stated where the correction runs (what it leaves is its
walk). With a perfectly periodic print (``print_jitter_px=0``, everything
else unchanged) every scale was honest before and is now. What the
stated noise still missed was the print at speed: a frame moving a few px
sees a part of the print its neighbours do not, and its frame-to-frame
error exceeded velocimetry's white part 1.3-4x in variance at 2-5 px per
frame (tests/api/pipeline/test_stated_white_by_speed.py; see
``api.campaign._analysis.STATED_NOISE``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from api.campaign import campaign_specs, run_campaign
from api.pipeline._segment import track_noise_model
from api.store import TrialStore, select_trials

CM_PER_PX = 0.0035  # the demo camera's (acquisition.Optics default)
SCENES = (("steel_ball_1p27cm", "glass_beads", 3.0), ("steel_ball_2p54cm", "beach_sand", 3.0),
          ("aluminum_cylinder_1p27x5p08cm", "glass_beads", 15.0))
"""Three of seed 0's constant-coefficient drops (two of them the groups that the
stated noise would reject: 1.27 cm steel in glass beads, 2.54 cm steel in sand)."""


def variogram(z_cm, err_cm, white_cm, noise, lag_cm):
    """(actual, stated) mean squared difference of two positions ``lag_cm`` of travel apart."""
    order = np.argsort(z_cm)
    z, e, w2 = z_cm[order], err_cm[order], white_cm[order] ** 2
    j = np.searchsorted(z, z + lag_cm)
    i = np.flatnonzero(j < z.size)
    j = j[i]
    d = z[j] - z[i]
    stated = w2[i] + w2[j] + sum(2.0 * var * (1.0 - np.exp(-d / length))
                                 for var, length in zip(noise.corr_var, noise.corr_length))
    return float(np.mean((e[j] - e[i]) ** 2)), float(np.mean(stated))


def _tracks(data_dir, **recording_options):
    """(track, truth) of the SCENES, recorded (with ``recording_options``), tracked and fitted as
    the demo does."""
    specs = [s for s in campaign_specs(seed=0)
             if (s.projectile, s.medium, s.free_fall_cm) in SCENES]
    assert len(specs) == len(SCENES) and not any(s.shallow for s in specs)
    run_campaign(data_dir, specs=specs, n_workers=1, progress=False, figures=False,
                 recording_options=recording_options)
    store = TrialStore(data_dir)
    out = []
    for trial_id in select_trials(store):
        truth = store.read_recording(trial_id).meta["truth"]
        out.append((store.read_track(trial_id), truth))
    assert len(out) == len(SCENES)
    return out


@pytest.fixture(scope="module")
def demo_tracks(tmp_path_factory):
    """The demo's SCENES as the demo records them."""
    return _tracks(tmp_path_factory.mktemp("demo-track-errors"))


def _ratios(demo_tracks, lag_px):
    """Pooled sqrt(actual / stated) variogram at ``lag_px`` over the scenes' falls (contact..stop)."""
    actual = stated = 0.0
    for track, truth in demo_tracks:
        noise = track_noise_model(track)
        valid = np.asarray(track["valid"], bool)
        t = np.asarray(track["t_s"], float)[valid]
        z = np.asarray(track["z_cm"], float)[valid]
        err = z - np.interp(t, truth["t_s"], truth["z_cm"])
        moving = slice(0, int(truth["stop_index"]))
        a, s = variogram(z[moving], err[moving], noise.err_cm[moving], noise, lag_px * CM_PER_PX)
        actual, stated = actual + a, stated + s
    return math.sqrt(actual / stated)


@pytest.mark.slow
@pytest.mark.parametrize("lag_px", [1.0, 4.0])
def test_demo_tracks_state_their_white_error(demo_tracks, lag_px):
    # measured 0.97 and 1.00 on these three (0.97 and 0.96 pooled over seed 0's 27)
    assert 0.85 <= _ratios(demo_tracks, lag_px) <= 1.15


@pytest.mark.slow
def test_demo_tracks_state_their_error_at_the_views_scale(demo_tracks):
    # measured 0.99 and 0.98 on these three (0.87 and 0.94 pooled over seed 0's 27); 1.96 and 2.64
    # before the warp correction's bins followed the view (module docstring)
    for lag_px in (32.0, 64.0):
        assert 0.8 <= _ratios(demo_tracks, lag_px) <= 1.25, lag_px


@pytest.mark.slow
def test_with_a_periodic_print_the_views_scale_is_honest(tmp_path):
    # the cause of the xfail above: measured 0.98, 0.99, 0.97, 0.97 at 16-128 px
    tracks = _tracks(tmp_path, print_jitter_px=0.0)
    for lag_px in (16.0, 32.0, 64.0, 128.0):
        assert 0.85 <= _ratios(tracks, lag_px) <= 1.15, lag_px
