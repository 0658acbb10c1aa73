"""Physical constants of the package, defined once (CGS)."""

from __future__ import annotations

__all__ = ["G_CM_S2"]

G_CM_S2 = 980.0
"""Gravitational acceleration used by default everywhere [cm/s^2] (the paper's value)."""
