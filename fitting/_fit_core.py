"""Weighted least squares of Eq. 2 for one or several trials (shared k, d1, f0).

Parameters, well posed at every boundary: ``ln(k/m)``, ``c = 1/d1`` (1/cm,
unbounded, so ``c -> 0`` and the estimator's Gaussian error at c = 0 stay
honest), optionally ``f0`` (dyn), and one ``p = v0^2`` per trial (cm^2/s^2,
unbounded, smooth through v0 = 0). Residuals are ``(u_model - u)/sigma`` in
speed; the analytic Jacobian is ``dw/dtheta / (2 u)``.

Near the stop ``u ~ sqrt(d - s)`` makes that Jacobian (and a naive error bar)
blow up; samples where the *model* speed is below ``STOP_SIGMAS`` times their
error are left out (a cut in depth fixed by the model, so no truncation bias
in speed), in a second pass after a first fit that used the measured speeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ._series import (
    decay_gap_over_sq,
    decay_gap_over_sq_slope,
    one_minus_exp_over,
    one_minus_exp_over_slope,
)

__all__ = ["Trial", "Problem", "solve_problem", "noise_estimate", "STOP_SIGMAS"]

STOP_SIGMAS = 5.0
"""Samples whose model speed is below this many speed errors are not fitted."""


@dataclass
class Trial:
    """One trial's data: depth [cm], speed [cm/s], speed errors [cm/s].

    ``cut_err`` (default ``err``) sets the stop cut; a joint fit rescales
    ``err`` by each trial's own noise inflation but keeps the cut.
    ``depth_err`` [cm] is the 1-sigma uncertainty of the depth origin (the
    contact position): a nuisance depth offset with that Gaussian prior.
    ``noise`` (a ``SegmentNoise``) says how depth and speed derive from a
    position track; the covariance is then propagated from its noise model.
    """

    depth: np.ndarray
    speed: np.ndarray
    err: np.ndarray
    err_given: bool
    cut_err: np.ndarray | None = None
    depth_err: float | None = None
    noise: object | None = None

    @property
    def stop_err(self) -> np.ndarray:
        """Errors that define the stop cut (model speed below STOP_SIGMAS of them)."""
        return self.err if self.cut_err is None else self.cut_err


def noise_estimate(speed: np.ndarray) -> float:
    """Robust white-noise sigma of a densely sampled speed from 2nd differences."""
    if speed.size < 6:
        return float(np.std(speed)) or 1.0
    second = np.diff(speed, 2)
    mad = np.median(np.abs(second - np.median(second)))
    return float(1.4826 * mad / math.sqrt(6.0)) or float(1e-9 * max(np.max(np.abs(speed)), 1.0))


@dataclass(frozen=True)
class Problem:
    """Which parameters are free: inertial drag (c) and the constant force f0."""

    inertial: bool
    with_f0: bool
    n_trials: int
    offsets: bool = False

    @property
    def names(self) -> list[str]:
        names = ["ln_kappa"]
        if self.inertial:
            names.append("c")
        if self.with_f0:
            names.append("f0")
        names += [f"p{i}" for i in range(self.n_trials)]
        if self.offsets:
            names += [f"delta{i}" for i in range(self.n_trials)]
        return names

    def p_index(self, i: int) -> int:
        """Position of trial i's ``p = v0^2`` in the parameter vector."""
        return 1 + int(self.inertial) + int(self.with_f0) + i

    def depth_offsets(self, x: np.ndarray) -> np.ndarray:
        """Per-trial depth offsets [cm] (zeros without the nuisance offsets)."""
        if not self.offsets:
            return np.zeros(self.n_trials)
        return np.asarray(x[self.p_index(self.n_trials):], dtype=float)

    @property
    def label(self) -> str:
        terms = (["inertial"] if self.inertial else []) + ["friction"] + (["f0"] if self.with_f0 else [])
        return "+".join(terms)

    def unpack(self, x: np.ndarray):
        i = 0
        ln_kappa = x[i]
        i += 1
        c = 0.0
        if self.inertial:
            c = x[i]
            i += 1
        f0 = 0.0
        if self.with_f0:
            f0 = x[i]
            i += 1
        return ln_kappa, c, f0, x[i:i + self.n_trials]


def _w_and_grad(s, p, kappa, c, grav, m):
    """w = u^2 of Eq. 2 (any sign of c) and its derivatives (p, ln kappa, c, f0)."""
    y = 2.0 * c * s
    e = np.exp(-y)
    chi1 = one_minus_exp_over(y)
    chi2 = decay_gap_over_sq(y)
    w = p * e + 2.0 * grav * s * chi1 - 2.0 * kappa * s * s * chi2
    d_p = e
    d_lnk = -2.0 * kappa * s * s * chi2
    d_c = (-p * e + 2.0 * grav * s * one_minus_exp_over_slope(y)
           - 2.0 * kappa * s * s * decay_gap_over_sq_slope(y)) * 2.0 * s
    d_f0 = -2.0 * s * chi1 / m
    return w, d_p, d_lnk, d_c, d_f0


def solve_problem(problem: Problem, trials: list[Trial], masks: list[np.ndarray], x0: np.ndarray,
                  m: float, g: float):
    """Least squares on the masked samples (LM, analytic Jacobian, at most 2000 evaluations).

    Returns ``(result, sizes)``: scipy's ``OptimizeResult`` (``x``, ``fun``,
    ``jac``, ``cost``, ``success``, ``message``, ``nfev``; a fit that hits
    the evaluation budget says so in ``success``/``message``) and the number
    of fitted samples of each trial (the row blocks of ``fun`` and ``jac``,
    followed by one prior row per trial when depth offsets are fitted).
    """
    depth = [tr.depth[mk] for tr, mk in zip(trials, masks)]
    speed = [tr.speed[mk] for tr, mk in zip(trials, masks)]
    inv_err = [1.0 / tr.err[mk] for tr, mk in zip(trials, masks)]
    n_par = len(x0)
    sizes = [d.size for d in depth]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    n_rows = offsets[-1] + (problem.n_trials if problem.offsets else 0)
    prior = [1.0 / tr.depth_err if problem.offsets else 0.0 for tr in trials]

    def model(x):
        ln_kappa, c, f0, ps = problem.unpack(x)
        kappa, grav = math.exp(ln_kappa), g - f0 / m
        deltas = problem.depth_offsets(x)
        res = np.empty(n_rows)
        jac = np.zeros((n_rows, n_par))
        for i, (s, u, iw) in enumerate(zip(depth, speed, inv_err)):
            s = s + deltas[i]
            w, d_p, d_lnk, d_c, d_f0 = _w_and_grad(s, ps[i], kappa, c, grav, m)
            um = np.sqrt(np.maximum(w, 0.0))
            rows = slice(offsets[i], offsets[i + 1])
            res[rows] = (um - u) * iw
            with np.errstate(divide="ignore", invalid="ignore"):
                factor = np.where(um > 0, iw / (2.0 * um), 0.0)
            col = 0
            jac[rows, col] = d_lnk * factor
            col += 1
            if problem.inertial:
                jac[rows, col] = d_c * factor
                col += 1
            if problem.with_f0:
                jac[rows, col] = d_f0 * factor
                col += 1
            jac[rows, col + i] = d_p * factor
            if problem.offsets:
                # Eq. 1 in depth: (1/2) dw/ds = grav - c w - kappa s
                d_delta = 2.0 * (grav - c * w - kappa * s)
                jac[rows, col + problem.n_trials + i] = d_delta * factor
                row = offsets[-1] + i
                res[row] = deltas[i] * prior[i]
                jac[row, col + problem.n_trials + i] = prior[i]
        return res, jac

    cache = {}

    def evaluate(x, part: int):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            # A trial step far out (a large negative c = 1/d1 makes exp(2|c|s)
            # overflow) gives inf/NaN residuals; Levenberg-Marquardt rejects
            # such a step and shrinks it, so the overflow is expected there
            # and must not reach the user as a warning.
            with np.errstate(over="ignore", invalid="ignore"):
                cache[key] = model(x)
        return cache[key][part]

    def fun(x):
        return evaluate(x, 0)

    def jac(x):
        return evaluate(x, 1)

    scale = _x_scale(problem, trials, m, g)
    result = least_squares(fun, x0, jac=jac, x_scale=scale, method="lm", xtol=1e-12,
                           ftol=1e-12, gtol=1e-12, max_nfev=2000)
    return result, sizes


def _x_scale(problem: Problem, trials: list[Trial], m: float, g: float) -> np.ndarray:
    length = max(max(float(np.max(np.abs(t.depth))) for t in trials), 1e-6)
    scale = [1.0]
    if problem.inertial:
        scale.append(1.0 / length)
    if problem.with_f0:
        scale.append(m * g)
    for t in trials:
        scale.append(max(float(np.max(t.speed)) ** 2, g * length))
    if problem.offsets:
        scale += [float(t.depth_err) for t in trials]
    return np.array(scale)


# --- serially correlated noise: a model of it fitted to a fit's residuals -----------------

_MAX_LAG_FRACTION = 0.25


def _toeplitz_times(acov: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``Gamma @ x`` for the symmetric Toeplitz matrix of autocovariances ``acov`` (lag 0..n-1)."""
    n = x.shape[0]
    kernel = np.concatenate([acov, [0.0], acov[1:][::-1]])
    spectrum = np.fft.rfft(kernel)
    shape = (-1,) + (1,) * (x.ndim - 1)
    return np.fft.irfft(np.fft.rfft(x, 2 * n, axis=0) * spectrum.reshape(shape), 2 * n, axis=0)[:n]


def _lag_sums(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    """``sum_t a[t, j] b[t + l, j]`` summed over columns j, for lags l = 0..max_lag."""
    n = a.shape[0]
    fa = np.fft.rfft(a, 2 * n, axis=0)
    fb = np.fft.rfft(b, 2 * n, axis=0)
    out = np.fft.irfft(np.conj(fa) * fb, 2 * n, axis=0)[: max_lag + 1]
    return out.sum(axis=1) if out.ndim > 1 else out


@dataclass(frozen=True)
class CorrelatedNoise:
    """Stationary noise: white plus a sum of exponentially correlated parts.

    ``acov(l) = white_var [l == 0] + sum_i corr_var[i] exp(-l / corr_samples[i])``
    in the data's own units (before weighting), ``l`` in samples.
    """

    white_var: float
    corr_var: tuple
    corr_samples: tuple

    def acov(self, n: int) -> np.ndarray:
        lags = np.arange(n, dtype=float)
        out = np.zeros(n)
        for var, length in zip(self.corr_var, self.corr_samples):
            out += var * np.exp(-lags / max(length, 1e-12))
        out[0] += self.white_var
        return out

    def times(self, x: np.ndarray, start: int = 0) -> np.ndarray:
        """``Gamma @ x`` for ``x.shape[0]`` consecutive samples (stationary: ``start`` is not used)."""
        return _toeplitz_times(self.acov(x.shape[0]), x)


_LENGTH_GRID = 20


def fit_correlated_noise(jac: np.ndarray, residual: np.ndarray, weights: np.ndarray) -> CorrelatedNoise:
    """White + two exponential components whose *fit residuals* match the observed ones.

    The residuals of a least-squares fit are ``r = (I - H) W e`` (``W`` the
    weights, ``H`` the hat matrix of the weighted Jacobian): the fit absorbs
    the noise components that look like a change of its parameters, which
    for slowly wandering noise is most of it, so the residuals' own
    autocorrelation understates what the parameters felt. Here the model's
    *expected* residual lag sums ``E sum_t r_t r_{t+l} = s_l((I-H) W Gamma W (I-H))``
    (linear in the variances for fixed correlation lengths) are fitted to
    the observed ones over lags ``0 .. n/4`` by non-negative least squares,
    scanning a short and a long correlation length on a geometric grid.
    """
    from scipy.optimize import nnls

    n, _ = jac.shape
    max_lag = max(int(_MAX_LAG_FRACTION * n), 2)
    u, sv, _ = np.linalg.svd(jac, full_matrices=False)
    q = u[:, sv > sv[0] * 1e-10] if sv.size and sv[0] > 0 else u[:, :0]
    w = np.asarray(weights, dtype=float)
    observed = _lag_sums(residual, residual, max_lag)
    ww = _lag_sums(w, w, max_lag)
    size = 2 * n
    fq = np.fft.rfft(q, size, axis=0)
    fwq = np.fft.rfft(w[:, None] * q, size, axis=0)

    def expected(acov):
        # lag sums of (I - H) W Gamma W (I - H), H = q q': s_l(Sigma) - s_l(H Sigma)
        # - s_l(Sigma H) + s_l(H Sigma H), each a sum over columns of cross-correlations
        kernel = np.fft.rfft(np.concatenate([acov, [0.0], acov[1:][::-1]]))
        p = w[:, None] * np.fft.irfft(fwq * kernel[:, None], size, axis=0)[:n]  # Sigma q
        fp = np.fft.rfft(p, size, axis=0)
        fqc = fq @ (q.T @ p)                                                    # FFT of q (q' Sigma q)
        cross = (np.conj(fq) * fp + np.conj(fp) * fq - np.conj(fqc) * fq).sum(axis=1)
        return acov[: max_lag + 1] * ww - np.fft.irfft(cross, size)[: max_lag + 1]

    white = np.zeros(n)
    white[0] = 1.0
    lengths = np.geomspace(1.0, max(n / 2.0, 2.0), _LENGTH_GRID)
    columns = [expected(white)] + [expected(np.exp(-np.arange(n) / length)) for length in lengths]
    scale = np.maximum([np.abs(col).max() for col in columns], 1e-300)
    columns = [col / sc for col, sc in zip(columns, scale)]
    best = None
    for i in range(len(lengths)):
        for j in range(i, len(lengths)):
            pick = [0, 1 + i] + ([1 + j] if j > i else [])
            coef, rnorm = nnls(np.column_stack([columns[k] for k in pick]), observed)
            if best is None or rnorm < best[0]:
                best = (rnorm, pick, coef)
    _, pick, coef = best
    coef = coef / scale[pick]
    return CorrelatedNoise(float(coef[0]), tuple(float(c) for c in coef[1:]),
                           tuple(float(lengths[k - 1]) for k in pick[1:]))


def correlated_covariance(jac: np.ndarray, weights: np.ndarray, noise, start: int = 0) -> np.ndarray:
    """Parameter covariance of weighted least squares under ``noise`` (a sandwich).

    ``B J' W Gamma W J B`` with ``B = (J'J)^-1`` (column-equilibrated), ``J``
    the weighted Jacobian and ``Gamma`` the noise's covariance (a
    ``CorrelatedNoise`` or ``TrackNoise``: anything with ``times(x, start)``)
    over the fitted samples, the first of which is track sample ``start``.
    """
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    scaled = jac / norms
    bread = np.linalg.pinv(scaled.T @ scaled)
    w = np.asarray(weights, dtype=float)
    meat = scaled.T @ (w[:, None] * noise.times(w[:, None] * scaled, start))
    return (bread @ meat @ bread) / np.outer(norms, norms)
