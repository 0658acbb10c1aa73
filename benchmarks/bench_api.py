"""HTTP service throughput and latency against a live ``impactlab serve`` (loopback only),
beside a trivial FastAPI app measured in the same run (the ceiling).

Starts ``impactlab serve`` on 127.0.0.1 over a temporary data directory (open
mode, 50 trials, one with a track) and, on another port with the same uvicorn
options, a trivial app with one async and one sync endpoint. Each endpoint is
driven by ``--clients`` concurrent clients (threads, one httpx.Client each)
for at most ``--seconds`` (and ``--requests``); the table gives requests/s,
p50/p99 latency, the server's CPU time per request (its user + system time
from /proc, so the rate per server CPU-second is robust to the machine's
load) and the rate as a fraction of the async ceiling.

    python benchmarks/bench_api.py [--clients 16] [--seconds 5] [--requests 20000]

Answers that are functions of stored state are kept by the server
(api/http/_memo.py: tracks by trial, version, fits and query; each listed
trial by its index row): "GET .../tracks/1" repeats one answer, "(uncached)"
asks for a new ``max_points`` each time (the same whole track, a new key),
so every request reads the HDF5 file, flags and encodes.

Predictions are measured twice: the same parameters every time (the
pipeline keeps the last 1024 parameter sets' trajectories) and distinct
parameters per request (v0 varies: every request computes). Before the HTTP
table, an in-process table compares the prediction's parts with what they
replaced, in the same run: the trajectory by the ODE (``time_to_stop`` +
``impact_trajectory``), by Eq. 2 with Gauss-Legendre panels for t(depth)
(``stop_trajectory`` before the Chebyshev clock) and by Eq. 2 with the
clock (``stop_trajectory`` now); the stop time alone by the 64 + 128-node
Gauss-Legendre rules against the clock; and ``json_safe`` element by element
against whole arrays. The client's own CPU per request is printed too: the
clients are threads of this process, so on a busy machine the rates are
bounded by them as much as by the server (the ceiling shows that bound).

Job submissions (POST .../fits) queue real jobs: the server runs with a
large queue limit and its default one job worker, which claims and runs them meanwhile
(the bench trial's fits end at once: "no projectile", the case with the most
job-table writes per second). "jobs CPU ms/req" is the job worker processes'
CPU per request (the server's live children, from /proc): on 2 cores it is
taken from the same CPUs as the server's and the clients'.
"""

from __future__ import annotations

import argparse
import itertools
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PREDICTION = {"mass_g": 66.9, "k_g_s2": 1.0e5, "d1_cm": 5.0, "v0_cm_s": 300.0, "n_points": 100}
TRIAL = {"projectile": "steel_ball_2p54cm", "medium": "glass_beads", "free_fall_cm": 10.0,
         "camera": {"cm_per_px": 0.0035}}
CEILING_APP = textwrap.dedent("""
    import sys, uvicorn
    from fastapi import FastAPI
    app = FastAPI()

    @app.get("/async")
    async def ping_async():
        return {"status": "ok"}

    @app.get("/sync")
    def ping_sync():
        return {"status": "ok"}

    uvicorn.run(app, host="127.0.0.1", port=int(sys.argv[1]), log_level="warning",
                timeout_keep_alive=5)
""")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_up(url: str, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(url, timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.1)
    process.kill()
    raise RuntimeError(f"{url} did not come up within 60 s")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its finished children [s] (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = sum(int(value) for value in fields[11:13])  # utime, stime
    return ticks / os.sysconf("SC_CLK_TCK")


def children_cpu_seconds(pid: int) -> float:
    """User + system CPU time of the live child processes of ``pid`` (the job workers) [s]."""
    total = 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        if int(fields[1]) == pid:  # ppid
            total += sum(int(value) for value in fields[11:13])
    return total / os.sysconf("SC_CLK_TCK")


def run_cell(base: str, request, clients: int, n_requests: int, seconds: float, pid: int):
    """Drive ``request`` from ``clients`` threads; return the cell's measurements."""
    latencies: list[float] = []
    statuses: dict[int, int] = {}
    lock = threading.Lock()
    counter = iter(range(n_requests))
    # the clients (and their connections' setup) are made before the clock starts
    sessions = [httpx.Client(base_url=base, timeout=60) for _ in range(clients)]
    start = threading.Barrier(clients + 1)
    deadline = [0.0]

    def worker(http):
        start.wait()
        with http:
            while time.monotonic() < deadline[0]:
                with lock:
                    if next(counter, None) is None:
                        return
                began = time.perf_counter()
                response = request(http)
                elapsed = time.perf_counter() - began
                with lock:
                    latencies.append(elapsed)
                    statuses[response.status_code] = statuses.get(response.status_code, 0) + 1

    threads = [threading.Thread(target=worker, args=(http,)) for http in sessions]
    for thread in threads:
        thread.start()
    cpu0, client0, wall = cpu_seconds(pid), time.process_time(), time.perf_counter()
    workers0 = children_cpu_seconds(pid)
    deadline[0] = time.monotonic() + seconds
    start.wait()
    for thread in threads:
        thread.join()
    wall = time.perf_counter() - wall
    server_cpu, client_cpu = cpu_seconds(pid) - cpu0, time.process_time() - client0
    workers_cpu = children_cpu_seconds(pid) - workers0
    lat_ms = np.asarray(latencies) * 1e3
    n = len(latencies)
    return {"n": n, "rate": n / wall, "p50": np.percentile(lat_ms, 50),
            "p99": np.percentile(lat_ms, 99), "cpu_ms": 1e3 * server_cpu / max(n, 1),
            "client_cpu_ms": 1e3 * client_cpu / max(n, 1),
            "workers_cpu_ms": 1e3 * workers_cpu / max(n, 1),
            "errors": sum(c for s, c in statuses.items() if s >= 400),
            "statuses": statuses}


def _json_safe_elementwise(value):
    """The old json_safe on arrays: tolist, then every element through the rule."""
    if isinstance(value, dict):
        return {str(k): _json_safe_elementwise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe_elementwise(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe_elementwise(value.tolist())
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    return value


def inprocess_table(repeats: int = 200) -> None:
    """Per-call CPU of the prediction's parts, the old way beside the new (same run)."""
    import fitting
    from fitting import _trajectory
    from fitting._trajectory import stop_trajectory

    law = {"m": PREDICTION["mass_g"], "k": PREDICTION["k_g_s2"], "d1": PREDICTION["d1_cm"]}
    v0, n = PREDICTION["v0_cm_s"], PREDICTION["n_points"]

    def ode():
        t_stop = float(fitting.time_to_stop(v0, **law))
        return fitting.impact_trajectory(np.linspace(0.0, t_stop, n), v0, **law)

    def without_clock(call):
        def run():
            clock, _trajectory._stop_clock = _trajectory._stop_clock, lambda *args: None
            try:
                return call()
            finally:
                _trajectory._stop_clock = clock
        return run

    arrays = {name: np.random.default_rng(0).random(n) for name in ("t_s", "depth_cm", "speed")}
    rows = [("trajectory: ODE (time_to_stop + impact_trajectory)", ode),
            ("trajectory: Eq. 2 + Gauss-Legendre panels (before)",
             without_clock(lambda: stop_trajectory(v0, **law, n_points=n))),
            ("trajectory: Eq. 2 + Chebyshev clock (now)",
             lambda: stop_trajectory(v0, **law, n_points=n)),
            ("stop time: Gauss-Legendre 64 + 128 nodes (before)",
             without_clock(lambda: fitting.time_to_stop(v0, **law))),
            ("stop time: Chebyshev clock, 32 + 64 points (now)",
             lambda: fitting.time_to_stop(v0, **law)),
            ("json_safe: element by element (3 x 100 floats)",
             lambda: _json_safe_elementwise(arrays)),
            ("json_safe: whole arrays (3 x 100 floats)", lambda: fitting.json_safe(arrays))]
    print(f"{'in-process part':52s} {'CPU ms/call':>11s} {'wall ms/call':>12s}")
    for name, call in rows:
        call()
        cpu, wall = time.process_time(), time.perf_counter()
        for _ in range(repeats):
            call()
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        print(f"{name:52s} {1e3 * cpu / repeats:11.3f} {1e3 * wall / repeats:12.3f}")
    print()


def seed_store(data_dir: Path, n_trials: int) -> tuple[list[str], str]:
    """Trials made through the store (before the server starts); the first has a track."""
    from api.store import TrialStore

    store = TrialStore(data_dir)
    ids = [store.create_trial({**TRIAL, "notes": f"bench {i}"}) for i in range(n_trials)]
    t_s = np.arange(200) * 5e-5
    store.add_track(ids[0], {"t_s": t_s, "z_cm": -300.0 * t_s, "v_cm_s": np.full(200, -300.0)},
                    {})
    return ids, ids[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=16, help="Concurrent clients.")
    parser.add_argument("--seconds", type=float, default=5.0, help="Seconds per cell (max).")
    parser.add_argument("--requests", type=int, default=20000, help="Requests per cell (max).")
    parser.add_argument("--only", default=None, help="Only endpoints containing this text.")
    args = parser.parse_args()
    inprocess_table()
    data_dir = Path(tempfile.mkdtemp(prefix="impactlab-bench-"))
    ids, tracked = seed_store(data_dir, 50)
    port, ceiling_port = free_port(), free_port()
    base, ceiling_base = f"http://127.0.0.1:{port}", f"http://127.0.0.1:{ceiling_port}"
    env = {**os.environ, "IMPACTLAB_MAX_QUEUED_JOBS": "100000000",
           "IMPACTLAB_MAX_QUEUED_JOBS_PER_KEY": "100000000"}
    server = subprocess.Popen(
        [sys.executable, "-m", "api", "serve", "--port", str(port), "--data-dir", str(data_dir),
         "--open", "--workers", "1", "--log-level", "warning"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT, env=env)
    ceiling = subprocess.Popen([sys.executable, "-c", CEILING_APP, str(ceiling_port)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    try:
        wait_up(f"{base}/api/v1/health", server)
        wait_up(f"{ceiling_base}/async", ceiling)
        distinct_v0 = itertools.count(200.0, 1e-3)  # a new parameter set per request
        distinct_points = itertools.count(200)  # a new key, the same whole track, per request
        job_id = httpx.post(f"{base}/api/v1/trials/{tracked}/fits", json={}).json()["job_id"]
        cells = [
            ("ceiling: trivial async GET", ceiling_base, ceiling.pid,
             lambda http: http.get("/async")),
            ("ceiling: trivial sync GET", ceiling_base, ceiling.pid,
             lambda http: http.get("/sync")),
            ("GET /health", base, server.pid, lambda http: http.get("/api/v1/health")),
            ("GET /materials", base, server.pid, lambda http: http.get("/api/v1/materials")),
            ("GET /trials (50 trials)", base, server.pid,
             lambda http: http.get("/api/v1/trials")),
            ("GET /trials/{id}", base, server.pid,
             lambda http: http.get(f"/api/v1/trials/{ids[7]}")),
            ("GET /trials/{id}/tracks/1", base, server.pid,
             lambda http: http.get(f"/api/v1/trials/{tracked}/tracks/1")),
            ("GET .../tracks/1 (uncached)", base, server.pid,
             lambda http: http.get(f"/api/v1/trials/{tracked}/tracks/1",
                                   params={"max_points": next(distinct_points)})),
            ("GET /jobs/{id}", base, server.pid, lambda http: http.get(f"/api/v1/jobs/{job_id}")),
            ("POST /predictions/parameters", base, server.pid,
             lambda http: http.post("/api/v1/predictions/parameters", json=PREDICTION)),
            ("POST /predictions/parameters (distinct)", base, server.pid,
             lambda http: http.post("/api/v1/predictions/parameters",
                                    json={**PREDICTION, "v0_cm_s": next(distinct_v0)})),
            ("POST /predictions/parameters (depth)", base, server.pid,
             lambda http: http.post("/api/v1/predictions/parameters",
                                    json={**PREDICTION, "n_points": 2})),
            ("POST /trials/{id}/fits (submit)", base, server.pid,
             lambda http: http.post(f"/api/v1/trials/{tracked}/fits", json={})),
        ]
        if args.only:
            cells = [cell for cell in cells if "ceiling" in cell[0] or args.only in cell[0]]
        # the async ceiling again at the end: the machine's load drifts during a run, and
        # the ratios are taken against the better of the two (the stricter comparison)
        cells.append(("ceiling: trivial async GET (again)", ceiling_base, ceiling.pid,
                      lambda http: http.get("/async")))
        print(f"impactlab serve on {base}, {os.cpu_count()} CPUs, uvicorn 1 process, "
              f"{args.clients} clients, <= {args.seconds:g} s per cell, load average "
              f"{os.getloadavg()[0]:.1f} at the start")
        measured = []
        for name, url, pid, request in cells:
            with httpx.Client(base_url=url) as warm:
                request(warm)
            measured.append((name, run_cell(url, request, args.clients, args.requests,
                                            args.seconds, pid)))
        ceiling_rate = max(cell["rate"] for name, cell in measured
                           if name.startswith("ceiling: trivial async"))
        print(f"load average {os.getloadavg()[0]:.1f} at the end; 'vs async' is the share of "
              f"the better async ceiling ({ceiling_rate:.1f} req/s)")
        print(f"{'endpoint':38s} {'requests':>8s} {'req/s':>8s} {'p50 ms':>8s} {'p99 ms':>8s} "
              f"{'srv CPU ms/req':>14s} {'req/srv-CPU-s':>13s} {'cli CPU ms/req':>14s} "
              f"{'jobs CPU ms/req':>15s} {'vs async':>8s} {'errors':>6s}")
        for name, cell in measured:
            per_cpu = 1e3 / cell["cpu_ms"] if cell["cpu_ms"] > 0 else float("inf")
            print(f"{name:38s} {cell['n']:8d} {cell['rate']:8.1f} {cell['p50']:8.2f} "
                  f"{cell['p99']:8.2f} {cell['cpu_ms']:14.3f} {per_cpu:13.0f} "
                  f"{cell['client_cpu_ms']:14.3f} {cell['workers_cpu_ms']:15.3f} "
                  f"{cell['rate'] / ceiling_rate:8.2f} "
                  f"{cell['errors']:6d}")
            if cell["errors"]:
                print(f"{'':38s} statuses {cell['statuses']}")
    finally:
        for process in (server, ceiling):
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
        shutil.rmtree(data_dir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
