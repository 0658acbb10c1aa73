"""Two servers, one data directory: the second is refused with the first one's pid, and
recovery keeps what a live writer may be filling."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from api import Settings
from api.core._errors import DataDirBusy
from api.store._lock import acquire_server_lock, holds_server_lock, release_server_lock
from api.store._recovery import ORPHAN_GRACE_S, recover_store
from tests.api.support import TRIAL_BODY, make_client

ROOT = Path(__file__).resolve().parents[3]
HOLDER = textwrap.dedent("""
    import sys, time
    from api.store._lock import acquire_server_lock
    acquire_server_lock(sys.argv[1])
    print("locked", flush=True)
    sys.stdin.read()
""")


@pytest.fixture
def other_server(store_path):
    """Another process holding the data directory's lock."""
    process = subprocess.Popen([sys.executable, "-c", HOLDER, str(store_path)], cwd=ROOT,
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == "locked"
    yield process
    process.stdin.close()
    process.wait(timeout=30)


def test_a_second_server_is_refused(other_server, store_path, auth):
    with pytest.raises(DataDirBusy) as refused:
        acquire_server_lock(store_path)
    assert str(refused.value) == (
        f"another impactlab server is using {store_path.resolve()} (pid {other_server.pid}); "
        "stop it or choose another --data-dir")
    assert refused.value.pid == other_server.pid
    settings = Settings(data_dir=store_path, job_executor="thread")
    with make_client(settings) as client:
        response = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth)
        assert response.status_code == 503
        assert response.json() == {"detail": "another impactlab server is using this data "
                                             "directory"}
        assert str(other_server.pid) not in response.text


def test_the_lock_is_shared_within_a_process_and_dropped_by_the_last(store_path):
    assert not holds_server_lock(store_path)
    acquire_server_lock(store_path)
    acquire_server_lock(store_path)
    release_server_lock(store_path)
    assert holds_server_lock(store_path)
    assert (store_path / "server.lock").read_text() == f"{os.getpid()}\n"
    release_server_lock(store_path)
    assert not holds_server_lock(store_path)
    probe = subprocess.run([sys.executable, "-c", "import sys; from api.store._lock import "
                            "acquire_server_lock as a; a(sys.argv[1]); print('ok')",
                            str(store_path)], cwd=ROOT, capture_output=True, text=True)
    assert probe.stdout.strip() == "ok", probe.stderr


def test_the_app_takes_the_lock_and_gives_it_back(settings, store_path, auth):
    with make_client(settings) as client:
        assert client.get("/api/v1/trials").status_code == 200
        assert holds_server_lock(store_path)
    assert not holds_server_lock(store_path)


def test_recovery_keeps_a_young_orphan_directory(store):
    """A command-line writer made the directory and has not yet indexed it."""
    young = store.trials_dir / "0123456789abcdef"
    young.mkdir()
    old = store.trials_dir / "fedcba9876543210"
    old.mkdir()
    os.utime(old, (0, 0))
    actions = recover_store(store, orphan_grace_s=ORPHAN_GRACE_S)
    assert sorted(actions) == ["kept young orphan directory 0123456789abcdef",
                               "removed orphan directory fedcba9876543210"]
    assert young.is_dir() and not old.exists()
