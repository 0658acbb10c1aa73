"""Builders shared by the api tests (imported by test modules; fixtures live in conftest.py)."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
from fastapi.testclient import TestClient

import acquisition
from api import Settings, create_app, get_settings
from api import cli as _cli

STEEL = "steel_ball_2p54cm"
BEADS = "glass_beads"

TRIAL_BODY = {
    "projectile": STEEL,
    "medium": BEADS,
    "free_fall_cm": 5.0,
    "camera": {"cm_per_px": 0.0035, "stripe_pitch_cm": 0.03, "frame_rate_hz": 20000.0},
    "notes": "test",
}


def make_client(settings: Settings) -> TestClient:
    """A TestClient over ``create_app()`` with ``get_settings`` overridden."""
    app = create_app()
    app.dependency_overrides[get_settings] = lambda: settings
    return TestClient(app)


def tiny_recording(n_frames: int = 6, rows: int = 12, cols: int = 5, seed: int = 0):
    """A few random uint16 frames as an acquisition.Recording."""
    frames = np.random.default_rng(seed).integers(0, 4096, (n_frames, rows, cols), dtype=np.uint16)
    return acquisition.Recording(frames, np.arange(n_frames) * 1e-3, np.arange(n_frames),
                                 {"source": "test", "cm_per_px": 0.01, "frame_rate_hz": 1000.0})


def drop_recording(free_fall_cm: float = 5.0, seed: int = 1):
    """A small physics-true synthetic drop (steel ball into glass beads)."""
    return acquisition.synthetic_recording(STEEL, BEADS, free_fall_cm=free_fall_cm, rows=64,
                                           cols=16, frame_rate_hz=20000.0, seed=seed)


def build_quick_campaign(base: Path) -> tuple[Path, dict]:
    """Run ``impactlab demo --quick --json`` into ``base/quick-demo`` once; (dir, its JSON).

    Once per test session (per xdist worker), into the session's base temp
    directory; the ``quick_campaign`` fixture hands each test its own copy.
    """
    target = base / "quick-demo"
    done = base / "quick-demo.json"
    if not done.is_file():
        if target.exists():
            shutil.rmtree(target)
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            code = _cli.main(["demo", "--quick", "--json", "--no-progress", "--workers", "1",
                              "--data-dir", str(target)])
        assert code == 0, out.getvalue()
        done.write_text(out.getvalue(), encoding="utf-8")
    return target, json.loads(done.read_text(encoding="utf-8"))


ROOT = Path(__file__).resolve().parents[2]
"""The repository's root (where ``python -m api`` runs from)."""


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def serve_process(data_dir: Path, *extra: str):
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "api", "serve", "--port", str(port), "--data-dir", str(data_dir),
         "--max-upload-bytes", "100000", "--log-level", "warning", *extra],
        cwd=ROOT, stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            httpx.get(f"{base}/api/v1/health", timeout=1)
            return process, base
        except httpx.HTTPError:
            time.sleep(0.1)
    process.kill()
    raise AssertionError(process.stderr.read())


def stop_process(process) -> str:
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=30)
    return err


def wait_job(client, job_id: str, timeout_s: float = 120.0) -> dict:
    """Poll a job until it has ended (or ``timeout_s`` passed); its last state."""
    deadline = time.monotonic() + timeout_s
    while True:
        job = client.get(f"/api/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed") or time.monotonic() > deadline:
            return job
        time.sleep(0.05)
