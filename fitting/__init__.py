"""Force law, exact solution, depth prediction, fits and materials scaling.

Pure physics and statistics on numpy/scipy, in CGS units (cm, s, g, dyn).
The public names are listed in ``__all__``; code lives in private modules.
"""

G_CM_S2 = 980.0
"""Gravitational acceleration used by default everywhere [cm/s^2] (the paper's value)."""

__all__ = ["G_CM_S2"]
