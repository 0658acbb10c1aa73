"""The one JSON vocabulary of a fit: units in the names, as everywhere else.

``fitting.DragFit`` keeps the paper's symbols (``k``, ``d1``, ``v0``,
``f0``; the design's Python contract) and ``DragFit.to_dict()`` uses them.
Everything a user reads (fit files ``fit-<n>.json``, the index's fit
summaries, HTTP responses, the command line's JSON, exports, the web pages)
says ``k_g_s2``, ``d1_cm``, ``v0_cm_s``, ``f0_dyn`` instead, in ``stderr``
too, the names the predictions already use. The renaming happens here and
only here: :func:`fit_json` on the way out, :func:`read_fit_json` on the way
in (it also reads the files and summaries written before the rename).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

FIT_NAMES = {
    "k": "k_g_s2",
    "d1": "d1_cm",
    "v0": "v0_cm_s",
    "f0": "f0_dyn",
    "c": "c_per_cm",
    "d1_lower": "d1_lower_cm",
}
"""DragFit / JointDragFit attribute -> its JSON name (unit in the name)."""

SUMMARY_KEYS = ("k_g_s2", "d1_cm", "v0_cm_s", "f0_dyn", "model", "success", "status")
"""The fit fields an index summary keeps (with the versions of :func:`fit_summary`)."""


def _renamed(mapping: Mapping) -> dict:
    out = {}
    for key, value in mapping.items():
        name = FIT_NAMES.get(key, key)
        if name in out and key != name:  # an old name beside its new one: the new one wins
            continue
        if key in ("stderr",) and isinstance(value, Mapping):
            value = _renamed(value)
        elif key == "per_trial" and isinstance(value, list):
            value = [_renamed(item) if isinstance(item, Mapping) else item for item in value]
        out[name] = value
    return out


def fit_json(fit: Any) -> dict:
    """A fit as JSON fields with units in their names.

    Parameters
    ----------
    fit : DragFit, JointDragFit or mapping
        A fit result (``to_dict()`` is called) or its dict, with the Python
        names ``k`` [g/s^2], ``d1`` [cm], ``v0`` [cm/s], ``f0`` [dyn], ``c``
        [1/cm], ``d1_lower`` [cm] (and the same keys in ``stderr`` and in each
        ``per_trial`` fit of a joint fit).

    Returns
    -------
    dict
        The same fields, renamed by :data:`FIT_NAMES`; every other field
        (model, chisqr, covar, impact, status, ...) unchanged. Values are not
        made JSON-safe here (see :func:`api.core.json_flagged`).

    Examples
    --------
    >>> fit_json({"k": 2.0e4, "d1": 8.0, "stderr": {"k": 10.0}, "model": "inertial+friction"})
    {'k_g_s2': 20000.0, 'd1_cm': 8.0, 'stderr': {'k_g_s2': 10.0}, 'model': 'inertial+friction'}
    """
    if hasattr(fit, "to_dict"):
        fit = fit.to_dict()
    if not isinstance(fit, Mapping):
        raise TypeError(f"`fit` must be a fit result or a mapping, got {type(fit).__name__}")
    return _renamed(fit)


def read_fit_json(document: Mapping) -> dict:
    """A stored fit (file, summary, joint fit) in the current vocabulary.

    Files and index summaries written before the rename say ``k``, ``d1``,
    ``v0``, ``f0``; they are read as ``k_g_s2``, ``d1_cm``, ``v0_cm_s``,
    ``f0_dyn`` (a document in the current vocabulary comes back unchanged).
    """
    if not isinstance(document, Mapping):
        raise TypeError(f"`document` must be a mapping, got {type(document).__name__}")
    return _renamed(document)


def _as_float(value: Any, default: float) -> float:
    if value is None:
        return default
    return float(value)


def fit_params(fit: Mapping) -> dict:
    """The force-law parameters of a fit JSON as floats for ``fitting``'s functions.

    Returns ``{"k": ..., "d1": ..., "v0": ..., "f0": ...}`` (g/s^2, cm, cm/s,
    dyn), the keyword names of ``fitting.speed_at_depth`` and friends; a null
    ``d1_cm`` (JSON for inf: no inertial drag) is ``math.inf``, a missing or
    null ``f0_dyn`` is 0. A joint fit's ``v0_cm_s`` (one per trial) is left a
    list.
    """
    fit = read_fit_json(fit)
    v0 = fit.get("v0_cm_s")
    return {
        "k": _as_float(fit.get("k_g_s2"), math.nan),
        "d1": _as_float(fit.get("d1_cm"), math.inf),
        "v0": [_as_float(v, math.nan) for v in v0] if isinstance(v0, list)
        else _as_float(v0, math.nan),
        "f0": _as_float(fit.get("f0_dyn"), 0.0),
    }


def fit_summary(fit: Mapping, version: int) -> dict:
    """The index summary of a stored fit: :data:`SUMMARY_KEYS`, its versions, ``version``."""
    fit = read_fit_json(fit)
    summary = {key: fit.get(key) for key in SUMMARY_KEYS}
    summary.update({key: fit[key] for key in ("track_version", "model_requested",
                                              "meta_version") if key in fit})
    summary["version"] = int(version)
    return summary


__all__ = ["FIT_NAMES", "SUMMARY_KEYS", "fit_json", "fit_params", "fit_summary", "read_fit_json"]
