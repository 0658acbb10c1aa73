"""Cancellation-free auxiliary functions of the exact solution (vectorised).

All take and return float64 arrays; where a closed form loses digits to
cancellation (small arguments) a Taylor series with 18 terms is used, which
is exact to rounding for ``|u| < 0.5``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "expm1_over", "phi_over_sq", "decay_gap_over_sq", "one_minus_exp_over",
    "one_minus_exp_over_slope", "decay_gap_over_sq_slope",
]

_N_TERMS = 18
# (u e^u - expm1(u)) / u^2 = sum_n (n + 1) u^n / (n + 2)!
_PHI_COEF = np.array([(n + 1) / math.factorial(n + 2) for n in range(_N_TERMS)])
# (y - 1 + e^-y) / y^2 = sum_n (-1)^n y^n / (n + 2)!
_GAP_COEF = np.array([(-1) ** n / math.factorial(n + 2) for n in range(_N_TERMS)])
_SERIES_LIMIT = 0.5


def _horner(coef: np.ndarray, u: np.ndarray) -> np.ndarray:
    out = np.full_like(u, coef[-1])
    for value in coef[-2::-1]:
        out = out * u + value
    return out


def expm1_over(u: np.ndarray) -> np.ndarray:
    """``expm1(u) / u`` with the limit 1 at ``u = 0``."""
    out = np.ones_like(u)
    nonzero = u != 0
    out[nonzero] = np.expm1(u[nonzero]) / u[nonzero]
    return out


def one_minus_exp_over(y: np.ndarray) -> np.ndarray:
    """``(1 - exp(-y)) / y`` with the limit 1 at ``y = 0`` (``y >= 0``)."""
    return expm1_over(-y)


def phi_over_sq(u: np.ndarray) -> np.ndarray:
    """``(u e^u - expm1(u)) / u^2``, the limit 1/2 at ``u = 0`` (``u < 700``)."""
    out = np.empty_like(u)
    small = np.abs(u) < _SERIES_LIMIT
    out[small] = _horner(_PHI_COEF, u[small])
    big = u[~small]
    out[~small] = (np.exp(big) * (big - 1.0) + 1.0) / big**2
    return out


def decay_gap_over_sq(y: np.ndarray) -> np.ndarray:
    """``(y - 1 + exp(-y)) / y^2``, the limit 1/2 at ``y = 0`` (``y >= 0``)."""
    out = np.empty_like(y)
    small = np.abs(y) < _SERIES_LIMIT
    out[small] = _horner(_GAP_COEF, y[small])
    big = y[~small]
    out[~small] = (1.0 + np.expm1(-big) / big) / big  # no big**2: finite up to y = inf
    return out


# d/dy of (1 - e^-y)/y = sum_{n>=1} (-1)^n n y^(n-1) / (n+1)!
_CHI1_D_COEF = np.array([(-1) ** n * n / math.factorial(n + 1) for n in range(1, _N_TERMS + 1)])
# d/dy of (y - 1 + e^-y)/y^2 = sum_{n>=1} (-1)^n n y^(n-1) / (n+2)!
_CHI2_D_COEF = np.array([(-1) ** n * n / math.factorial(n + 2) for n in range(1, _N_TERMS + 1)])


def one_minus_exp_over_slope(y: np.ndarray) -> np.ndarray:
    """d/dy of ``(1 - exp(-y))/y`` (any sign of y, |y| < 700)."""
    out = np.empty_like(y)
    small = np.abs(y) < _SERIES_LIMIT
    out[small] = _horner(_CHI1_D_COEF, y[small])
    big = y[~small]
    out[~small] = ((1.0 + big) * np.exp(-big) - 1.0) / big**2
    return out


def decay_gap_over_sq_slope(y: np.ndarray) -> np.ndarray:
    """d/dy of ``(y - 1 + exp(-y))/y^2`` (any sign of y, |y| < 700)."""
    out = np.empty_like(y)
    small = np.abs(y) < _SERIES_LIMIT
    out[small] = _horner(_CHI2_D_COEF, y[small])
    big = y[~small]
    out[~small] = -np.expm1(-big) / big**2 - 2.0 * (big + np.expm1(-big)) / big**3
    return out
