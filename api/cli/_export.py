"""Track files the commands write: CSV with z from the surface (``# z_origin`` says which)."""

from __future__ import annotations

import csv
import io

import numpy as np

from api.core import InvalidInput
from api.pipeline import impact_segment, z_from_surface

SERIES = ("t_s", "z_cm", "v_cm_s", "a_cm_s2", "z_err_cm", "v_err_cm_s", "a_err_cm_s2")
_SERIES = SERIES


def track_csv(track: dict, impact: dict | None) -> str:
    """A track as CSV: a ``# z_origin`` line, then t_s, z_cm, ... valid (z from the surface
    once ``impact`` locates the contact, else from the first frame)."""
    z_cm, origin = z_from_surface(track, impact)
    columns = {**{name: np.asarray(track[name], dtype=float) for name in _SERIES}, "z_cm": z_cm}
    text = io.StringIO()
    text.write(f"# z_origin: {origin} (z from the {'surface' if origin == 'surface' else 'first frame'})\n")
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow([*_SERIES, "valid"])
    for i, valid in enumerate(np.asarray(track["valid"], dtype=bool)):
        writer.writerow([csv_cell(columns[name][i]) for name in _SERIES] + [int(valid)])
    return text.getvalue()


def csv_cell(value) -> str:
    """A CSV cell: empty for None and NaN (not measured), ``inf``/``-inf`` spelled out
    (d1 = inf: no inertial drag), booleans as 0/1, floats at full precision."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if np.isnan(value):
            return ""
        return repr(float(value)) if np.isfinite(value) else ("inf" if value > 0 else "-inf")
    return str(value)




def locate_contact(track: dict, g: float | None = None) -> dict | None:
    """The impact of a track (``locate_impact``'s JSON), or None when it cannot be located."""
    try:
        _, impact = impact_segment(track) if g is None else impact_segment(track, g=g)
    except (InvalidInput, ValueError, ArithmeticError):
        return None
    return impact
