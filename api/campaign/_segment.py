"""A stored trial's impact segment from its track and the impact its fit stored.

``api.pipeline.impact_segment`` locates the impact (``fitting.locate_impact``,
~0.3 CPU-s per demo trial) and cuts the segment; every fit JSON already
holds that ``impact``. The analysis and the figures only need the segment
again, so they cut it from the stored impact instead of locating it a second
time. The cut is the pipeline's (same samples, same cubic local-polynomial
speeds, half a filter window left out at contact and stop);
``tests/api/campaign/test_segment.py`` checks it equals ``impact_segment``
sample for sample on stored tracks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

import velocimetry
from api.core import InvalidInput

_SPEED_ORDER = 3
_DEFAULT_WINDOW = 21


def _filter_window(track: Mapping) -> int:
    settings = track.get("settings")
    window = settings.get("sg_window") if isinstance(settings, Mapping) else None
    try:
        window = int(window)
    except (TypeError, ValueError):
        return _DEFAULT_WINDOW
    return window if window >= 5 else _DEFAULT_WINDOW


def stored_segment(track: Mapping, impact: Mapping) -> dict:
    """Depth and speed between contact and stop, cut with a stored ``impact``.

    Parameters
    ----------
    track : mapping
        A stored track (``TrialStore.read_track``): ``t_s``, ``z_cm``,
        ``z_err_cm``, ``valid`` arrays and ``settings``.
    impact : mapping
        The ``impact`` of the fit made from that track (``contact_index``
        and ``stop_index`` count the valid samples, ``z_contact_cm`` [cm],
        ``z_contact_err_cm`` [cm], ``stopped``).

    Returns
    -------
    dict
        ``depth_cm``, ``speed_cm_s``, ``speed_err_cm_s`` (or None) arrays and
        ``depth_err_cm`` (or None), as ``api.pipeline.impact_segment``'s
        first element.

    Raises
    ------
    InvalidInput
        If the impact lacks its indices or they do not fit the track.
    """
    try:
        contact = int(impact["contact_index"])
        stop_index = int(impact["stop_index"])
        z_contact = float(impact["z_contact_cm"])
    except (KeyError, TypeError, ValueError) as error:
        raise InvalidInput(f"the stored `impact` lacks contact_index, stop_index or "
                           f"z_contact_cm ({error})") from None
    valid = np.asarray(track["valid"], dtype=bool) & np.isfinite(np.asarray(track["z_cm"], float))
    t_s = np.asarray(track["t_s"], dtype=float)[valid]
    z_cm = np.asarray(track["z_cm"], dtype=float)[valid]
    z_err = np.asarray(track["z_err_cm"], dtype=float)[valid]
    if not 0 <= contact < stop_index <= t_s.size:
        raise InvalidInput(f"the stored impact (samples {contact}-{stop_index}) does not fit the "
                           f"track's {t_s.size} valid samples")
    window = min(_filter_window(track), t_s.size)
    good = np.isfinite(z_err) & (z_err > 0)
    err = None
    if good.any():
        err = np.where(good, z_err, np.median(z_err[good])) / math.sqrt(2.0)
    _, dz_dt, _, _, dz_dt_err, _ = velocimetry.local_polynomial(
        t_s, z_cm, err, window=window, order=min(_SPEED_ORDER, window - 1))
    speed_all = -dz_dt
    speed_err_all = None if err is None else dz_dt_err
    half = _filter_window(track) // 2
    start = contact + half
    stop = stop_index - (half if impact.get("stopped") else 0)
    if stop - start < 8:
        start, stop = contact, stop_index
    depth_cm = z_contact - z_cm[start:stop]
    speed_cm_s = speed_all[start:stop]
    keep = np.isfinite(depth_cm) & np.isfinite(speed_cm_s)
    speed_err = None if speed_err_all is None else speed_err_all[start:stop]
    if speed_err is not None and not (np.all(np.isfinite(speed_err[keep]))
                                      and np.all(speed_err[keep] > 0)):
        speed_err = None
    depth_err = impact.get("z_contact_err_cm")
    depth_err = None if depth_err is None else float(depth_err)
    return {
        "depth_cm": depth_cm[keep],
        "speed_cm_s": speed_cm_s[keep],
        "speed_err_cm_s": None if speed_err is None else speed_err[keep],
        "depth_err_cm": depth_err if depth_err is not None and math.isfinite(depth_err)
        and depth_err > 0 else None,
    }
