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

from dataclasses import dataclass

import numpy as np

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
