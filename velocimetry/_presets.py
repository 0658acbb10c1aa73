"""Presets: named bundles of every setting of :func:`track`, each overridable."""

from __future__ import annotations

import numbers
from types import MappingProxyType

_COMMON = {
    "pitch_px": None,  # fixed stripe pitch in px; None = estimate
    "rod_threshold": 0.5,  # find_rod threshold
    "predictor_lag": 4,  # frames over which the unwrapping predictor takes velocity
    "direction": "down",  # the rod's one-way motion: "down" (larger rows, falling), "up" or "any"
    "direction_margin": 0.1,  # pitch fraction of a first step allowed against `direction` (noise)
    "blank_fraction": 0.25,  # frames with stripe amplitude below this x median are invalid
    "outlier_sigma": 6.0,  # isolated spikes beyond this many sigma are invalid
    "outlier_floor_px": 0.02,  # ... and beyond outlier_sigma * this (px), so curvature is no spike
    "low_snr": 3.0,  # warn below this per-pixel SNR (peak-to-peak / noise sigma)
    "taper_px": None,  # cosine taper (px) at the profile ends (template); None = none
    "rod_map_passes": 0,  # ("template") passes learning this rod's own print irregularities
    "refine_pitch": True,  # correct the pitch from all frames' stretch
    "illumination_order": 2,  # ("template") Legendre degree of the fitted offset and gain along the rod
    "map_knots_per_px": None,  # ("rodmap") knots per px of the rod's irregularity map; None = by travel (and view)
    "warp_bin_px": 64.0,  # ("rodmap") shift bins of the warp (slow-error) correction
    "light_degree": 8,  # ("rodmap") Legendre degree of the camera-fixed light along the rows
    "calibrate_errors": True,  # ("rodmap") scale the errors to the track's own white noise
    "peak_locking": True,  # ("rodmap") remove the sub-pixel-phase error found from the track's smoothness
    "quick_pitch": False,  # first pitch guess from 16 frames; the pitch along the rod refined near it
    "warm_frames": None,  # ("rodmap") frames of the map iterations before the final map; None = map_frames
}

PRESETS = MappingProxyType(
    {
        "fast": MappingProxyType(
            {
                **_COMMON,
                "estimator": "rodmap",
                "pitch_frames": 64,  # frames for the first pitch estimate (then refined from the map)
                "flatten": False,
                "harmonic_cutoff": 1.0,
                "passes": 1,
                "gn_steps": 1,
                "template_frames": 64,
                "map_iterations": 1,
                "map_frames": 256,
                "cross_fit": False,
                "sg_window": 15,
                "sg_order": 2,
                "quick_pitch": True,
                "warm_frames": 128,
            }
        ),
        "balanced": MappingProxyType(
            {
                **_COMMON,
                "estimator": "rodmap",
                "pitch_frames": 64,
                "flatten": False,
                "harmonic_cutoff": 1.5,
                "passes": 2,
                "gn_steps": 1,
                "template_frames": 256,
                "map_iterations": 1,
                "map_frames": 1024,
                "cross_fit": True,
                "sg_window": 21,
                "sg_order": 2,
            }
        ),
        "accurate": MappingProxyType(
            {
                **_COMMON,
                "estimator": "rodmap",
                "pitch_frames": 64,
                "flatten": False,
                "harmonic_cutoff": 1.5,
                "passes": 3,
                "gn_steps": 2,
                "template_frames": 1024,
                "map_iterations": 1,
                "map_frames": 1_000_000_000,
                "cross_fit": True,
                "sg_window": 31,
                "sg_order": 2,
            }
        ),
    }
)
"""Settings of the presets "fast", "balanced" and "accurate".

estimator : "rodmap" (every preset: each frame registered to the rod's own
    printed profile, learned from the frames; see velocimetry._estimate_rodmap),
    "phase" (phase of the stripe fundamental, Hann window) or "template"
    (maximum-likelihood fit of a periodic template).
map_iterations : ("rodmap") map-learning iterations before the final registration.
warm_frames : ("rodmap") frames (of the ``map_frames``, evenly) that those
    iterations learn and register (None: all): they only remove most of the
    first pass's warp before the final map; the final map learns from all
    ``map_frames``. fast: 128 of 256 (with quick_pitch, on the 9 realistic
    scenes at seeds 20261215, 0 and 1, 2,000 frames: worst RMS/CRLB 1.16 ->
    1.14, honesty 0.79-1.19 -> 0.80-1.20; 64 frames, two seeds: 1.18 and
    0.78-1.32).
map_frames : ("rodmap") frames the map is learned and iterated on, spread
    evenly along the rod's travel (a long rest is thinned: it would dominate
    the map at one sub-pixel phase); every frame is registered to it at the end.
cross_fit : ("rodmap") register two interleaved halves of the frames each to
    the map learned from the other (no frame measured against its own noise).
map_knots_per_px, warp_bin_px, light_degree : ("rodmap") resolution of the
    irregularity map (knots per px; None: 2 when the rod travels at least
    ``FINE_MAP_TRAVEL_PX`` (64 px), ``peak_locking`` is on and, unless
    ``track(state_error_model=False)``, the view has at least
    ``FINE_MAP_VIEW_PX`` (512) rows; else 1. Two
    knots per px follow printed edges of 0.3 px blur (30 seeded realistic
    scenes: worst RMS/CRLB 1.27 -> 1.15) but can carry a one-pixel-periodic
    warp together with a matching shift error, peak locking, which only a
    long travel lets ``peak_locking`` remove: a rod creeping 2 px went from
    0.6 to 3-4 mpx at 2 knots/px; in a short view it also carries a warp
    that the stretch across the view cannot measure: the demo's 64-row drops,
    RMS error 26 mpx at 2 knots/px, 6.5 at 1), shift bins of the slow-error (warp) correction,
    and the Legendre degree of the camera-fixed light.
peak_locking : ("rodmap") remove the shifts' error periodic in their sub-pixel
    phase (two harmonics, coefficients varying along the track), fitted to
    the residuals of a local-polynomial smoother of the track: the frames
    cannot tell it from a matching warp of the learned map, the smooth
    motion can (velocimetry._peaklock).
calibrate_errors : ("rodmap") scale the per-frame errors by the track's own
    white noise (robust spread of error-normalised third differences).
flatten : ("phase") divide out the illumination envelope (two one-pitch boxcars).
illumination_order : ("template") Legendre degree of the per-frame offset and
    gain fitted with the template (uneven light, flicker).
harmonic_cutoff : periodic-template harmonics up to this many cycles/px (h / pitch).
passes : ("template") template passes (coarse to fine).
gn_steps : Gauss-Newton steps per registration (per template pass).
template_frames : frames used to build the periodic template.
sg_window, sg_order : samples and degree of the local polynomial for v, a.
rod_map_passes : ("template") passes that learn this rod's own printing
    irregularities from the aligned residuals (0 in every preset: the
    "rodmap" estimator learns them).
refine_pitch : ("template", "phase") correct the pitch from all frames
    (template: their common stretch; phase: the two half-windows' phase
    offset), so that a pitch error does not scale the displacement. The
    "rodmap" estimator's shifts are in image px whatever the pitch; it
    measures the pitch from the learned map (with its error).
pitch_px : a fixed pitch in px instead of the estimate (still refined).
quick_pitch : the first pitch guess (which only places the frames spread
    along the rod's travel that the pitch is then measured on) from 16
    frames instead of ``pitch_frames``, and that pitch maximised near the
    guess without a periodogram of its own ("rodmap"; the two estimates
    ~5 -> ~3 ms CPU; the map refines the pitch in any case).
outlier_sigma, outlier_floor_px : isolated spikes beyond
    outlier_sigma * max(error, outlier_floor_px) are marked invalid.
blank_fraction : frames whose stripe amplitude is below this fraction of the
    median are blank/saturated (invalid, with a warning).
low_snr : warn (and set quality["low_snr"]) below this per-pixel SNR.
direction : the rod's one-way motion, which resolves temporal aliasing.
    The stripes give each frame's shift only modulo one pitch p, and a
    motion of s per frame looks exactly like the equally smooth motion
    s - p per frame (same acceleration), so smoothness alone cannot choose.
    "down" (default: the falling rod of docs/architecture.md, toward larger rows, z
    decreasing) takes the first step(s) in [-direction_margin p,
    (1 - direction_margin) p), so shifts up to 0.9 pitch per frame are
    tracked; "up" is the mirror image (toward smaller rows, z increasing);
    "any" assumes the motion starts below half a pitch per frame (the
    nearest multiple) and warns, with quality["aliasing_risk"], when the
    tracked shift exceeds 0.3 pitch per frame (its alias is then within a
    factor 2.3 in speed). With "down"/"up", later steps against the
    direction beyond the noise (outlier_sigma x their error, at least
    outlier_floor_px) are flagged in quality["direction_violations"] with a
    warning (frames kept valid).
direction_margin : the fraction of a pitch a first step may go against
    `direction` (a rod at rest with noise stays at ~0), in [0, 0.5).
"""

_INT_MIN = {"pitch_frames": 1, "predictor_lag": 1, "passes": 1, "gn_steps": 1,
            "template_frames": 1, "sg_window": 3, "sg_order": 1, "rod_map_passes": 0,
            "illumination_order": 0, "map_iterations": 0, "map_frames": 8,
            "light_degree": 0}
_FLOAT_RANGE = {"rod_threshold": (0.0, 1.0), "blank_fraction": (0.0, 1.0),
                "outlier_sigma": (0.0, float("inf")), "outlier_floor_px": (0.0, float("inf")), "low_snr": (0.0, float("inf")),
                "harmonic_cutoff": (0.0, float("inf")), "warp_bin_px": (0.0, float("inf"))}


def resolve_settings(preset: str, overrides: dict) -> dict:
    """The preset's settings with ``overrides`` applied and checked."""
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ValueError(f"`preset` must be one of {sorted(PRESETS)}, got {preset!r}")
    settings = dict(PRESETS[preset])
    unknown = sorted(set(overrides) - set(settings))
    if unknown:
        raise TypeError(f"unknown setting(s) {unknown}; known settings: {sorted(settings)}")
    settings.update(overrides)
    for name, low in _INT_MIN.items():
        value = settings[name]
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
            raise ValueError(f"`{name}` must be an integer >= {low}, got {value!r}")
        settings[name] = int(value)
    for name, (low, high) in _FLOAT_RANGE.items():
        value = settings[name]
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not low < value < high:
            raise ValueError(f"`{name}` must be a number in ({low}, {high}), got {value!r}")
        settings[name] = float(value)
    if settings["direction"] not in ("down", "up", "any"):
        raise ValueError(f"`direction` must be 'down', 'up' or 'any', got {settings['direction']!r}")
    margin = settings["direction_margin"]
    if isinstance(margin, bool) or not isinstance(margin, numbers.Real) or not 0.0 <= margin < 0.5:
        raise ValueError(f"`direction_margin` must be a number in [0, 0.5), got {margin!r}")
    settings["direction_margin"] = float(margin)
    if settings["estimator"] not in ("phase", "template", "rodmap"):
        raise ValueError(f"`estimator` must be 'rodmap', 'phase' or 'template', got {settings['estimator']!r}")
    for name in ("flatten", "refine_pitch", "cross_fit", "calibrate_errors", "peak_locking", "quick_pitch"):
        if not isinstance(settings[name], bool):
            raise TypeError(f"`{name}` must be a bool, got {settings[name]!r}")
    warm = settings["warm_frames"]
    if warm is not None:
        if isinstance(warm, bool) or not isinstance(warm, numbers.Integral) or warm < 8:
            raise ValueError(f"`warm_frames` must be None or an integer >= 8, got {warm!r}")
        settings["warm_frames"] = int(warm)
    knots = settings["map_knots_per_px"]
    if knots is not None:
        if isinstance(knots, bool) or not isinstance(knots, numbers.Integral) or knots < 1:
            raise ValueError(f"`map_knots_per_px` must be None or an integer >= 1, got {knots!r}")
        settings["map_knots_per_px"] = int(knots)
    for name in ("pitch_px", "taper_px"):
        value = settings[name]
        if value is not None:
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value > 0:
                raise ValueError(f"`{name}` must be None or a number > 0, got {value!r}")
            settings[name] = float(value)
    if settings["sg_order"] >= settings["sg_window"]:
        raise ValueError(
            f"`sg_order` ({settings['sg_order']}) must be < `sg_window` ({settings['sg_window']})"
        )
    settings["preset"] = preset
    return settings
