"""Domain errors of the fitting package (all subclasses of ValueError)."""

from __future__ import annotations

__all__ = ["NoRealDepth", "ImpactNotFound"]


class NoRealDepth(ValueError):
    """The requested penetration depth has no real, physical solution.

    Raised for a Lambert-W argument below the branch point -1/e, and by
    :func:`fitting.predict_depth` when the total drop distance ``H`` is
    shorter than the depth the projectile reaches when released at rest on
    the surface (no free-fall height ``h >= 0`` gives ``h + d(h) = H``).
    """


class ImpactNotFound(ValueError):
    """A track holds no recognisable impact (no contact or no deceleration)."""
