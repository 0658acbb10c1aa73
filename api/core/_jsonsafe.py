"""The JSON rule of the application layer: ``fitting.json_safe``, and what a reader sees.

``json_safe`` (``fitting``'s, the project's one rule): NaN and +-inf become
null, numpy becomes Python, dataclasses and results become dicts. It lives
in ``fitting`` (the bottom layer that ``acquisition`` and ``api`` both
import) so that every layer applies the same rule; ``velocimetry``, which
imports no project package, keeps a private copy that
``tests/test_json_rule.py`` holds to the same answers.

``json_flagged`` is the same JSON, plus the flag a null alone cannot carry:
every object that held a non-finite number gains a ``"nonfinite"`` map
naming which member it was and what it was (``"inf"``, ``"-inf"`` or
``"nan"``); for a list, the map gives the positions of its non-finite
elements. It is what leaves the application (fit files, HTTP results, the
command line's ``--json``); docs/architecture.md, "JSON: null and its flag".
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from fitting import json_safe

NONFINITE_KEY = "nonfinite"
"""The member a flagged object gains: member name -> ``"inf"``/``"-inf"``/``"nan"``."""


def _label(value) -> str | None:
    """``"inf"``, ``"-inf"`` or ``"nan"`` for a non-finite real number, else None."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (float, np.floating)):
        return None
    value = float(value)
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return None


_SCALARS = (bool, int, float, str, type(None), np.bool_, np.integer, np.floating)
_LABELS = np.array(["nan", "inf", "-inf"])


def _array_flags(array: np.ndarray):
    """The {position: label} map of a numeric array's non-finite elements, in numpy steps."""
    if array.dtype.kind not in "fc":
        return None  # integers and booleans are always finite
    bad = ~np.isfinite(array)
    if not bad.any():
        return None
    if array.ndim != 1:
        return _flags(array.tolist())
    positions = np.flatnonzero(bad)
    values = array[positions].real
    labels = _LABELS[np.where(np.isnan(values), 0, np.where(values > 0, 1, 2))]
    return dict(zip(map(str, positions.tolist()), labels.tolist()))


def _flags(value):
    """The flag of one value: a label, a {position: flag} map (lists) or None."""
    label = _label(value)
    if label is not None:
        return label
    if isinstance(value, np.ndarray) and value.dtype.kind in "biufc":
        return _array_flags(value)
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        if all(type(item) is float or type(item) is int for item in value):
            return _array_flags(np.asarray(value, dtype=float))  # a plain list of numbers
        out = {}
        for index, item in enumerate(value):
            flag = _flags(item) if not isinstance(item, Mapping) else None
            if flag is not None:
                out[str(index)] = flag
        return out or None
    return None


def _flagged(value):
    """``json_safe(value)`` with the flags, in one pass (the flag maps are JSON already)."""
    if isinstance(value, Mapping):
        out, flags, merged = {}, {}, False
        earlier = value.get(NONFINITE_KEY)
        earlier = earlier if isinstance(earlier, Mapping) else {}
        for key, item in value.items():
            if key == NONFINITE_KEY:  # an already flagged object: its flags are kept...
                continue
            flag = _flags(item) if not isinstance(item, Mapping) else None
            before = earlier.get(str(key))
            if before is not None and (item is None or isinstance(item, list)):
                # ... for the members still null (a document read back from JSON)
                merged = True
                if isinstance(flag, dict) and isinstance(before, Mapping):
                    flag = {**before, **flag}
                elif flag is None:
                    flag = before
            if flag is not None:
                flags[str(key)] = flag
            out[str(key)] = _flagged(item)
        if flags:
            out[NONFINITE_KEY] = json_safe(flags) if merged else flags
        return out
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "biufc":
            return json_safe(value)  # numbers only: converted in one step
        return [_flagged(item) for item in value.tolist()]
    if isinstance(value, (list, tuple)):
        if all(isinstance(item, _SCALARS) for item in value):
            return json_safe(value)  # nothing inside to flag or rename
        return [_flagged(item) for item in value]
    if not isinstance(value, type) and hasattr(value, "to_dict"):
        return _flagged(value.to_dict())
    if not isinstance(value, type) and hasattr(value, "__dataclass_fields__"):
        return _flagged({name: getattr(value, name) for name in value.__dataclass_fields__})
    return json_safe(value)


def json_flagged(value):
    """``json_safe(value)`` with every non-finite number flagged beside its null.

    Parameters
    ----------
    value : object
        What ``json_safe`` accepts (dicts, lists, numpy scalars and arrays,
        dataclasses, results with ``to_dict``).

    Returns
    -------
    object
        ``json_safe(value)`` (strict JSON: NaN and +-inf are null), where each
        dict that held a non-finite number directly, or in a list it holds,
        gains ``"nonfinite"``: member -> ``"inf"``/``"-inf"``/``"nan"``, or for a
        list member {position: label} (nested lists nest the map). A
        ``"nonfinite"`` member already present is kept for the members still
        null and recomputed for the others, so flagging a flagged document
        read back from JSON changes nothing. A bare non-finite number or list
        outside any dict has no dict to carry a flag and is only null.

    Examples
    --------
    >>> json_flagged({"d1_cm": float("inf"), "v0_cm_s": [1.0, float("nan")], "k_g_s2": 2.0})
    {'d1_cm': None, 'v0_cm_s': [1.0, None], 'k_g_s2': 2.0, 'nonfinite': {'d1_cm': 'inf', 'v0_cm_s': {'1': 'nan'}}}
    """
    return _flagged(value)


def restore_nonfinite(document):
    """The inverse of :func:`json_flagged` for a reader: nulls flagged back to floats.

    Each dict's ``"nonfinite"`` map is applied (and removed): a flagged null
    becomes ``inf``, ``-inf`` or ``nan``; an unflagged null stays None.
    """
    if isinstance(document, list):
        return [restore_nonfinite(item) for item in document]
    if not isinstance(document, Mapping):
        return document
    flags = document.get(NONFINITE_KEY) or {}
    out = {}
    for key, item in document.items():
        if key == NONFINITE_KEY:
            continue
        out[key] = _apply(restore_nonfinite(item), flags.get(str(key)))
    return out


def _apply(value, flag):
    if flag is None:
        return value
    if isinstance(flag, str):
        return float(flag) if value is None else value
    if isinstance(flag, Mapping) and isinstance(value, list):
        return [_apply(item, flag.get(str(i))) for i, item in enumerate(value)]
    return value


__all__ = ["NONFINITE_KEY", "json_flagged", "json_safe", "restore_nonfinite"]
