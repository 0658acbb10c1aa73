"""Conversion of results (numpy arrays, dataclasses, non-finite floats) to strict JSON."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np


def json_safe(value: object) -> object:
    """Return ``value`` as plain JSON types; NaN and +-inf become ``None``."""
    if isinstance(value, Mapping):
        return {str(key): json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return number if math.isfinite(number) else None
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return json_safe({f.name: getattr(value, f.name) for f in dataclasses.fields(value)})
    if value is None or isinstance(value, str):
        return value
    return str(value)
