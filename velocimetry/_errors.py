"""Domain errors of velocimetry."""

from __future__ import annotations


class NoStripes(ValueError):
    """The frames show no stripe pattern to measure (no contrast, no pitch)."""
