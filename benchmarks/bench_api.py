"""HTTP service throughput and latency against a live ``impactlab serve`` (loopback only).

Starts ``impactlab serve`` on 127.0.0.1 with a temporary data directory (open
mode), then for predictions and trial reads with 1 and 16 concurrent clients
(threads, one httpx.Client each) measures requests/s and p50/p99 latency.
Bounded: at most ``--requests`` requests and ``--max-seconds`` per cell.

    python benchmarks/bench_api.py [--requests 400] [--max-seconds 10]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

PREDICTION = {"mass_g": 66.9, "k_g_s2": 1.0e5, "d1_cm": 5.0, "v0_cm_s": 300.0, "n_points": 100}
TRIAL = {"projectile": "steel_ball_2p54cm", "medium": "glass_beads", "free_fall_cm": 10.0,
         "camera": {"cm_per_px": 0.0035}}


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def start_server(data_dir: Path, port: int) -> subprocess.Popen:
    command = [sys.executable, "-m", "api", "serve", "--host", "127.0.0.1", "--port", str(port),
               "--data-dir", str(data_dir), "--open", "--log-level", "warning"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               cwd=Path(__file__).resolve().parents[1])
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1).status_code == 200:
                return process
        except httpx.HTTPError:
            time.sleep(0.1)
    process.kill()
    raise RuntimeError("impactlab serve did not come up within 30 s")


def run_cell(base: str, request, clients: int, n_requests: int, max_seconds: float):
    latencies: list[float] = []
    lock = threading.Lock()
    counter = iter(range(n_requests))
    deadline = time.monotonic() + max_seconds
    errors = []

    def worker():
        with httpx.Client(base_url=base, timeout=30) as http:
            while time.monotonic() < deadline:
                with lock:
                    if next(counter, None) is None:
                        return
                start = time.perf_counter()
                response = request(http)
                elapsed = time.perf_counter() - start
                with lock:
                    latencies.append(elapsed)
                    if response.status_code >= 400:
                        errors.append(response.status_code)

    threads = [threading.Thread(target=worker) for _ in range(clients)]
    wall = time.perf_counter()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    wall = time.perf_counter() - wall
    lat_ms = np.asarray(latencies) * 1e3
    return len(latencies), len(latencies) / wall, np.percentile(lat_ms, 50), \
        np.percentile(lat_ms, 99), len(errors)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=400, help="Requests per cell (max).")
    parser.add_argument("--max-seconds", type=float, default=10.0, help="Seconds per cell (max).")
    args = parser.parse_args()
    data_dir = Path(tempfile.mkdtemp(prefix="impactlab-bench-"))
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    server = start_server(data_dir, port)
    try:
        trial_id = httpx.post(f"{base}/api/v1/trials", json=TRIAL).json()["trial_id"]
        cells = {
            "POST /predictions/parameters": lambda http: http.post(
                "/api/v1/predictions/parameters", json=PREDICTION),
            "GET /trials/{id}": lambda http: http.get(f"/api/v1/trials/{trial_id}"),
        }
        print(f"impactlab serve on {base}, {os.cpu_count()} CPUs, uvicorn 1 process")
        print(f"{'endpoint':32s} {'clients':>7s} {'requests':>8s} {'req/s':>8s} "
              f"{'p50 ms':>8s} {'p99 ms':>8s} {'errors':>6s}")
        for name, request in cells.items():
            request(httpx.Client(base_url=base))  # warm up
            for clients in (1, 16):
                n, rate, p50, p99, errors = run_cell(base, request, clients, args.requests,
                                                     args.max_seconds)
                print(f"{name:32s} {clients:7d} {n:8d} {rate:8.1f} {p50:8.2f} {p99:8.2f} "
                      f"{errors:6d}")
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=15)
        except subprocess.TimeoutExpired:
            server.kill()
        shutil.rmtree(data_dir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
