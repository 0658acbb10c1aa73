"""Shared fixtures: a seeded Generator, a Hypothesis profile, a stripe factory.

Package-specific fixtures (``store_path``, ``client``, ...) live in the
``conftest.py`` of ``tests/<package>/``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from tests.stripes import render_stripes

settings.register_profile(
    "impactlab",
    derandomize=True,
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("impactlab")

SEED = 20261213


@pytest.fixture
def rng() -> np.random.Generator:
    """A freshly seeded numpy Generator (same numbers in every test run)."""
    return np.random.default_rng(SEED)


def pytest_collection_modifyitems(items):
    """Tests that drive a real browser against a real server (tests/web) are slow."""
    for item in items:
        if {"page", "browser"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def stripe_frames():
    """Factory for synthetic striped-rod frames with known sub-pixel motion.

    ``stripe_frames(shifts_px, rng=..., **options)`` returns an
    ``(n, rows, cols)`` array; see :func:`tests.stripes.render_stripes`.
    """
    return render_stripes
