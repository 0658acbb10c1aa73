"""Physical constants of the package, defined once (CGS)."""

from __future__ import annotations

__all__ = ["CONSISTENCY_LEVEL", "G_CM_S2"]

G_CM_S2 = 980.0
"""Gravitational acceleration used by default everywhere [cm/s^2] (the paper's value)."""

CONSISTENCY_LEVEL = 0.05
"""Level of the joint fit's consistency test: ``JointDragFit.consistent`` is
``consistency_pvalue >= CONSISTENCY_LEVEL`` (k and d1 constant over the group's impact speeds; the
paper's Fig. 2 circles versus crosses). With honest errors a group whose coefficients are constant
is called not constant with this probability."""
