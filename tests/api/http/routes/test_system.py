"""/health tells the truth (a real write probe, free space); materials; error docs."""

from __future__ import annotations

import errno
import os
import shutil
from collections import namedtuple

import pytest

from api import software_version
from api.http.routes import system

Usage = namedtuple("Usage", "total used free")


@pytest.fixture(autouse=True)
def fresh_probe():
    """Each test probes afresh (the probe's answer is reused for HEALTH_PROBE_TTL_S)."""
    system._probes.clear()
    yield
    system._probes.clear()


def test_health_ok(client, store):
    response = client.get("/api/v1/health")
    assert response.status_code == 200
    body = response.json()
    free = body["free_bytes"]
    assert body == {"status": "ok", "version": software_version(), "time": body["time"],
                    "data_dir_writable": True, "free_bytes": free,
                    "min_free_bytes": system.HEALTH_MIN_FREE_BYTES, "reasons": []}
    assert free == pytest.approx(shutil.disk_usage(store.data_dir).free, rel=0.1)
    assert not [p for p in os.listdir(store.data_dir) if p.startswith(".health-probe")]


def test_health_degraded_when_free_space_is_under_the_threshold(client, monkeypatch):
    monkeypatch.setattr(system.shutil, "disk_usage", lambda path: Usage(10**9, 10**9 - 1048576,
                                                                        1048576))
    body = client.get("/api/v1/health").json()
    assert body["status"] == "degraded"
    assert body["data_dir_writable"] is True
    assert body["free_bytes"] == 1048576
    assert body["reasons"] == [
        f"free space 1048576 bytes (1.0 MiB) is under the threshold of "
        f"{system.HEALTH_MIN_FREE_BYTES} bytes (256 MiB)"]


def test_health_degraded_when_a_write_fails(client, monkeypatch, store):
    real_write = os.write

    def no_space(fd, data):
        if os.path.basename(os.readlink(f"/proc/self/fd/{fd}")).startswith(".health-probe"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(system.os, "write", no_space)
    body = client.get("/api/v1/health").json()
    assert body["status"] == "degraded"
    assert body["data_dir_writable"] is False
    assert body["reasons"] == [
        "the data directory does not take a write (ENOSPC: No space left on device)"]
    assert not [p for p in os.listdir(store.data_dir) if p.startswith(".health-probe")]


def test_probe_answer_is_reused_within_its_ttl(client, monkeypatch):
    monkeypatch.setattr(system, "HEALTH_PROBE_TTL_S", 1e9)
    calls = []
    real = system._write_probe
    monkeypatch.setattr(system, "_write_probe", lambda path: calls.append(path) or real(path))
    for _ in range(3):
        assert client.get("/api/v1/health").json()["status"] == "ok"
    assert len(calls) == 1


@pytest.mark.parametrize("code, words", [(408, "time"), (429, "Retry-After"),
                                          (507, "disk")])
def test_error_descriptions_of_new_statuses(code, words):
    from api.http._responses import errors
    entry = errors(code)[code]
    assert words in entry["description"]
