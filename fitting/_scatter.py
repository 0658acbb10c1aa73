"""Seeded "non-circular" truth: k and d1 scattered about the scaling laws.

A synthetic campaign whose true k and d1 *are* the scaling laws (Eqs. 9-10)
gives back the laws' exponents to four digits, which shows only that the
pipeline is self-consistent. Real materials scatter about the laws: in the
paper's Figs. 3 and 4 the points of ``d1/Dp'`` and ``k Dp'/(m g)`` lie about
the gray power laws with a spread of roughly 10-20% (read off the log-log
plots, which span about two decades in rho_p/rho_g; the paper tabulates no
residuals). :func:`scattered_drag` draws each projectile/medium pair's k and
d1 from lognormal distributions about the laws, median on the law, with
default log-standard deviations 0.10 (k) and 0.15 (d1, the less well
collapsed of the two panels).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from ._constants import G_CM_S2
from ._materials import MEDIA, PROJECTILES, Medium, Projectile, _resolve, predict_drag

__all__ = ["DragTruth", "scattered_drag", "K_SCATTER", "D1_SCATTER"]

K_SCATTER = 0.10
"""Default log-standard deviation of k about Eq. 10 (about 10%)."""
D1_SCATTER = 0.15
"""Default log-standard deviation of d1 about Eq. 9 (about 15%)."""


@dataclass(frozen=True)
class DragTruth:
    """True drag parameters of one projectile/medium pair, scattered about the laws.

    Attributes
    ----------
    k : float, g/s^2
    d1 : float, cm
    k_law, d1_law : float
        The scaling laws' values (``predict_drag``), g/s^2 and cm.
    k_factor, d1_factor : float
        ``k / k_law`` and ``d1 / d1_law`` (lognormal, median 1).
    k_scatter, d1_scatter : float
        Log-standard deviations used.
    seed : int
        The campaign seed the pair's draw was derived from.
    """

    k: float
    d1: float
    k_law: float
    d1_law: float
    k_factor: float
    d1_factor: float
    k_scatter: float
    d1_scatter: float
    seed: int

    def to_dict(self) -> dict:
        """Plain dict of the fields."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def _pair_key(projectile: Projectile, medium: Medium) -> int:
    """A stable 32-bit key of the pair (its names), independent of any other pair."""
    text = f"{projectile.name}|{projectile.diameter_cm!r}|{medium.name}".encode()
    return zlib.crc32(text)


def _check_scatter(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"`{name}` must be a real number, got {type(value).__name__}")
    value = float(value)
    if not (math.isfinite(value) and 0.0 <= value <= 2.0):
        raise ValueError(f"`{name}` must be in [0, 2] (a log-standard deviation), got {value!r}")
    return value


def scattered_drag(projectile, medium, *, seed: int, k_scatter: float = K_SCATTER,
                   d1_scatter: float = D1_SCATTER, g=G_CM_S2) -> DragTruth:
    """k and d1 of a projectile/medium pair drawn lognormally about the scaling laws.

    Parameters
    ----------
    projectile : Projectile or str
        A projectile or a key of ``PROJECTILES``.
    medium : Medium or str
        A medium or a key of ``MEDIA``.
    seed : int
        Campaign seed (>= 0). Each pair's draw comes from ``(seed, pair)``,
        so a pair gets the same k and d1 whatever other pairs are drawn and
        in whatever order; different pairs are independent.
    k_scatter, d1_scatter : float
        Log-standard deviations (default 0.10 and 0.15, module docstring):
        ``k = k_law exp(k_scatter N(0,1))``, likewise d1; 0 gives the laws.
    g : float, cm/s^2

    Returns
    -------
    DragTruth

    Raises
    ------
    ValueError
        For a negative seed or a scatter outside [0, 2], and the errors of
        :func:`predict_drag`.

    Examples
    --------
    >>> truth = scattered_drag("wood_ball", "glass_beads", seed=0)
    >>> k_law, d1_law = predict_drag("wood_ball", "glass_beads")
    >>> bool(np.isclose(truth.k, k_law * truth.k_factor) and truth.k_law == k_law)
    True
    >>> scattered_drag("wood_ball", "glass_beads", seed=0, k_scatter=0, d1_scatter=0).k == k_law
    True
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"`seed` must be a non-negative integer, got {seed!r}")
    k_scatter = _check_scatter(k_scatter, "k_scatter")
    d1_scatter = _check_scatter(d1_scatter, "d1_scatter")
    projectile = _resolve(projectile, PROJECTILES, Projectile, "projectile")
    medium = _resolve(medium, MEDIA, Medium, "medium")
    k_law, d1_law = predict_drag(projectile, medium, g=g)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _pair_key(projectile, medium)]))
    normal_k, normal_d1 = rng.standard_normal(2)
    k_factor = math.exp(k_scatter * float(normal_k))
    d1_factor = math.exp(d1_scatter * float(normal_d1))
    return DragTruth(k=k_law * k_factor, d1=d1_law * d1_factor, k_law=k_law, d1_law=d1_law,
                     k_factor=k_factor, d1_factor=d1_factor, k_scatter=k_scatter,
                     d1_scatter=d1_scatter, seed=int(seed))
