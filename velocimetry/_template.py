"""The accurate estimator: maximum-likelihood fit of a periodic stripe template.

Each frame's flattened profile F_i(x) is modelled as
``alpha_i + beta_i * M(x - d_i)`` with a template
``M(u) = Re sum_{h=0..H} c_h exp(2 pi i h u / p)`` shared by all frames and
fixed to the image grid. Its harmonics above the Nyquist frequency are
resolved because, with a non-integer pitch or with motion, the frames sample
the period at many sub-pixel phases. Gauss-Newton on (alpha_i, beta_i, d_i)
is the maximum-likelihood estimate under white Gaussian noise and reaches
the Cramer-Rao bound; measuring every frame against the same template (not
against the previous frame) keeps errors from accumulating.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

_SQRT_2PI = np.sqrt(2.0 * np.pi)

_CHUNK = 1024


@dataclass(frozen=True)
class Template:
    """Complex harmonic coefficients ``c`` (H+1,) of the template, pitch in px."""

    coefficients: np.ndarray
    pitch_px: float

    @property
    def harmonics(self) -> int:
        return self.coefficients.size - 1

    def evaluate(self, shift_px: np.ndarray, x: np.ndarray):
        """Template at x - d for each frame, and its derivative with respect to d."""
        h = np.arange(self.harmonics + 1)
        return _model(self, np.asarray(shift_px, dtype=float), np.exp(2j * np.pi * np.outer(h, x) / self.pitch_px))

    def peak_to_peak(self) -> float:
        """Peak-to-peak contrast of the template over one period."""
        u = np.linspace(0.0, self.pitch_px, 512, endpoint=False)
        h = np.arange(self.harmonics + 1)
        values = np.real(np.exp(2j * np.pi * np.outer(u, h) / self.pitch_px) @ self.coefficients)
        return float(values.max() - values.min())


def centred_x(length: int) -> np.ndarray:
    """Row coordinate with its origin at the profile's centre."""
    return np.arange(length) - (length - 1) / 2.0


def fit_template(
    flat: np.ndarray, shift_px: np.ndarray, weights: np.ndarray, pitch_px: float, harmonics: int
) -> Template:
    """Linear least-squares Fourier-series template from frames at known shifts.

    A tiny curvature penalty (~h^4) keeps harmonics that the sampled phases
    do not constrain (integer pitch without motion) at zero instead of
    undetermined.
    """
    h = np.arange(1, harmonics + 1)
    x = centred_x(flat.shape[1])
    theta = (2.0 * np.pi / pitch_px) * (x[None, :] - shift_px[:, None]).ravel()
    ht = np.outer(theta, h)
    design = np.concatenate([np.ones((theta.size, 1)), np.cos(ht), np.sin(ht)], axis=1)
    w = np.broadcast_to(weights, flat.shape).ravel()
    normal = design.T @ (design * w[:, None])
    rhs = design.T @ (flat.ravel() * w)
    scale = np.trace(normal) / normal.shape[0]
    penalty = np.concatenate([[0.0], (h / max(harmonics, 1)) ** 4, (h / max(harmonics, 1)) ** 4])
    normal[np.diag_indices_from(normal)] += 1e-7 * scale * penalty
    solution = np.linalg.solve(normal, rhs)
    coefficients = np.empty(harmonics + 1, dtype=complex)
    coefficients[1:] = solution[1 : harmonics + 1] - 1j * solution[harmonics + 1 :]
    coefficients[0] = 0.0  # the level belongs to the per-frame offset
    return Template(coefficients, float(pitch_px))


@dataclass(frozen=True)
class Refined:
    """Per-frame result of the template fit."""

    shift_px: np.ndarray  # (n,) pattern shift toward larger rows
    shift_err_px: np.ndarray  # (n,) 1-sigma from the residual noise (sandwich form)
    offset: np.ndarray  # (n, K+1) Legendre coefficients of the additive illumination
    gain: np.ndarray  # (n, K+1) Legendre coefficients of the stripe gain
    noise: np.ndarray  # (n,) residual rms of the profile
    stretch: tuple = (0.0, 0.0)  # pooled (sum x*tilt*r, sum (x*tilt)^2): pitch error estimate


def legendre_basis(length: int, order: int) -> np.ndarray:
    """(order+1, length) Legendre polynomials on the profile, in [-1, 1]."""
    s = np.linspace(-1.0, 1.0, length)
    return np.polynomial.legendre.legvander(s, order).T


def _model(template: Template, shift_px: np.ndarray, basis: np.ndarray):
    """Template at x - d for each frame, and its derivative with respect to d."""
    h = np.arange(template.harmonics + 1)
    k = 2.0 * np.pi * h / template.pitch_px
    rotated = template.coefficients[None, :] * np.exp(-1j * np.outer(shift_px, k))
    model = np.real(rotated @ basis)
    slope = np.real((rotated * (-1j * k)[None, :]) @ basis)
    return model, slope


def _normal(model, tilt, w, legendre, pairs):
    """J^T diag(w) J per frame for J = [P_a, P_a * model, tilt], by matrix products."""
    m = model.shape[0]
    q = legendre.shape[0]
    npar = 2 * q + 1
    out = np.empty((m, npar, npar))
    out[:, :q, :q] = (pairs @ w).reshape(q, q)[None]
    pm = ((model * w) @ pairs.T).reshape(m, q, q)
    out[:, :q, q : 2 * q] = pm
    out[:, q : 2 * q, :q] = pm
    out[:, q : 2 * q, q : 2 * q] = ((model * model * w) @ pairs.T).reshape(m, q, q)
    ps = (tilt * w) @ legendre.T
    pms = (model * tilt * w) @ legendre.T
    out[:, :q, -1] = out[:, -1, :q] = ps
    out[:, q : 2 * q, -1] = out[:, -1, q : 2 * q] = pms
    out[:, -1, -1] = (tilt * tilt) @ w
    return out


def _gradient(model, tilt, resid, w, legendre):
    """J^T diag(w) r per frame."""
    rw = resid * w
    return np.concatenate([rw @ legendre.T, (rw * model) @ legendre.T, np.sum(rw * tilt, axis=1)[:, None]], axis=1)


def refine(
    data: np.ndarray,
    shift_px: np.ndarray,
    weights: np.ndarray,
    template: Template,
    *,
    steps: int = 3,
    illumination_order: int = 2,
    start: Refined | None = None,
) -> Refined:
    """Gauss-Newton fit of ``offset(x) + gain(x) * M(x - d)`` to every profile.

    ``offset`` and ``gain`` are Legendre polynomials of degree
    ``illumination_order`` (uneven light and flicker are fitted, not biased),
    ``d`` the shift; ``data`` are profiles divided by their mean level.
    """
    n, length = data.shape
    x = centred_x(length)
    def evaluate(d):
        return template.evaluate(d, x)

    legendre = legendre_basis(length, illumination_order)
    q = illumination_order + 1
    npar = 2 * q + 1
    max_step = template.pitch_px / (4.0 * max(template.harmonics, 1))
    w = weights
    sum_w = w.sum()
    eff = sum_w**2 / np.sum(w**2)
    out_d = np.array(shift_px, dtype=float)
    out_err = np.empty(n)
    out_noise = np.empty(n)
    if start is None:
        out_offset = np.zeros((n, q))
        out_offset[:, 0] = 1.0
        out_gain = np.zeros((n, q))
        out_gain[:, 0] = 1.0
    else:
        out_offset, out_gain = start.offset.copy(), start.gain.copy()
    ridge = 1e-12 * np.eye(npar)
    pairs = (legendre[:, None, :] * legendre[None, :, :]).reshape(q * q, length)
    stretch_num = stretch_den = 0.0
    for first in range(0, n, _CHUNK):
        sl = slice(first, min(first + _CHUNK, n))
        profile = data[sl]
        d = out_d[sl].copy()
        offset, gain = out_offset[sl], out_gain[sl]
        for step_no in range(steps + 1):
            model, slope = evaluate(d)
            tilt = (gain @ legendre) * slope
            resid = profile - offset @ legendre - (gain @ legendre) * model
            normal = _normal(model, tilt, w, legendre, pairs) + ridge
            if step_no == steps:
                break
            grad = _gradient(model, tilt, resid, w, legendre)
            step = np.linalg.solve(normal, grad[..., None])[..., 0]
            offset = offset + step[:, :q]
            gain = gain + step[:, q : 2 * q]
            d += np.clip(step[:, -1], -max_step, max_step)
        xt = tilt * (x * w)[None, :]
        stretch_num += float(np.sum(xt * resid))
        stretch_den += float(np.sum(xt * tilt * x[None, :]))
        meat = _normal(model, tilt, w**2, legendre, pairs)
        inv = np.linalg.inv(normal)
        sigma2 = (resid**2) @ w / (sum_w * (1.0 - npar / eff))
        cov_dd = np.einsum("mi,mij,mj->m", inv[:, -1, :], meat, inv[:, -1, :])
        out_d[sl] = d
        out_err[sl] = np.sqrt(np.maximum(cov_dd * sigma2, 0.0))
        out_offset[sl], out_gain[sl] = offset, gain
        out_noise[sl] = np.sqrt(sigma2)
    return Refined(out_d, out_err, out_offset, out_gain, out_noise, (stretch_num, stretch_den))


def unlit(data: np.ndarray, offset: np.ndarray, gain: np.ndarray):
    """Profiles with the fitted illumination removed, and their weights' scale.

    Returns ``(data - offset(x)) / gain(x)`` and ``gain(x)^2`` (inverse
    variance factor), for fitting the template.
    """
    legendre = legendre_basis(data.shape[1], offset.shape[1] - 1)
    gain_x = gain @ legendre
    safe = np.where(np.abs(gain_x) > 1e-9, gain_x, 1e-9)
    return (data - offset @ legendre) / safe, gain_x**2


def tukey(length: int, taper_px: float) -> np.ndarray:
    """Flat weights with cosine tapers ``taper_px`` long at both ends."""
    w = np.ones(length)
    n_taper = int(min(max(taper_px, 0.0), length / 2.0))
    if n_taper > 0:
        ramp = 0.5 - 0.5 * np.cos(np.pi * (np.arange(n_taper) + 0.5) / n_taper)
        w[:n_taper] = ramp
        w[length - n_taper :] = ramp[::-1]
    return w


@dataclass(frozen=True)
class SquareTemplate:
    """Printed stripes in closed form: a square wave (white fraction ``duty``),
    Gaussian-soft edges (``edge_sigma_px``), integrated exactly over the pixel.

    Centred on a white stripe and zero-mean, so its fundamental has zero
    phase like the Fourier template's origin. Used when the pitch is
    (near) integer and a learned template would be degenerate; being exact
    it has no truncated harmonics to alias (sharp edges included).
    """

    pitch_px: float
    duty: float
    edge_sigma_px: float

    @property
    def harmonics(self) -> int:
        # sets the Gauss-Newton step limit: the finest scale is the edge
        return int(max(4, np.ceil(self.pitch_px / max(self.edge_sigma_px, 0.25) / 2)))

    def _neighbours(self):
        """Periods whose edges can reach the centred period (others cancel)."""
        reach = 0.5 * self.pitch_px + 1.0 + 8.0 * self.edge_sigma_px
        k = int(np.ceil(reach / self.pitch_px))
        return range(-k, k + 1)

    def _edges(self, t):
        """Cumulative integral of the white fraction about the centred period."""
        p, half = self.pitch_px, 0.5 * self.duty * self.pitch_px
        sigma = max(self.edge_sigma_px, 1e-4)
        total = np.zeros_like(t)
        for k in self._neighbours():
            for edge, sign in ((k * p - half, 1.0), (k * p + half, -1.0)):
                z = (t - edge) / sigma
                total += sign * sigma * (z * ndtr(z) + np.exp(-0.5 * z * z) / _SQRT_2PI)
        return total

    def _white(self, t):
        p, half = self.pitch_px, 0.5 * self.duty * self.pitch_px
        sigma = max(self.edge_sigma_px, 1e-4)
        total = np.zeros_like(t)
        for k in self._neighbours():
            total += ndtr((t - (k * p - half)) / sigma) - ndtr((t - (k * p + half)) / sigma)
        return total

    def exact(self, u: np.ndarray):
        """Zero-mean template at centred phase ``u`` and its derivative in u."""
        model = self._edges(u + 0.5) - self._edges(u - 0.5) - self.duty
        return model, self._white(u + 0.5) - self._white(u - 0.5)

    @functools.cached_property
    def _table(self):
        """The exact template on a 1/256-px grid over one period (for interpolation)."""
        p = self.pitch_px
        grid = np.linspace(-0.5 * p, 0.5 * p, int(np.ceil(p * 256)) + 1)
        model, slope = self.exact(grid)
        return grid, model, slope

    def evaluate(self, shift_px: np.ndarray, x: np.ndarray):
        """Template at x - d and its derivative with respect to d."""
        p = self.pitch_px
        u = x[None, :] - np.asarray(shift_px, dtype=float)[:, None]
        u = np.mod(u + 0.5 * p, p) - 0.5 * p
        grid, model, slope = self._table
        return np.interp(u, grid, model), -np.interp(u, grid, slope)

    def peak_to_peak(self) -> float:
        values, _ = self.evaluate(np.zeros(1), np.linspace(-self.pitch_px / 2, self.pitch_px / 2, 513))
        return float(values.max() - values.min())


def fit_square_template(data, shift_px, weights, pitch_px, *, steps=3, illumination_order=2, maxiter=80):
    """Duty and edge softness of :func:`square_template` by least squares over frames."""
    from scipy import optimize

    def cost(params):
        duty = float(np.clip(params[0], 0.02, 0.98))
        sigma = float(abs(params[1]))
        template = SquareTemplate(float(pitch_px), duty, sigma)
        fit = refine(data, shift_px, weights, template, steps=steps, illumination_order=illumination_order)
        return float(np.mean(fit.noise**2))

    best = min(((cost((d0, s0)), (d0, s0)) for d0 in (0.3, 0.5, 0.7) for s0 in (0.1, 0.6)))[1]
    result = optimize.minimize(cost, best, method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-12, "maxiter": maxiter})
    duty = float(np.clip(result.x[0], 0.02, 0.98))
    return SquareTemplate(float(pitch_px), duty, float(abs(result.x[1]))), duty, float(abs(result.x[1]))


@dataclass(frozen=True)
class RodMapTemplate:
    """A periodic template plus a map of the rod's own irregularities.

    ``irregularity`` is sampled on ``grid`` (rod coordinate s = x - d, px):
    the printing errors of this particular rod, learned from the aligned
    residuals of all frames (the rod is rigid, so they move with it).
    Measuring against the rod's real pattern removes the position error the
    irregularities cause against an ideal periodic template.
    """

    base: object
    grid: np.ndarray
    irregularity: np.ndarray

    @property
    def pitch_px(self) -> float:
        return self.base.pitch_px

    @property
    def harmonics(self) -> int:
        return self.base.harmonics

    def peak_to_peak(self) -> float:
        return self.base.peak_to_peak()

    def evaluate(self, shift_px: np.ndarray, x: np.ndarray):
        model, slope = self.base.evaluate(shift_px, x)
        u = x[None, :] - np.asarray(shift_px, dtype=float)[:, None]
        gradient = np.gradient(self.irregularity, self.grid)
        return model + np.interp(u, self.grid, self.irregularity), slope - np.interp(u, self.grid, gradient)


def rod_map(data, refined: Refined, template, *, step_px: float = 0.25, shrink: float = 20.0):
    """Add the mean aligned residual (in rod coordinates) to ``template``.

    Bins with few samples are shrunk toward zero (``cnt / (cnt + shrink)``),
    so a frame does not learn its own noise where the rod was seen rarely.
    """
    n, length = data.shape
    x = centred_x(length)
    legendre = legendre_basis(length, refined.offset.shape[1] - 1)
    model, _ = template.evaluate(refined.shift_px, x)
    gain_x = refined.gain @ legendre
    resid = (data - refined.offset @ legendre - gain_x * model) / np.where(np.abs(gain_x) > 1e-9, gain_x, 1e-9)
    s = x[None, :] - refined.shift_px[:, None]
    low = float(np.floor(s.min())) - 1.0
    index = np.floor((s - low) / step_px).astype(np.int64).ravel()
    size = int(index.max()) + 2
    sums = np.bincount(index, weights=resid.ravel(), minlength=size)
    counts = np.bincount(index, minlength=size)
    added = sums / (counts + shrink)
    grid = low + (np.arange(size) + 0.5) * step_px
    if isinstance(template, RodMapTemplate):
        previous = np.interp(grid, template.grid, template.irregularity, left=0.0, right=0.0)
        return RodMapTemplate(template.base, grid, previous + added)
    return RodMapTemplate(template, grid, added)
