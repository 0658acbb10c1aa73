"""Shared fixtures of the fitting tests: the frozen 50-digit reference table."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

REFERENCE_PATH = Path(__file__).resolve().parent / "data" / "force_law_reference.json"


def _float(value):
    return None if value is None else float(value)  # "inf" -> inf


def load_reference() -> dict:
    """``{section: [(params dict, depth, [(s, speed), ...]), ...]}`` from the data file.

    Speeds are at ``fraction * depth`` for the file's fractions (the same
    float product the generator used, so the depths match exactly).
    """
    raw = json.loads(REFERENCE_PATH.read_text())
    fractions = [float(name.split("_")[-1]) for name in raw["columns"][7:]]
    out = {}
    for section, rows in raw["sections"].items():
        parsed = []
        for row in rows:
            v0, m, k, d1, g, f0, depth = (_float(x) for x in row[:7])
            speeds = [(frac * depth, float(u)) for frac, u in zip(fractions, row[7:])]
            parsed.append((dict(v0=v0, m=m, k=k, d1=d1, g=g, f0=f0), depth, speeds))
        out[section] = parsed
    return out


@pytest.fixture(scope="session")
def reference_table() -> dict:
    """The mpmath table of tests/fitting/make_reference.py (regenerate with that script)."""
    table = load_reference()
    assert all(math.isfinite(p["m"]) for rows in table.values() for p, _, _ in rows)
    return table
