"""Stripe PIV: high-speed frames of a striped rod in, z(t), v(t), a(t) out.

Pure image math (numpy/scipy; cv2 only where much faster). Imports no other
project package.

The rod's columns are averaged into one profile per frame (frames may be an
array, a sliceable array-like such as an HDF5 dataset, or a frame iterator,
read in chunks). A first pass takes the phase of the stripes' fundamental
(Hann window, one DFT bin); the one-pitch ambiguity is resolved by a
constant-velocity predictor on the timestamps, started in the rod's declared
one-way ``direction`` (default "down", falling: temporal aliasing above half
a pitch per frame cannot be resolved by smoothness alone; see PRESETS).
Every preset then learns the rod's own printed profile in rod coordinates
(a periodic stripe template plus a coarse map of this print's
irregularities, with the illumination fixed in the camera frame separated
from the print that moves through it) and registers every frame to its
slice of it by Gauss-Newton, vectorised over frames; a slowly varying error
the map would learn along with the print is measured from the frames'
stretch against it and removed (see ``_estimate_rodmap``). The presets
differ in how many frames the map is learned on and refined with. The
earlier estimators remain as settings: ``estimator="phase"`` (the
fundamental's phase alone) and ``estimator="template"`` (a periodic
template; a printed square wave at near-integer pitch). Errors are
cross-fitted (no frame measured against a map holding its own noise) and
checked against the track's own white noise; ``Track.scale_rel_err`` is the
relative error of the measured pitch. SNR (``Track.quality["snr"]``) is the
peak-to-peak stripe contrast over the per-pixel noise sigma of a single
frame.
"""

from ._crlb import crlb_px
from ._derivatives import local_polynomial
from ._errors import NoStripes
from ._pitch import stripe_pitch_px
from ._presets import PRESETS
from ._profiles import column_profiles, find_rod
from ._track import ErrorModel, Track, displacements_px, track

__all__ = [
    "ErrorModel",
    "NoStripes",
    "PRESETS",
    "Track",
    "column_profiles",
    "crlb_px",
    "displacements_px",
    "find_rod",
    "local_polynomial",
    "stripe_pitch_px",
    "track",
]
