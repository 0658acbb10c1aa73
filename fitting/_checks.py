"""Argument checks shared by the fitting modules (messages name the argument)."""

from __future__ import annotations

import numpy as np

__all__ = ["as_float_array", "check_finite", "check_positive", "check_nonnegative"]


def as_float_array(value, name: str) -> np.ndarray:
    """``value`` as a float64 array; TypeError for non-numeric input."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be a real number or array of them, got {value!r}") from exc
    if np.isnan(array).any():
        raise ValueError(f"`{name}` must not contain NaN")
    return array


def _first_bad(array: np.ndarray, bad: np.ndarray):
    return array[bad].flat[0]


def check_finite(value, name: str) -> np.ndarray:
    """Float array with every element finite."""
    array = as_float_array(value, name)
    bad = ~np.isfinite(array)
    if bad.any():
        raise ValueError(f"`{name}` must be finite, got {_first_bad(array, bad)}")
    return array


def check_positive(value, name: str, *, allow_inf: bool = False) -> np.ndarray:
    """Float array with every element > 0 (and finite unless ``allow_inf``)."""
    array = as_float_array(value, name)
    bad = ~(array > 0)
    if bad.any():
        raise ValueError(f"`{name}` must be > 0, got {_first_bad(array, bad)}")
    if not allow_inf and np.isinf(array).any():
        raise ValueError(f"`{name}` must be finite, got inf")
    return array


def check_nonnegative(value, name: str, *, allow_inf: bool = False) -> np.ndarray:
    """Float array with every element >= 0 (and finite unless ``allow_inf``)."""
    array = as_float_array(value, name)
    bad = ~(array >= 0)
    if bad.any():
        raise ValueError(f"`{name}` must be >= 0, got {_first_bad(array, bad)}")
    if not allow_inf and np.isinf(array).any():
        raise ValueError(f"`{name}` must be finite, got inf")
    return array
