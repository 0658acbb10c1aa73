"""Length-scale uncertainty of the data (``scale_rel_err``) in the fits' covariance.

Velocimetry measures lengths with a relative scale error common to a whole
track (``Track.scale_rel_err``): the true depths and speeds are the measured
ones times ``1 + eps``. The fits add its effect to the covariance by
re-fitting rescaled data (a Jacobian in the scale), see
:func:`add_scale_covariance`.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import as_float_array
from ._fit_core import Trial, solve_problem

__all__ = ["add_scale_covariance", "check_scale_err", "scale_errs_per_trial"]

_SCALE_STEP = 1e-4  # relative step of the scale Jacobian (central differences)


def _scaled(trial: Trial, factor: float) -> Trial:
    """The trial with every length (depth, speed, errors, origin error) times ``factor``."""
    return Trial(trial.depth * factor, trial.speed * factor, trial.err * factor, trial.err_given,
                 cut_err=None if trial.cut_err is None else trial.cut_err * factor,
                 depth_err=None if trial.depth_err is None else trial.depth_err * factor)


def add_scale_covariance(sol, trials: list[Trial], scale_errs, m: float, g: float) -> None:
    """Add ``sum_i s_i^2 J_i J_i^T`` to ``sol.covar``: each trial's length scale uncertain.

    ``J_i = d x / d lambda_i`` at ``lambda_i = 1``, where trial i's depths
    and speeds are multiplied by ``lambda_i = 1 + eps_i`` (``eps_i ~
    N(0, s_i^2)``, one per trial, common to all its samples), by central
    differences of re-fits on the same samples from the solution (step
    1e-4). First order in ``s_i``: ``v0 -> lambda v0``, ``d1 -> lambda d1``
    (Eq. 1 in scaled lengths) and k nearly unchanged (g is fixed, so the
    re-fit, not the analytic map, is used).
    """
    extra = np.zeros_like(sol.covar)
    for i, err in enumerate(scale_errs):
        if err == 0.0:
            continue
        ends = []
        for sign in (1.0, -1.0):
            shifted = list(trials)
            shifted[i] = _scaled(trials[i], 1.0 + sign * _SCALE_STEP)
            result, _ = solve_problem(sol.problem, shifted, sol.masks, sol.x, m, g)
            ends.append(result.x)
        jac = (ends[0] - ends[1]) / (2.0 * _SCALE_STEP)
        extra += err * err * np.outer(jac, jac)
    sol.covar = sol.covar + extra


def check_scale_err(value, name: str = "scale_rel_err") -> float:
    """A relative scale error: finite, in [0, 0.5)."""
    value = float(as_float_array(value, name))
    if not (math.isfinite(value) and 0.0 <= value < 0.5):
        raise ValueError(f"`{name}` must be in [0, 0.5) (a relative 1-sigma scale error), got {value!r}")
    return value


def scale_errs_per_trial(scale_rel_err, n: int) -> list[float]:
    """One relative scale error per trial from a scalar or a length-n sequence."""
    if np.ndim(scale_rel_err) == 0:
        return [check_scale_err(scale_rel_err)] * n
    values = list(np.asarray(scale_rel_err, dtype=object).ravel())
    if len(values) != n:
        raise ValueError(f"`scale_rel_err` must be one value or one per trial ({n}), got {len(values)}")
    return [check_scale_err(v, f"scale_rel_err[{i}]") for i, v in enumerate(values)]
