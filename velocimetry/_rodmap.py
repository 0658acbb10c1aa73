"""The rod's own print irregularities, learned from the aligned residuals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._template import Refined, centred_x, legendre_basis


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
