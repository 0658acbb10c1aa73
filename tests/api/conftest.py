"""Fixtures of the api tests: a fresh store per test, clients, keys, recordings."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

import acquisition
from api import Settings, TrialStore, create_app, get_settings
from api.store import create_key

STEEL = "steel_ball_2p54cm"
BEADS = "glass_beads"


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


def make_client(settings: Settings) -> TestClient:
    app = create_app()
    app.dependency_overrides[get_settings] = lambda: settings
    return TestClient(app)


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


def tiny_recording(n_frames: int = 6, rows: int = 12, cols: int = 5, seed: int = 0):
    """A few random uint16 frames as an acquisition.Recording."""
    frames = np.random.default_rng(seed).integers(0, 4096, (n_frames, rows, cols), dtype=np.uint16)
    return acquisition.Recording(frames, np.arange(n_frames) * 1e-3, np.arange(n_frames),
                                 {"source": "test", "cm_per_px": 0.01, "frame_rate_hz": 1000.0})


def drop_recording(free_fall_cm: float = 5.0, seed: int = 1):
    """A small physics-true synthetic drop (steel ball into glass beads)."""
    return acquisition.synthetic_recording(STEEL, BEADS, free_fall_cm=free_fall_cm, rows=64,
                                           cols=16, frame_rate_hz=20000.0, seed=seed)


TRIAL_BODY = {
    "projectile": STEEL,
    "medium": BEADS,
    "free_fall_cm": 5.0,
    "camera": {"cm_per_px": 0.0035, "stripe_pitch_cm": 0.03, "frame_rate_hz": 20000.0},
    "notes": "test",
}
