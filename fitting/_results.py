"""Fit results as data: DragFit (one trial) and JointDragFit (shared k, d1)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass

import numpy as np

__all__ = ["DragFit", "JointDragFit", "json_safe"]


def json_safe(value):
    """``value`` in plain JSON types, by the project's one rule.

    Mappings and sequences recursively (keys as strings), numpy arrays as
    lists, numpy scalars as Python numbers, **NaN and +-inf as None** (strict
    JSON has neither: an infinite d1 or depth reads as null), objects with
    ``to_dict()`` and dataclasses by their fields, paths and anything else as
    their string.

    Examples
    --------
    >>> json_safe({"d1": float("inf"), "k": np.float64(2.5), "n": np.arange(2)})
    {'d1': None, 'k': 2.5, 'n': [0, 1]}
    """
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _array_json(value)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    if hasattr(value, "to_dict"):
        return json_safe(value.to_dict())
    if is_dataclass(value) and not isinstance(value, type):
        return json_safe({f.name: getattr(value, f.name) for f in fields(value)})
    return str(value)


def _array_json(array: np.ndarray):
    """A numpy array as (nested) lists by the same rule, in whole-array steps.

    Integer and boolean arrays are ``tolist()``; a float array is too when
    it is finite, else it goes through an object array with None where the
    values are NaN or +-inf. Other dtypes (complex, strings, objects) take
    the element-wise path.
    """
    kind = array.dtype.kind
    if kind in "iub":
        return array.tolist()
    if kind == "f":
        finite = np.isfinite(array)
        if finite.all():
            return array.tolist()
        items = array.astype(object)
        items[~finite] = None
        return items.tolist()
    return json_safe(array.tolist())


def _c_interval_to_d1(c: float, c_err: float, nsigma: float):
    lo_c, hi_c = c - nsigma * c_err, c + nsigma * c_err
    lo = 1.0 / hi_c if hi_c > 0 else math.inf
    hi = 1.0 / lo_c if lo_c > 0 else math.inf
    return lo, hi


class _Intervals:
    """Shared interval logic: k symmetric in k, d1 mapped from the interval in c = 1/d1."""

    def interval(self, name: str, nsigma: float = 1.0) -> tuple[float, float]:
        """``nsigma`` confidence interval of ``"k"``, ``"d1"``, ``"c"`` or ``"f0"``.

        For d1 it is the image of ``c +/- nsigma stderr["c"]`` under 1/c (upper
        end inf when the interval in c reaches 0): the estimator is Gaussian
        in c, not in d1, so this keeps the stated coverage at c -> 0.
        """
        if name == "d1":
            if not self._has_inertial():
                return (self.d1_lower, math.inf)
            return _c_interval_to_d1(self.c, self.stderr["c"], nsigma)
        value = {"k": self.k, "c": self.c, "f0": self.f0}[name]
        err = self.stderr[name]
        return (value - nsigma * err, value + nsigma * err)

    def _has_inertial(self) -> bool:
        return self.model.startswith("inertial")


@dataclass(frozen=True)
class _FitResult(_Intervals):
    """Fields shared by DragFit and JointDragFit (documented there)."""

    k: float
    d1: float
    f0: float
    c: float
    stderr: dict
    covar: np.ndarray
    var_names: list
    chisqr: float
    redchi: float
    aic: float
    bic: float
    model: str
    identifiable: bool
    d1_lower: float
    success: bool
    message: str
    nfev: int
    ndata: int
    nvarys: int
    noise_inflation: float
    autocorrelation_time: float


@dataclass(frozen=True)
class DragFit(_FitResult):
    """Force-law fit of one trial (paper Eq. 2).

    Attributes
    ----------
    k : float, g/s^2
    d1 : float, cm
        ``1/c``; inf when the model has no inertial term or c <= 0.
    v0 : float, cm/s
    f0 : float, dyn
        0.0 (never fitted from one trial: degenerate with d1).
    c : float, 1/cm
        Fitted ``1/d1`` (may be slightly negative: the unbiased estimate).
    stderr : dict
        1-sigma errors: ``k`` (from ln k), ``ln_k``, ``c``, ``d1`` (delta
        method ``stderr_c / c^2``; use :meth:`interval` for honest d1 ranges),
        ``v0``, ``v0_sq``, ``f0`` (0.0 when fixed). NaN where undefined.
    covar : (nvarys, nvarys) ndarray
        Covariance of the fit parameters ``var_names`` (ln_kappa = ln(k/m),
        c [1/cm], p0 = v0^2 [cm^2/s^2]).
    chisqr, redchi, aic, bic : float
        ``aic = chisqr/s + 2 nvarys``, ``bic = chisqr/s + nvarys ln ndata``
        with ``s`` the noise inflation of the fullest variant compared (so
        correlated or underestimated errors do not favour extra terms).
    noise_inflation : float
        Factor applied to the Jacobian covariance: redchi (always when errors
        are estimated; if given, only when significantly above 1) times
        ``autocorrelation_time`` when that exceeds 1.3. Not applied when the
        fit was given ``segment_noise`` (the covariance is then propagated
        from the track's position noise); still reported, and still the
        scale of ``aic``/``bic``.
    autocorrelation_time : float
        Integrated autocorrelation time of the normalised residuals in sample
        order (Geyer's initial positive sequence; 1 for white noise).
    model : str
        "inertial+friction" or "friction".
    identifiable : bool
        Whether the data support a finite d1 (BIC prefers the inertial term
        and ``c > 2 stderr_c``).
    d1_lower : float, cm
        One-sided 95% lower bound on d1 (``1 / (max(c, 0) + 1.645 stderr_c)``).
    success : bool
    message : str
    nfev, ndata, nvarys, n_excluded : int
        ``n_excluded`` samples were left out near the stop (model speed below
        5 speed errors) or as non-finite.
    speed_err_estimated : bool
        True when speed errors were estimated from the data (second differences).
    candidates : dict
        BIC of each variant considered (``model="auto"``).
    used : (n,) ndarray of bool
        Samples used in the fit.
    """

    v0: float
    n_excluded: int
    speed_err_estimated: bool
    candidates: dict = field(default_factory=dict)
    used: np.ndarray = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """JSON-safe dict: inf and NaN become None (e.g. d1 = inf -> None); ``used`` omitted."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "used"}
        return json_safe(out)


@dataclass(frozen=True)
class JointDragFit(_FitResult):
    """Joint fit over trials of one projectile and medium: k, d1 (and f0) shared.

    Attributes
    ----------
    k, d1, f0, c : float
        Shared parameters (units as in :class:`DragFit`).
    v0 : tuple of float
        Impact speed of each trial [cm/s].
    stderr : dict
        As in DragFit, with ``v0`` a tuple.
    covar, var_names, chisqr, redchi, aic, bic, model, identifiable, d1_lower,
    success, message, nfev, ndata, nvarys
        As in DragFit; model may end in "+f0" (with ``model="auto"`` included
        only when BIC prefers it and the fitted f0 is > 0, a stopping force).
    per_trial : list of DragFit
        Each trial fitted alone (same variant without f0).
    consistent : bool
        Per-trial k, d1 agree with the shared ones, consistent when
        ``consistency_pvalue >= CONSISTENCY_LEVEL`` (0.05; the paper's Fig. 2 circles versus
        crosses). ``consistency_chisqr`` ~ chi2 with ``consistency_dof`` =
        (per-trial parameters) - (joint parameters) under the null: when a
        trial states its noise (a ``SegmentNoise``), a score statistic, the
        shared fit's residuals along the per-trial (k, d1) directions
        whitened by their covariance under that noise; otherwise the
        likelihood ratio ``chi2(shared) - sum chi2(per trial)`` on the same
        samples over the per-trial fits' noise inflation. The score test
        is as honest as the stated noise: per-trial errors stated 1.2x too
        small scale the statistic by 1.44, which puts 16% of constant
        groups of three below p = 0.05.
    """

    v0: tuple
    per_trial: list
    consistent: bool
    consistency_chisqr: float
    consistency_dof: int
    consistency_pvalue: float
    candidates: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-safe dict (inf/NaN -> None, per_trial as DragFit.to_dict())."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["per_trial"] = [fit.to_dict() for fit in self.per_trial]
        return json_safe(out)
