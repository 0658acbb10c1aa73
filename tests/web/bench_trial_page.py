"""How fast a long trial's page becomes interactive, with and without decimation.

    python -m tests.web.bench_trial_page [--frames-hz 700000] [--repeats 3]

Records a synthetic drop at a high frame rate (~47,000 frames of 64 x 16 px),
uploads, processes (preset fast) and fits it through the API, then opens the
trial page in chromium: with the page's server-side decimation (at most 2000
samples per plot, the default) and, as the baseline in the same run, with
every sample (``?max_points=10000000``). Prints, per setting, the wall time
from navigation to the z/v/a plots drawn, to the v(z) plot with the fitted
curve, to the first frame shown and to the residuals (the fit's own samples,
which need the impact located again: cached after the first load), and the
server's CPU seconds (this process's ``time.process_time``; the server runs in
a thread of it) per page load.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import acquisition

from .conftest import chromium, serving

TRIAL = {"projectile": "steel_ball_2p54cm", "medium": "glass_beads", "free_fall_cm": 20.0,
         "camera": {"cm_per_px": 0.0035}}


def _wait(client, job: dict) -> None:
    while True:
        status = client.get(f"/api/v1/jobs/{job['job_id']}").json()
        if status["status"] == "succeeded":
            return
        if status["status"] == "failed":
            raise RuntimeError(status["error"])
        time.sleep(0.2)


def _load(page, url: str) -> dict:
    """Seconds from navigation to each part of the page drawn, and the server's CPU seconds."""
    cpu = time.process_time()
    page.goto(url, wait_until="commit")
    times = {}
    for name, condition in (
            ("plots", "document.querySelector('#plot-a canvas') !== null"),
            ("model", "document.querySelector('#plot-vz[data-ready] canvas') !== null"),
            ("frame", "document.getElementById('frame-image').naturalWidth > 0"),
            ("residuals", "document.querySelector('#plot-vz[data-ready=true]') !== null")):
        try:
            page.wait_for_function(condition, timeout=300_000, polling=20)
        except Exception:
            print(f"timed out waiting for {name}; page messages: {page.inner_text('#messages')!r}")
            raise
        times[name] = page.evaluate("performance.now()") / 1e3
    page.wait_for_load_state("networkidle")
    times["cpu"] = time.process_time() - cpu
    return times


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames-hz", type=float, default=700000.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        recording = acquisition.synthetic_recording(
            TRIAL["projectile"], TRIAL["medium"], free_fall_cm=20.0, rows=64, cols=16,
            frame_rate_hz=args.frames_hz, seed=3)
        path = Path(tmp) / "long.h5"
        recording.save(path)
        n_frames = recording.frames.shape[0]
        with serving(Path(tmp) / "data", max_upload_bytes=2 * 1024**3) as server, \
                server.api() as client:
            trial_id = client.post("/api/v1/trials", json=TRIAL).json()["trial_id"]
            response = client.put(f"/api/v1/trials/{trial_id}/recording",
                                  content=path.read_bytes(),
                                  headers={"Content-Type": "application/x-hdf5"})
            response.raise_for_status()
            _wait(client, client.post(f"/api/v1/trials/{trial_id}/tracks",
                                      json={"preset": "fast"}).json())
            _wait(client, client.post(f"/api/v1/trials/{trial_id}/fits", json={}).json())
            rows = []
            with chromium() as browser:
                for label, query in (("decimated (2000 per plot)", ""),
                                     ("baseline: every sample", "?max_points=10000000")):
                    runs = []
                    for _ in range(args.repeats):
                        context = browser.new_context(viewport={"width": 1280, "height": 900})
                        runs.append(_load(context.new_page(),
                                          f"{server.url}/trials/{trial_id}{query}"))
                        context.close()
                    for name, picked in (("first load", runs[:1]), ("later loads", runs[1:])):
                        if picked:
                            rows.append((f"{label}, {name}", {
                                key: statistics.median(run[key] for run in picked)
                                for key in picked[0]}))
    print(f"trial page of a {n_frames}-frame trial (seconds from navigation; later loads: "
          f"median of {args.repeats - 1}; the v(z) samples are cached after the first)")
    print(f"{'setting':46s} {'z,v,a plots':>11s} {'v(z) curve':>10s} {'1st frame':>9s} "
          f"{'residuals':>9s} {'server CPU s':>12s}")
    for label, row in rows:
        print(f"{label:46s} {row['plots']:11.3f} {row['model']:10.3f} {row['frame']:9.3f} "
              f"{row['residuals']:9.3f} {row['cpu']:12.3f}")


if __name__ == "__main__":
    main()
