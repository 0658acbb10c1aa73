"""Fixtures of the api tests: a fresh store per test, clients, keys, the quick campaign.

Builders and constants that test modules import live in ``tests/api/support.py``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from api import Settings, TrialStore
from api.store import create_key
from tests.api.support import (BEADS, STEEL, TRIAL_BODY, build_quick_campaign, drop_recording,
                               make_client, tiny_recording)

__all__ = ["BEADS", "STEEL", "TRIAL_BODY", "drop_recording", "make_client", "tiny_recording"]


@pytest.fixture
def store_path(tmp_path):
    """A fresh data directory under ``tmp_path``."""
    return tmp_path / "data"


@pytest.fixture
def settings(store_path):
    """Settings of a fresh store: keys required, jobs in a thread pool."""
    return Settings(data_dir=store_path, job_executor="thread", job_workers=2,
                    max_upload_bytes=4 * 1024 * 1024)


@pytest.fixture
def store(store_path):
    return TrialStore(store_path)


@pytest.fixture
def client(settings):
    """TestClient over a fresh store (``get_settings`` overridden)."""
    with make_client(settings) as test_client:
        yield test_client


@pytest.fixture
def write_key(store):
    return create_key(store, "write", "tests")[1]


@pytest.fixture
def read_key(store):
    return create_key(store, "read", "tests")[1]


@pytest.fixture
def auth(write_key):
    """Headers with a write key."""
    return {"Authorization": f"Bearer {write_key}"}


@pytest.fixture
def quick_campaign(tmp_path_factory, tmp_path) -> tuple[Path, dict]:
    """A private copy of the quick demo store and the demo's JSON output."""
    source, output = build_quick_campaign(tmp_path_factory.getbasetemp())
    copy = tmp_path / "store"
    shutil.copytree(source, copy)
    return copy, output


def pytest_collection_modifyitems(items):
    """Tests that need the quick demo campaign (built once per worker, ~20 s) are slow."""
    for item in items:
        if "quick_campaign" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)
