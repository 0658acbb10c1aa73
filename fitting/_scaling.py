"""Power-law scaling of fitted drag parameters with materials (paper Figs. 3-4).

``d1/Dp' = A (rho_p/rho_g)^alpha mu^beta`` and
``k Dp'/(m g) = B (rho_p/rho_g)^gamma mu^delta``, fitted as weighted linear
least squares in logs. The paper finds alpha = 1, beta = -1, A = 0.25
(Eq. 9) and gamma = -1/2, delta = +1, B = 12 (Eq. 10).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ._constants import G_CM_S2
from ._materials import MEDIA, PROJECTILES, Medium, Projectile, _resolve
from ._results import json_safe

__all__ = ["ScalingFit", "scaling_exponents", "scaling_record"]

_KEYS = ("k", "d1", "mass_g", "effective_diameter_cm", "density_g_cm3", "medium_density_g_cm3", "mu")


def scaling_record(projectile, medium, *, k, d1, k_err=None, d1_err=None) -> dict:
    """One record for :func:`scaling_exponents` from catalogue entries and a fit.

    Parameters
    ----------
    projectile, medium : Projectile/Medium or catalogue slugs
    k : float, g/s^2
    d1 : float, cm (inf allowed: then the record is skipped in the d1 law)
    k_err, d1_err : float, optional
        1-sigma errors (e.g. ``fit.stderr["k"]``, ``fit.stderr["d1"]``).
    """
    projectile = _resolve(projectile, PROJECTILES, Projectile, "projectile")
    medium = _resolve(medium, MEDIA, Medium, "medium")
    return {
        "k": float(k), "d1": float(d1), "k_err": k_err, "d1_err": d1_err,
        "mass_g": projectile.mass_g, "effective_diameter_cm": projectile.effective_diameter_cm,
        "density_g_cm3": projectile.density_g_cm3,
        "medium_density_g_cm3": medium.density_g_cm3, "mu": medium.mu,
    }


@dataclass(frozen=True)
class ScalingFit:
    """Power laws of the drag parameters in density ratio and friction coefficient.

    Attributes
    ----------
    d1_prefactor, d1_rho_exponent, d1_mu_exponent : float
        ``d1/Dp' = A (rho_p/rho_g)^alpha mu^beta`` (paper: 0.25, 1, -1).
    k_prefactor, k_rho_exponent, k_mu_exponent : float
        ``k Dp'/(m g) = B (rho_p/rho_g)^gamma mu^delta`` (paper: 12, -1/2, 1).
    stderr : dict
        1-sigma errors of the six numbers above (prefactors via the log).
        Errors are scaled by sqrt(max(redchi, 1)) when no per-record errors were
        given (then redchi measures the scatter). NaN when not determined.
    d1_covar, k_covar : (3, 3) ndarray
        Covariances of (ln prefactor, rho exponent, mu exponent).
    d1_redchi, k_redchi : float
    d1_ndata, k_ndata : int
        Records used (d1 = inf records are skipped for the d1 law).
    """

    d1_prefactor: float
    d1_rho_exponent: float
    d1_mu_exponent: float
    k_prefactor: float
    k_rho_exponent: float
    k_mu_exponent: float
    stderr: dict
    d1_covar: np.ndarray
    k_covar: np.ndarray
    d1_redchi: float
    k_redchi: float
    d1_ndata: int
    k_ndata: int

    def to_dict(self) -> dict:
        """JSON-safe dict (arrays to lists, NaN/inf to None)."""
        return json_safe(dict(self.__dict__))


def _power_law(y, y_err, log_ratio, log_mu, name):
    """Weighted LSQ of ln y = a + b ln(ratio) + c ln(mu); returns (coef, cov, redchi, n)."""
    ok = np.isfinite(y) & (y > 0)
    y, log_ratio, log_mu = y[ok], log_ratio[ok], log_mu[ok]
    sigma = np.ones_like(y) if y_err is None else (y_err[ok] / y)
    given = y_err is not None
    n = y.size
    spread_mu = log_mu.size > 0 and np.ptp(log_mu) > 1e-12
    columns = [np.ones_like(y), log_ratio] + ([log_mu] if spread_mu else [])
    design = np.column_stack(columns)
    if n < design.shape[1]:
        raise ValueError(f"`records` must hold at least {design.shape[1]} usable {name} values, got {n}")
    a = design / sigma[:, None]
    b = np.log(y) / sigma
    coef, *_ = np.linalg.lstsq(a, b, rcond=None)
    resid = b - a @ coef
    dof = n - design.shape[1]
    redchi = float(resid @ resid / dof) if dof > 0 else math.nan
    cov = np.linalg.pinv(a.T @ a)
    if not given:
        cov = cov * (redchi if dof > 0 else math.nan)
    elif dof > 0:
        cov = cov * max(redchi, 1.0)
    if not spread_mu:
        warnings.warn(f"all records share one mu: the {name} mu exponent is not determined (NaN)",
                      stacklevel=3)
        coef = np.r_[coef, math.nan]
        full = np.full((3, 3), math.nan)
        full[:2, :2] = cov
        cov = full
    return coef, cov, redchi, n


def scaling_exponents(records, *, g=G_CM_S2) -> ScalingFit:
    """Fit the paper's power laws for d1 and k to a set of fits (Figs. 3-4, Eqs. 9-10).

    Parameters
    ----------
    records : sequence of mapping
        Each with ``k`` [g/s^2], ``d1`` [cm], ``mass_g``, ``effective_diameter_cm``,
        ``density_g_cm3`` (projectile), ``medium_density_g_cm3``, ``mu`` and
        optional ``k_err``, ``d1_err`` (all or none); see :func:`scaling_record`.
    g : float, cm/s^2

    Returns
    -------
    ScalingFit

    Raises
    ------
    ValueError
        For missing keys, non-positive values or too few records.

    Notes
    -----
    Linear least squares of ``ln(d1/Dp')`` and ``ln(k Dp'/(m g))`` on
    ``ln(rho_p/rho_g)`` and ``ln mu``, weighted by the relative errors when
    given. With one medium only, the mu exponent is NaN (with a warning).

    Examples
    --------
    >>> from fitting import predict_drag
    >>> recs = [scaling_record(p, med, k=k, d1=d1) for p in ("wood_ball", "steel_ball_2p54cm")
    ...         for med in ("glass_beads", "sugar") for k, d1 in [predict_drag(p, med)]]
    >>> fit = scaling_exponents(recs)
    >>> bool(abs(fit.k_rho_exponent + 0.5) < 1e-9 and abs(fit.d1_mu_exponent + 1) < 1e-9)
    True
    """
    items = list(records)
    if not items:
        raise ValueError("`records` must hold at least one record")
    columns = {key: [] for key in _KEYS + ("k_err", "d1_err")}
    for i, rec in enumerate(items):
        if not isinstance(rec, Mapping):
            raise TypeError(f"record {i} of `records` must be a mapping, got {type(rec).__name__}")
        for key in _KEYS:
            if key not in rec:
                raise ValueError(f"record {i} of `records` lacks `{key}`")
            value = float(rec[key])
            if not (value > 0) or (key != "d1" and not math.isfinite(value)):
                raise ValueError(f"`{key}` of record {i} must be finite and > 0, got {rec[key]!r}")
            columns[key].append(value)
        for key in ("k_err", "d1_err"):
            value = rec.get(key)
            columns[key].append(math.nan if value is None else float(value))
    arr = {key: np.array(values, dtype=float) for key, values in columns.items()}
    log_ratio = np.log(arr["density_g_cm3"] / arr["medium_density_g_cm3"])
    log_mu = np.log(arr["mu"])
    dp = arr["effective_diameter_cm"]
    errs = {}
    for key in ("k_err", "d1_err"):
        e = arr[key]
        errs[key] = e if np.all(np.isfinite(e) & (e > 0)) else None
    d1_scaled = arr["d1"] / dp
    k_scaled = arr["k"] * dp / (arr["mass_g"] * g)
    d1_err = None if errs["d1_err"] is None else errs["d1_err"] / dp
    k_err = None if errs["k_err"] is None else errs["k_err"] * dp / (arr["mass_g"] * g)
    d1_coef, d1_cov, d1_red, d1_n = _power_law(d1_scaled, d1_err, log_ratio, log_mu, "d1")
    k_coef, k_cov, k_red, k_n = _power_law(k_scaled, k_err, log_ratio, log_mu, "k")
    d1_sd = np.sqrt(np.abs(np.diag(d1_cov)))
    k_sd = np.sqrt(np.abs(np.diag(k_cov)))
    stderr = {
        "d1_prefactor": math.exp(d1_coef[0]) * d1_sd[0], "d1_rho_exponent": d1_sd[1],
        "d1_mu_exponent": d1_sd[2], "k_prefactor": math.exp(k_coef[0]) * k_sd[0],
        "k_rho_exponent": k_sd[1], "k_mu_exponent": k_sd[2],
    }
    return ScalingFit(
        d1_prefactor=math.exp(d1_coef[0]), d1_rho_exponent=float(d1_coef[1]),
        d1_mu_exponent=float(d1_coef[2]), k_prefactor=math.exp(k_coef[0]),
        k_rho_exponent=float(k_coef[1]), k_mu_exponent=float(k_coef[2]),
        stderr={key: float(v) for key, v in stderr.items()}, d1_covar=d1_cov, k_covar=k_cov,
        d1_redchi=d1_red, k_redchi=k_red, d1_ndata=d1_n, k_ndata=k_n,
    )
