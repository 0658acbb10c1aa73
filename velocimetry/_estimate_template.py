"""The periodic-template estimators: a learned Fourier template, or a printed square wave.

"template": maximum-likelihood fit of every frame to a periodic template
learned from the frames (see :mod:`._template`), optionally with passes that
learn the rod's own irregularities (:mod:`._rodmap`); the pitch is refined
from the frames' common stretch. "square-template": for a (near) integer
pitch, where a learned template is degenerate (peak locking), a closed-form
printed square wave (duty, soft edges; :mod:`._square`) is fitted instead.
"""

from __future__ import annotations

import numpy as np

from . import _rodmap, _square, _template
from ._estimate import Estimate, evenly, normalised
from ._profiles import flatten


def fit_templates(profiles, index, shift, weights, pitch, harmonics, settings):
    """Template passes, coarse to fine, on the frames ``index``."""
    order = settings["illumination_order"]
    data = normalised(profiles[index])
    d = shift[index].copy()
    passes = settings["passes"]
    schedule = [min(harmonics, 3)] + [harmonics] * (passes - 1) if passes > 1 else [harmonics]
    refined = None
    for h_pass in schedule:
        sub = evenly(np.arange(index.size), settings["template_frames"])
        if refined is None:
            y, w = flatten(profiles[index[sub]], pitch)[0], weights
        else:
            y, g2 = _template.unlit(data[sub], refined.offset[sub], refined.gain[sub])
            w = weights[None, :] * g2
        template = _template.fit_template(y, d[sub], w, pitch, h_pass)
        refined = _template.refine(
            data, d, weights, template, steps=settings["gn_steps"], illumination_order=order, start=refined
        )
        d = refined.shift_px
    return refined, template


def fit_square(profiles, index, shift, weights, pitch, settings):
    """Parametric square-wave template fitted on a subset, then every frame refined."""
    order = settings["illumination_order"]
    data = normalised(profiles[index])
    sub = evenly(np.arange(index.size), min(settings["template_frames"], 32))
    template, _, _ = _square.fit_square_template(
        data[sub], shift[index][sub], weights, pitch, illumination_order=order,
        maxiter=settings.get("square_maxiter", 80),
    )
    # the phase estimate refers to the fundamental; the template is centred on it
    refined = _template.refine(
        data, shift[index], weights, template, steps=settings["gn_steps"] + 1, illumination_order=order
    )
    return refined, template


def estimate_template(profiles, index, shift, weights, pitch, harmonics, square, settings) -> Estimate:
    """Shifts of the frames ``index`` by the periodic (or square-wave) template fit."""
    if square:
        refined, template = fit_square(profiles, index, shift, weights, pitch, settings)
        name = "square-template"
    else:
        refined, template = fit_templates(profiles, index, shift, weights, pitch, harmonics, settings)
        name = "template"
    if settings["rod_map_passes"]:
        data_n = normalised(profiles[index])
        for _ in range(settings["rod_map_passes"]):
            template = _rodmap.rod_map(data_n, refined, template)
            refined = _template.refine(
                data_n, refined.shift_px, weights, template, steps=settings["gn_steps"],
                illumination_order=settings["illumination_order"], start=refined,
            )
    shift_px = refined.shift_px
    if settings["refine_pitch"] and refined.stretch[1] > 0:
        # the frames' common stretch against the template = the pitch error
        stretch = refined.stretch[0] / refined.stretch[1]
        pitch = pitch * (1.0 + stretch)
        shift_px = shift_px * (1.0 + stretch)
    level = profiles[index].mean(axis=1)
    contrast = np.abs(refined.gain[:, 0]) * template.peak_to_peak() * level
    noise = refined.noise * level
    return Estimate(shift_px, refined.shift_err_px, contrast, noise, float(pitch), float("nan"), name,
                    np.arange(index.size))
