"""Regenerate tests/fitting/data/force_law_reference.json (50-digit mpmath values).

Run from the repository root:  python tests/fitting/make_reference.py

The table holds, for every case, the final depth (paper Eq. 3, or its
limits) and the speeds (Eq. 2) at 0, 0.1, 0.5, 0.9 and 0.99 of that depth,
evaluated by ``tests/fitting/reference.py`` at 50 significant digits and
rounded once to float64 (stored as ``repr`` strings, so ``inf`` round-trips
and every float is exact). The tests read the file instead of recomputing
it (a minute of mpmath per run). Cases:

* "grid": every extreme of issue 3 (speeds 0 ... 1e8 cm/s, k 0 ... 1e9,
  d1 1e-4 ... inf, f0 0, m g, 1.5 m g);
* "materials": the scaling laws' k, d1 for every projectile and medium;
* "branch": Lambert-W arguments within 1e-3 ... 1e-16 of -1/e;
* "extremes": test_extremes.EXTREMES (depth only).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fitting import MEDIA, PROJECTILES, predict_drag  # noqa: E402  (after the path for scripts)
from tests.fitting.reference import DPS, reference_depth, reference_speed  # noqa: E402

PATH = Path(__file__).resolve().parent / "data" / "force_law_reference.json"
FRACTIONS = (0.0, 0.1, 0.5, 0.9, 0.99)
EXTREMES_BASE = dict(m=60.0, k=5e5, d1=4.0, v0=150.0, g=980.0, f0=0.0)
EXTREMES = [dict(k=1e-300), dict(k=0.0), dict(d1=1e-300), dict(d1=1e300), dict(m=1e-300), dict(m=1e300),
            dict(v0=1e150), dict(g=1e-300), dict(v0=1e150, d1=1e-300), dict(m=1e-300, d1=1e300),
            dict(k=1e-300, d1=1e-300), dict(k=1e300), dict(k=1e300, d1=1e-300), dict(v0=1e-300),
            dict(v0=1e-300, d1=1e-300), dict(v0=1e-200, k=1e-290, g=-1.0), dict(v0=1e150, f0=120.0 * 980)]
"""Extreme-but-valid inputs of tests/fitting/test_extremes.py (each over EXTREMES_BASE)."""


def grid_cases():
    """(v0, m, k, d1, f0) covering every extreme of issue 3."""
    cases = []
    for v0 in (0.0, 1e-8, 1e-3, 1.0, 50.0, 400.0, 1e4, 1e8):
        for m, k in ((1.0, 1e5), (50.0, 4e5), (0.3, 1e2), (500.0, 1e9), (1.0, 1e-8), (1.0, 0.0)):
            for d1 in (1e-4, 0.01, 1.0, 5.0, 100.0, 1e3, 1e6, 1e10, math.inf):
                for f0 in (0.0, m * 980.0, 1.5 * m * 980.0):
                    cases.append((v0, m, k, d1, f0))
    return cases


def material_cases():
    cases = []
    for projectile in PROJECTILES.values():
        for medium in MEDIA.values():
            k, d1 = predict_drag(projectile, medium)
            for v0 in (0.0, 1e-8, 10.0, 100.0, 250.0, 400.0):
                cases.append((v0, projectile.mass_g, k, d1, 0.0))
    return cases


def branch_point_cases():
    """Lambert-W argument within 1e-3 ... 1e-16 of -1/e: slow, dense, weak gravity."""
    cases = []
    for v0 in (0.0, 1e-8, 1e-5, 1e-2):
        for d1 in (1e2, 1e4, 1e6):
            cases.append((v0, 100.0, 1e6, d1, 0.0))
    return cases


def extreme_params(extra: dict) -> dict:
    """The force-law parameters of one EXTREMES entry (d1 > 1e100 evaluated as inf: the
    50-digit Lambert W is at its branch point there and the harmonic limit is exact)."""
    params = {**EXTREMES_BASE, **extra}
    if params["d1"] > 1e100:
        params["d1"] = math.inf
    return params


COLUMNS = ["v0", "m", "k", "d1", "g", "f0", "depth"] + [f"speed_at_{f:g}" for f in FRACTIONS]
"""One row per case: parameters, depth [cm], then the speeds [cm/s] at ``fraction * depth``
(empty when the depth is 0 or inf). Floats are JSON numbers with float64 ``repr`` digits,
``"inf"`` a string; ``null`` where the 50-digit Lambert W is itself inaccurate."""


def _number(value):
    return value if math.isfinite(value) else repr(value)


def _row(v0, m, k, d1, f0, g=980.0, *, speeds=True):
    depth = reference_depth(v0, m=m, k=k, d1=d1, g=g, f0=f0)
    row = [_number(x) for x in (v0, m, k, d1, g, f0, depth)]
    if speeds and math.isfinite(depth) and depth > 0:
        row += [reference_speed(frac * depth, v0, m=m, k=k, d1=d1, g=g, f0=f0) for frac in FRACTIONS]
    return row


def build() -> dict:
    sections = {"grid": grid_cases(), "materials": material_cases(), "branch": branch_point_cases()}
    table = {name: [_row(*case) for case in cases] for name, cases in sections.items()}
    extremes = []
    for extra in EXTREMES:
        p = extreme_params(extra)
        try:
            row = _row(p["v0"], p["m"], p["k"], p["d1"], p["f0"], p["g"], speeds=False)
        except AssertionError:  # the 50-digit Lambert W is itself inaccurate there
            row = [_number(p[key]) for key in ("v0", "m", "k", "d1", "g", "f0")] + [None]
        extremes.append(row)
    table["extremes"] = extremes
    return {"generator": "tests/fitting/make_reference.py", "digits": DPS, "columns": COLUMNS,
            "sections": table}


if __name__ == "__main__":
    PATH.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(build(), separators=(",", ":"))
    PATH.write_text(text.replace("],[", "],\n[") + "\n")  # one case per line (readable diffs)
    print(f"wrote {PATH}")
