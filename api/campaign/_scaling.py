"""The power laws of the paper's Figs. 3 and 4 from joint fits of projectile+medium groups.

The exponents come from ``fitting.scaling_exponents``; this module arranges
the groups' scaled drag parameters into the figures' panels. The power laws
are fitted unweighted, their errors set by the groups' scatter about them:
materials scatter about the laws by 10-20 % (the paper's Figs. 3-4; the
demo's drawn truths by ``fitting.K_SCATTER``/``D1_SCATTER``), far more than
a joint fit's error (0.01-1 %), so weighting by the fits' errors would let
the most precise groups set the exponents and understate their errors.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.stats import t as student_t

import fitting

PAPER_EXPONENTS = {
    "d1_vs_density": 1.0,
    "k_vs_density": -0.5,
    "d1_vs_mu": -1.0,
    "k_vs_mu": 1.0,
}
"""The paper's power-law exponents (Eqs. 9 and 10)."""

EXPONENT_FIELDS = {
    "d1_vs_density": "d1_rho_exponent",
    "k_vs_density": "k_rho_exponent",
    "d1_vs_mu": "d1_mu_exponent",
    "k_vs_mu": "k_mu_exponent",
}
"""Panel name -> the ``fitting.ScalingFit`` field holding its exponent."""

SCALING_LABELS = {
    "d1_vs_density": "d1/Dp' vs rho_p/rho_g",
    "k_vs_density": "k Dp'/(m g) vs rho_p/rho_g",
    "d1_vs_mu": "(d1/Dp')(rho_g/rho_p) vs mu",
    "k_vs_mu": "(k Dp'/(m g))(rho_p/rho_g)^1/2 vs mu",
}

COVERAGE = 0.9973
"""Coverage of the exponents' intervals (that of +/-3 sigma for a normal error)."""

DENSITY_SERIES_MEDIUM = "glass_beads"
"""Medium in which the projectile density is varied (Fig. 3)."""


@dataclass(frozen=True)
class ScalingPanel:
    """One panel of Figs. 3-4: the groups' scaled parameter against x, with its power law.

    ``exponent`` (and its error) is the one of ``fitting.scaling_exponents``
    for this variable; the line is ``prefactor * x**exponent`` with the other
    variable held at the panel's value (mu of the density series; the paper's
    density scaling divided out of the friction series).
    """

    name: str
    exponent: float
    exponent_err: float
    prefactor: float
    paper_exponent: float
    x: np.ndarray
    y: np.ndarray
    y_err: np.ndarray
    labels: tuple[str, ...]
    projectiles: tuple[str | None, ...] = ()
    effective_diameters_cm: tuple[float, ...] = ()
    dof: int = 0
    """Degrees of freedom of the power-law fit (groups - fitted coefficients)."""
    media: tuple[str | None, ...] = ()
    """Each point's medium (its colour in the figures)."""
    synthetic: tuple[bool, ...] = ()
    """Whether each point's group has synthetic-camera trials (marked in the figures)."""

    def interval(self, coverage: float = COVERAGE) -> tuple[float, float]:
        """Two-sided ``coverage`` interval of the exponent: Student's t with ``dof``.

        The error comes from the groups' scatter (a few groups, so few
        degrees of freedom): the normal 3-sigma width would understate it.
        NaN bounds without degrees of freedom.
        """
        if self.dof < 1 or not math.isfinite(self.exponent_err):
            return (math.nan, math.nan)
        half = float(student_t.ppf(0.5 + coverage / 2.0, self.dof)) * self.exponent_err
        return (self.exponent - half, self.exponent + half)


def _scaling_record(group) -> dict:
    first = group.first
    return {
        "k": group.k, "d1": group.d1, "k_err": group.k_err, "d1_err": group.d1_err,
        "mass_g": first.mass_g, "effective_diameter_cm": first.effective_diameter_cm,
        "density_g_cm3": first.density_g_cm3, "medium_density_g_cm3": first.medium_density_g_cm3,
        "mu": first.mu,
    }


def scaling_fits(groups: list) -> dict[str, ScalingPanel]:
    """The four panels of Figs. 3 and 4 from the groups' joint fits.

    The exponents come from one unweighted ``fitting.scaling_exponents`` fit
    over all groups (d1/Dp' and k Dp'/(m g) against rho_p/rho_g and mu
    together; errors from the scatter, module docstring). With as many
    groups as coefficients there is no scatter to measure: the fit is then
    weighted by the groups' errors, whose propagation is all the error
    given (a lower bound; ``ScalingPanel.interval`` is NaN there).
    Density panels show the glass-bead groups; friction panels show every
    group, scaled by the paper's density dependence (rho_g/rho_p for d1,
    (rho_p/rho_g)^1/2 for k). Panels without enough groups are left out.
    """

    usable = [g for g in groups if math.isfinite(g.d1) and g.d1 > 0 and g.k > 0]
    if len(usable) < 2:
        return {}
    records = [_scaling_record(g) for g in usable]
    varies_mu = len({round(g.first.mu, 12) for g in usable}) > 1
    dof = len(usable) - (3 if varies_mu else 2)
    weighted = dof < 1 and all(
        r["k_err"] > 0 and r["d1_err"] > 0 and math.isfinite(r["k_err"] + r["d1_err"])
        for r in records)
    if not weighted:  # unweighted: the scatter sets the errors
        for r in records:
            r["k_err"] = r["d1_err"] = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # one medium: the mu exponents are NaN, said below
        try:
            fit = fitting.scaling_exponents(records)
        except ValueError:
            return {}
    panels: dict[str, ScalingPanel] = {}
    beads = [g for g in usable if g.medium == DENSITY_SERIES_MEDIUM]
    mu_beads = beads[0].first.mu if beads else math.nan

    def _panel(name, members, x, y, y_err, exponent, exponent_err, prefactor):
        x, y, y_err = (np.asarray(v, dtype=float) for v in (x, y, y_err))
        if np.unique(x).size < 2 or not math.isfinite(exponent):
            return
        panels[name] = ScalingPanel(
            name=name, exponent=float(exponent), exponent_err=float(exponent_err),
            prefactor=float(prefactor), paper_exponent=PAPER_EXPONENTS[name],
            x=x, y=y, y_err=y_err,
            labels=tuple(g.projectile if name.endswith("density") else g.medium
                         for g in members),
            projectiles=tuple(g.projectile for g in members),
            effective_diameters_cm=tuple(g.first.effective_diameter_cm for g in members),
            dof=dof,
            media=tuple(g.medium for g in members),
            synthetic=tuple(bool(getattr(g, "n_synthetic", 0)) for g in members),
        )

    def _times_mu(prefactor, mu_exponent, mu):
        return prefactor * (mu**mu_exponent if math.isfinite(mu_exponent) else 1.0)

    se = fit.stderr
    if beads:
        _panel("d1_vs_density", beads, [g.density_ratio for g in beads],
               [g.d1_scaled for g in beads],
               [g.d1_err / g.first.effective_diameter_cm for g in beads],
               fit.d1_rho_exponent, se["d1_rho_exponent"],
               _times_mu(fit.d1_prefactor, fit.d1_mu_exponent, mu_beads))
        _panel("k_vs_density", beads, [g.density_ratio for g in beads],
               [g.k_scaled for g in beads],
               [g.k_scaled * g.k_err / g.k for g in beads],
               fit.k_rho_exponent, se["k_rho_exponent"],
               _times_mu(fit.k_prefactor, fit.k_mu_exponent, mu_beads))
    d1_mu = [g.d1_scaled / g.density_ratio for g in usable]
    k_mu = [g.k_scaled * math.sqrt(g.density_ratio) for g in usable]
    _panel("d1_vs_mu", usable, [g.first.mu for g in usable], d1_mu,
           [v * g.d1_err / g.d1 for v, g in zip(d1_mu, usable)],
           fit.d1_mu_exponent, se["d1_mu_exponent"], fit.d1_prefactor)
    _panel("k_vs_mu", usable, [g.first.mu for g in usable], k_mu,
           [v * g.k_err / g.k for v, g in zip(k_mu, usable)],
           fit.k_mu_exponent, se["k_mu_exponent"], fit.k_prefactor)
    return panels


def truth_exponents(groups: list) -> dict[str, tuple[float, float]]:
    """The same power laws fitted to the groups' true k and d1: name -> (exponent, error).

    The generating values a synthetic campaign's fitted exponents should
    contain (its drawn truths scatter about the paper's laws, so their
    exponents differ from the paper's). Empty when the groups carry no truth
    or are too few; NaN entries where a variable does not vary.
    """
    records = []
    for g in groups:
        if g.truth_k is None or g.truth_d1 is None or not (g.truth_k > 0 and g.truth_d1 > 0):
            continue
        first = g.first
        records.append({
            "k": g.truth_k, "d1": g.truth_d1, "mass_g": first.mass_g,
            "effective_diameter_cm": first.effective_diameter_cm,
            "density_g_cm3": first.density_g_cm3,
            "medium_density_g_cm3": first.medium_density_g_cm3, "mu": first.mu,
        })
    if len(records) < 2:
        return {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # one medium: the mu exponents are NaN
        try:
            fit = fitting.scaling_exponents(records)
        except ValueError:
            return {}
    return {name: (float(getattr(fit, field)), float(fit.stderr[field]))
            for name, field in EXPONENT_FIELDS.items()}
