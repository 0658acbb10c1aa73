"""A server killed with SIGKILL in the middle of a job: its worker process exits too and
never rewrites the job; the next server fails it as interrupted."""

from __future__ import annotations

import signal
import sqlite3
import sys
import time
from pathlib import Path

import httpx
import pytest

from api.jobs import INTERRUPTED
from tests.api.support import TRIAL_BODY
from tests.api.support import serve_process, stop_process

pytestmark = [pytest.mark.skipif(not sys.platform.startswith("linux"),
                                 reason="reads /proc for the server's child processes"),
              pytest.mark.slow]  # a real server killed mid-job


def children(pid: int) -> set[int]:
    found = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        found |= {int(c) for c in (task / "children").read_text().split()}
    return found


def alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


def job_status(data_dir: Path, job_id: str) -> str:
    with sqlite3.connect(data_dir / "index.sqlite") as conn:
        return conn.execute("SELECT status FROM jobs WHERE job_id = ?", (job_id,)).fetchone()[0]


def test_workers_die_with_a_killed_server(tmp_path):
    data_dir = tmp_path / "data"
    process, base = serve_process(data_dir, "--open", "--workers", "1")
    try:
        trial_id = httpx.post(f"{base}/api/v1/trials", json=TRIAL_BODY).json()["trial_id"]
        job = httpx.post(f"{base}/api/v1/trials/{trial_id}/acquisitions", timeout=60,
                         json={"n_frames": 20000, "rows": 256, "cols": 32}).json()
        deadline = time.monotonic() + 120
        while httpx.get(f"{base}/api/v1/jobs/{job['job_id']}").json()["status"] == "queued":
            assert time.monotonic() < deadline, "the job never started"
            time.sleep(0.05)
        workers = children(process.pid)
        assert workers
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    except BaseException:
        process.kill()
        raise
    finally:
        process.stderr.close()
    deadline = time.monotonic() + 30
    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(pid) for pid in workers), "a worker outlived its server"
    assert job_status(data_dir, job["job_id"]) == "running"  # nobody finished it

    process, base = serve_process(data_dir, "--open")
    try:
        after = httpx.get(f"{base}/api/v1/jobs/{job['job_id']}").json()
        assert (after["status"], after["error"]) == ("failed", INTERRUPTED)
        assert httpx.get(f"{base}/api/v1/trials/{trial_id}").json()["recording"] is None
    finally:
        stop_process(process)
