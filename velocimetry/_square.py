"""A closed-form template of printed stripes, for (near) integer pitch.

With an integer pitch the rows sample only a few phases of the period, and a
template learned from the frames could absorb any one-pixel-periodic warp of
the positions (peak locking). A physical model, a square wave with soft edges
integrated over the pixel, has no such freedom.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from ._template import refine

_SQRT_2PI = np.sqrt(2.0 * np.pi)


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
    """A :class:`SquareTemplate` whose duty and edge softness minimise the residual.

    Nelder-Mead over (duty, edge sigma) from the best of six starts; each
    cost is the mean squared residual of a Gauss-Newton fit of every frame
    in ``data`` (profiles divided by their level) to the template.

    Returns
    -------
    template, duty, edge_sigma_px
    """
    from scipy import optimize

    def cost(params):
        duty = float(np.clip(params[0], 0.02, 0.98))
        sigma = float(abs(params[1]))
        template = SquareTemplate(float(pitch_px), duty, sigma)
        fit = refine(data, shift_px, weights, template, steps=steps, illumination_order=illumination_order)
        return float(np.mean(fit.noise**2))

    best = min((cost((d0, s0)), (d0, s0)) for d0 in (0.3, 0.5, 0.7) for s0 in (0.1, 0.6))[1]
    result = optimize.minimize(cost, best, method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-12, "maxiter": maxiter})
    duty = float(np.clip(result.x[0], 0.02, 0.98))
    return SquareTemplate(float(pitch_px), duty, float(abs(result.x[1]))), duty, float(abs(result.x[1]))
