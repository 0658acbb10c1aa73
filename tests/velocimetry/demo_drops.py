"""The demo's 64x16 px drops (acquisition's synthetic camera at the demo's settings), tracked with
their stated error model: shared by the tests that check z_err and the error model against the
truth."""

from __future__ import annotations

import warnings

import numpy as np

import acquisition
import fitting
from velocimetry import track

DEMO_OPTIONS = {"rows": 64, "cols": 16, "rod_width_px": 8.0, "frame_rate_hz": 20_000.0}


def track_demo_drop(projectile: str, free_fall_cm: float, seed: int, **settings):
    """(recording, Track) of a seeded drop into glass beads at the scaling laws' k and d1, as the
    demo records it, tracked with ``state_error_model=True`` and ``settings``."""
    k, d1 = fitting.predict_drag(projectile, "glass_beads")
    rec = acquisition.synthetic_recording(projectile, "glass_beads", free_fall_cm=free_fall_cm, seed=seed,
                                          k=float(k), d1=float(d1), **DEMO_OPTIONS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = track(rec.frames, timestamps_s=np.asarray(rec.timestamps_s), cm_per_px=rec.meta["cm_per_px"],
                       state_error_model=True, **settings)
    return rec, result
