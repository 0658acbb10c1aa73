"""Stripe PIV: high-speed frames of a striped rod in, z(t), v(t), a(t) out.

Pure image math (numpy/scipy; cv2 only where much faster). Imports no other
project package.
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
