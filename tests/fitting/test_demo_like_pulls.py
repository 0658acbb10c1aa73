"""Drops with the demo's stated error model: honest pulls when it is right, wide when its view part is short.

The parts are those velocimetry states on the demo's 64-row scenes of the
1.27 cm steel ball (seed 0: white 1.6 mpx; the print seen through the view,
2.2 mpx over view/2 = 32 px of travel; the warp walk 1.8 mpx over 5.3 cm;
the origin 0.45 mpx; 0.0035 cm per px). Measured against the truth there, the
view part's variance is 1.1-25x (median 3.1x) larger than stated
(tests/api/campaign/test_demo_track_errors.py), while the white part is
right. Drawn with the view part 3.1x and fitted with the stated one, the
pulls of k, 1/d1 and v0 widen to 1.6-1.7: an understated view part of the
measured size is enough to explain the demo's wide pulls (k 1.13, 1/d1
1.19, v0 1.52 over seeds 0-4's 135 constant-coefficient trials).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import fitting
from tests.fitting.synth import stated_noise_drop

CM_PER_PX = 0.0035
WHITE_CM = 1.6e-3 * CM_PER_PX
STATED_PARTS = (((2.2e-3 * CM_PER_PX) ** 2, 32 * CM_PER_PX),  # the view's print (and map noise)
                ((1.8e-3 * CM_PER_PX) ** 2, 5.3),  # the warp correction's walk
                ((0.45e-3 * CM_PER_PX) ** 2, 2660.0))  # the origin
PROJECTILE, MEDIUM = "steel_ball_1p27cm", "glass_beads"
HEIGHTS_CM = (3.0, 15.0, 50.0)  # the demo's


def restated(trial, parts):
    """The trial with its segment noise (and contact error) stated by ``parts`` instead."""
    noise = trial[4]
    drawn = noise.contact.model
    model = fitting.TrackNoise(1.0, drawn.err_cm, drawn.position_cm, tuple(v for v, _ in parts),
                               tuple(length for _, length in parts), ("position",) * len(parts))
    contact = dataclasses.replace(noise.contact, model=model)
    w = np.zeros((model.size, 1))
    w[contact.start:contact.start + contact.weights.size, 0] = contact.weights
    depth_err = math.sqrt(float((w.T @ model.times(w))[0, 0]))
    return trial[:3] + (depth_err, dataclasses.replace(noise, contact=contact))


def pull_spreads(view_factor, *, n=60, seed=5):
    """Std of the k, 1/d1, v0 pulls over ``n`` drops drawn with the view part x ``view_factor``."""
    m = fitting.PROJECTILES[PROJECTILE].mass_g
    k, d1 = (float(v) for v in fitting.predict_drag(PROJECTILE, MEDIUM))
    drawn = ((STATED_PARTS[0][0] * view_factor, STATED_PARTS[0][1]),) + STATED_PARTS[1:]
    rng = np.random.default_rng(seed)
    pulls = []
    for i in range(n):
        v0 = math.sqrt(2.0 * fitting.G_CM_S2 * HEIGHTS_CM[i % len(HEIGHTS_CM)])
        drop = stated_noise_drop(rng, v0, m=m, k=k, d1=d1, white_cm=WHITE_CM, parts=drawn)
        depth, speed, speed_err, depth_err, noise = restated(drop["trial"], STATED_PARTS)
        fit = fitting.fit_trial(depth, speed, m=m, speed_err_cm_s=speed_err, depth_err_cm=depth_err,
                                segment_noise=noise, model="inertial+friction").to_dict()
        err = fit["stderr"]
        pulls.append(((fit["k"] - k) / err["k"],
                      (1.0 / fit["d1"] - 1.0 / d1) / (err["d1"] / fit["d1"] ** 2),
                      (fit["v0"] - drop["v0"]) / err["v0"]))
    return np.std(np.asarray(pulls), axis=0)


def test_the_demos_stated_parts_give_honest_pulls_when_they_are_right():
    spreads = pull_spreads(1.0)  # measured 0.95, 0.95, 0.93 (seed 5, 60 drops)
    assert np.all((spreads > 0.8) & (spreads < 1.25)), spreads


@pytest.mark.parametrize("view_factor, low", [(3.1, 1.4), (9.0, 2.2)])
def test_an_understated_view_part_widens_every_pull(view_factor, low):
    # 3.1: the demo's median shortfall (measured 1.66, 1.65, 1.62); 9: its 1.27 cm ball's (2.85, 2.84, 2.78)
    spreads = pull_spreads(view_factor)
    assert np.all(spreads > low), spreads
