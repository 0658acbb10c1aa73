"""Stripe PIV: high-speed frames of a striped rod in, z(t), v(t), a(t) out.

Pure image math (numpy/scipy; cv2 only where much faster). Imports no other
project package.

The rod's columns are averaged into one profile per frame. "fast" takes the
phase of the stripes' fundamental (Hann window, one DFT bin); "balanced" and
"accurate" fit every frame by maximum likelihood to a periodic template
learned from the frames (harmonics above Nyquist resolved through the
non-integer pitch), with a polynomial offset and gain along the rod for
uneven light and flicker; for a near-integer pitch, where a learned template
is degenerate, a printed-square-wave template (duty, soft edges) is fitted
instead. Every frame is measured against the same fixed reference, so errors
do not accumulate; the pitch is refined from all frames' common stretch.
The one-pitch ambiguity is resolved by a constant-velocity predictor on the
timestamps, started in the rod's declared one-way ``direction`` (default
"down", falling: temporal aliasing above half a pitch per frame cannot be
resolved by smoothness alone; see PRESETS). SNR (``Track.quality["snr"]``) is the peak-to-peak stripe
contrast over the per-pixel noise sigma of a single frame.
"""

from ._crlb import crlb_px
from ._derivatives import local_polynomial
from ._errors import NoStripes
from ._pitch import stripe_pitch_px
from ._presets import PRESETS
from ._profiles import column_profiles, find_rod
from ._track import Track, displacements_px, track

__all__ = [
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
