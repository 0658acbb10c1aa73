"""``impactlab serve`` over a real socket: keys, auth, streamed 413, open-mode warning."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from api.cli import main
from tests.api.support import TRIAL_BODY, free_port, serve_process, stop_process

ROOT = Path(__file__).resolve().parents[3]


pytestmark = pytest.mark.slow  # real server processes on loopback


def test_serve_with_keys(tmp_path, capsys):
    data_dir = tmp_path / "data"
    assert main(["keys", "--data-dir", str(data_dir), "create", "--scope", "write"]) == 0
    key = capsys.readouterr().out.strip()
    process, base = serve_process(data_dir)
    try:
        assert httpx.get(f"{base}/api/v1/health").json()["status"] == "ok"
        assert httpx.post(f"{base}/api/v1/trials", json=TRIAL_BODY).status_code == 401
        auth = {"Authorization": f"Bearer {key}"}
        created = httpx.post(f"{base}/api/v1/trials", json=TRIAL_BODY, headers=auth)
        assert created.status_code == 201
        trial_id = created.json()["trial_id"]

        def chunks():
            for _ in range(50):
                yield b"\0" * 10000

        response = httpx.put(f"{base}/api/v1/trials/{trial_id}/recording", content=chunks(),
                             headers={**auth, "Content-Type": "application/x-npy"},
                             params={"frame_interval_s": 0.001})
        assert response.status_code == 413
        assert response.json() == {"detail": "the upload exceeds the limit of 100000 bytes"}
        assert httpx.get(f"{base}/api/v1/trials/{trial_id}").json()["recording"] is None
    finally:
        err = stop_process(process)
    assert "OPEN MODE" not in err


def test_open_mode_is_loud(tmp_path):
    process, base = serve_process(tmp_path / "data", "--open")
    try:
        assert httpx.post(f"{base}/api/v1/trials", json=TRIAL_BODY).status_code == 201
    finally:
        err = stop_process(process)
    assert "OPEN MODE" in err and "WITHOUT an API key" in err


def test_a_second_server_on_one_data_dir_is_refused(tmp_path):
    data_dir = tmp_path / "data"
    process, base = serve_process(data_dir, "--open")
    try:
        second = subprocess.run(
            [sys.executable, "-m", "api", "serve", "--port", str(free_port()), "--data-dir",
             str(data_dir), "--log-level", "warning"],
            cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert second.returncode == 1
        assert (f"impactlab serve: another impactlab server is using {data_dir.resolve()} "
                f"(pid {process.pid}); stop it or choose another --data-dir") in second.stderr
        assert httpx.get(f"{base}/api/v1/health").status_code == 200
    finally:
        stop_process(process)


def test_slow_clients_do_not_hold_sockets(tmp_path):
    """Partial headers are cut off after --header-timeout; a bound host is trusted."""
    process, base = serve_process(tmp_path / "data", "--header-timeout", "0.5")
    port = int(base.rsplit(":", 1)[1])
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
            sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")  # never ends
            assert sock.recv(1024) == b""  # the server closed it
        with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
            sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            answer = b""
            while not answer.endswith(b"}"):  # the whole JSON answer
                answer += sock.recv(4096)
            assert answer.startswith(b"HTTP/1.1 200")
            sock.sendall(b"GET /api/v1/health HTTP/1.1\r\n")  # kept alive, then stalls
            assert sock.recv(1024) == b""
        rebound = httpx.get(f"{base}/api/v1/health", headers={"Host": "evil.example"})
        assert rebound.status_code == 400
    finally:
        stop_process(process)


def test_oversized_headers_are_refused_and_the_server_goes_on(tmp_path):
    """Headers past 64 KiB (sent slowly enough to beat no deadline) get 431 and a close."""
    process, base = serve_process(tmp_path / "data")
    port = int(base.rsplit(":", 1)[1])
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
            sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            filler = b"X-Filler: " + b"a" * 4000 + b"\r\n"
            answer = b""
            try:
                for _ in range(40):  # 160 KB of headers, never ended
                    sock.sendall(filler)
            except BrokenPipeError:
                pass  # the server ended its side while we were still sending
            while chunk := sock.recv(4096):
                answer += chunk
        assert answer.startswith(b"HTTP/1.1 431 ")
        assert b"exceed 65536 bytes" in answer
        ordinary = httpx.get(f"{base}/api/v1/health", headers={"X-Filler": "a" * 30000})
        assert ordinary.status_code == 200  # large but within the bound
        # a pipelined request's headers count as well: one answered request, then a refusal
        with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
            sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
                         b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            answer = b""
            try:
                for _ in range(40):
                    sock.sendall(filler)
            except BrokenPipeError:
                pass
            while chunk := sock.recv(4096):
                answer += chunk
        assert answer.startswith(b"HTTP/1.1 200 ")
        assert b"HTTP/1.1 431 " in answer
    finally:
        stop_process(process)


def test_serve_answers_the_pages_and_offline_docs(tmp_path):
    """``impactlab serve`` is the whole site: pages at /, /docs without a CDN."""
    process, base = serve_process(tmp_path / "data")
    try:
        landing = httpx.get(f"{base}/", timeout=10)
        docs = httpx.get(f"{base}/docs", timeout=10)
    finally:
        stop_process(process)
    assert landing.status_code == 200 and "text/html" in landing.headers["content-type"]
    assert "/trials" in landing.text
    assert docs.status_code == 200
    assert "cdn." not in docs.text and "/static/" in docs.text
