"""A store's campaign as numbers: per-trial and joint fits, scaling exponents.

This is the data behind ``impactlab demo``'s table and every figure of
``impactlab figures``: trials are grouped by projectile and medium, each
group gets a joint fit (``fitting.fit_trials``, k and d1 shared), and the
scaled drag parameters are fitted with power laws against rho_p/rho_g and mu
(the paper's Figs. 3 and 4, expected exponents 1, -1/2, -1, +1).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PAPER_EXPONENTS = {
    "d1_vs_density": 1.0,
    "k_vs_density": -0.5,
    "d1_vs_mu": -1.0,
    "k_vs_mu": 1.0,
}
"""The paper's power-law exponents (Eqs. 9 and 10)."""

SCALING_LABELS = {
    "d1_vs_density": "d1/Dp' vs rho_p/rho_g",
    "k_vs_density": "k Dp'/(m g) vs rho_p/rho_g",
    "d1_vs_mu": "(d1/Dp')(rho_g/rho_p) vs mu",
    "k_vs_mu": "(k Dp'/(m g))(rho_p/rho_g)^1/2 vs mu",
}

DENSITY_SERIES_MEDIUM = "glass_beads"
"""Medium in which the projectile density is varied (Fig. 3)."""


@dataclass(frozen=True)
class TrialResult:
    """One stored trial: materials, its impact segment and its latest fit."""

    trial_id: str
    projectile: str | None
    medium: str | None
    shape: str
    diameter_cm: float
    effective_diameter_cm: float
    density_g_cm3: float
    mass_g: float
    medium_density_g_cm3: float
    mu: float
    free_fall_cm: float
    depth_cm: float
    v0_cm_s: float
    segment_depth_cm: np.ndarray
    segment_speed_cm_s: np.ndarray
    segment_speed_err_cm_s: np.ndarray | None
    fit: dict
    truth: dict | None = None
    track_version: int | None = None
    fit_version: int | None = None

    @property
    def total_drop_cm(self) -> float:
        """Total drop distance H = free fall + final depth [cm]."""
        return self.free_fall_cm + self.depth_cm


@dataclass(frozen=True)
class GroupResult:
    """All trials of one projectile into one medium, with their joint fit."""

    projectile: str | None
    medium: str | None
    trials: tuple[TrialResult, ...]
    joint: dict
    predicted_k: float | None
    predicted_d1: float | None
    truth_k: float | None
    truth_d1: float | None

    @property
    def first(self) -> TrialResult:
        return self.trials[0]

    @property
    def k(self) -> float:
        return _as_float(self.joint.get("k"))

    @property
    def d1(self) -> float:
        return _as_float(self.joint.get("d1"))

    @property
    def k_err(self) -> float:
        return _as_float((self.joint.get("stderr") or {}).get("k"))

    @property
    def d1_err(self) -> float:
        return _as_float((self.joint.get("stderr") or {}).get("d1"))

    @property
    def consistent(self) -> bool:
        return bool(self.joint.get("consistent", False))

    @property
    def density_ratio(self) -> float:
        return self.first.density_g_cm3 / self.first.medium_density_g_cm3

    @property
    def d1_scaled(self) -> float:
        """d1 / Dp' (Fig. 3a)."""
        return self.d1 / self.first.effective_diameter_cm

    @property
    def k_scaled(self) -> float:
        """k Dp' / (m g) (Fig. 3b)."""
        import fitting

        return self.k * self.first.effective_diameter_cm / (self.first.mass_g * fitting.G_CM_S2)


@dataclass(frozen=True)
class ScalingFit:
    """A power law y = prefactor * x**exponent fitted to groups' scaled parameters."""

    name: str
    exponent: float
    exponent_err: float
    prefactor: float
    paper_exponent: float
    x: np.ndarray
    y: np.ndarray
    y_err: np.ndarray
    labels: tuple[str, ...]


@dataclass(frozen=True)
class CampaignAnalysis:
    """Everything the demo table and the figures show."""

    trials: tuple[TrialResult, ...]
    groups: tuple[GroupResult, ...]
    scalings: dict[str, ScalingFit] = field(default_factory=dict)

    def group(self, projectile: str, medium: str) -> GroupResult:
        for group in self.groups:
            if group.projectile == projectile and group.medium == medium:
                return group
        raise KeyError(f"no trials of {projectile!r} into {medium!r}")


def _as_float(value: Any) -> float:
    """``None`` (JSON for inf) becomes inf; everything else float()."""
    return math.inf if value is None else float(value)


def trial_materials(meta: dict) -> dict:
    """Flat projectile/medium properties from a trial's metadata.

    Trial metadata (see :func:`api._campaign.trial_meta_from_recording`) has
    ``projectile`` and ``medium`` dicts (slug, densities, sizes, mass, mu) and
    ``free_fall_cm``.
    """
    projectile = meta.get("projectile") or {}
    medium = meta.get("medium") or {}
    missing = [name for name, holder, key in (
        ("projectile.diameter_cm", projectile, "diameter_cm"),
        ("projectile.density_g_cm3", projectile, "density_g_cm3"),
        ("projectile.mass_g", projectile, "mass_g"),
        ("medium.density_g_cm3", medium, "density_g_cm3"),
        ("medium.mu", medium, "mu"),
    ) if holder.get(key) is None]
    if missing:
        raise ValueError(f"trial metadata lacks {', '.join(missing)}")
    return {
        "projectile": projectile.get("slug"),
        "medium": medium.get("slug"),
        "shape": projectile.get("shape") or "sphere",
        "diameter_cm": float(projectile["diameter_cm"]),
        "length_cm": projectile.get("length_cm"),
        "density_g_cm3": float(projectile["density_g_cm3"]),
        "mass_g": float(projectile["mass_g"]),
        "medium_density_g_cm3": float(medium["density_g_cm3"]),
        "mu": float(medium["mu"]),
        "free_fall_cm": float(meta.get("free_fall_cm") or 0.0),
    }


def _effective_diameter_cm(meta: dict) -> float:
    """Dp' of the trial's projectile (3 pi/8 D for cylinders), from ``fitting.Projectile``."""
    from ._materials import fitting_projectile

    projectile = dict(meta["projectile"])
    if projectile.get("slug"):
        import fitting

        catalogue = fitting.PROJECTILES.get(projectile["slug"])
        if catalogue is None or catalogue.diameter_cm != projectile.get("diameter_cm"):
            projectile["slug"] = None  # a size the catalogue entry does not have
    return float(fitting_projectile(projectile).effective_diameter_cm)


def trial_result(store, trial_id: str) -> TrialResult | None:
    """The latest fit of a stored trial and the track it was made from (None if unfitted)."""
    from ._pipeline import impact_segment

    trial = store.read_trial(trial_id)
    if not trial["fits"]:
        return None
    materials = trial_materials(trial["meta"])
    fit = store.read_fit(trial_id)
    track_version = fit.get("track_version")
    segment, impact = impact_segment(
        store.read_track(trial_id, track_version),
        g=float(trial["meta"].get("g_cm_s2") or 980.0),
    )
    return TrialResult(
        trial_id=trial_id,
        projectile=materials["projectile"],
        medium=materials["medium"],
        shape=materials["shape"],
        diameter_cm=materials["diameter_cm"],
        effective_diameter_cm=_effective_diameter_cm(trial["meta"]),
        density_g_cm3=materials["density_g_cm3"],
        mass_g=materials["mass_g"],
        medium_density_g_cm3=materials["medium_density_g_cm3"],
        mu=materials["mu"],
        free_fall_cm=materials["free_fall_cm"],
        depth_cm=_as_float(impact["depth_cm"]),
        v0_cm_s=_as_float(impact["v0_cm_s"]),
        segment_depth_cm=np.asarray(segment["depth_cm"], dtype=float),
        segment_speed_cm_s=np.asarray(segment["speed_cm_s"], dtype=float),
        segment_speed_err_cm_s=(
            None if segment["speed_err_cm_s"] is None
            else np.asarray(segment["speed_err_cm_s"], dtype=float)
        ),
        fit=fit,
        truth=trial["meta"].get("truth"),
        track_version=track_version,
        fit_version=int(fit["version"]),
    )


def _materials(trial: TrialResult):
    import fitting

    if trial.projectile in fitting.PROJECTILES and trial.medium in fitting.MEDIA:
        return fitting.PROJECTILES[trial.projectile], fitting.MEDIA[trial.medium]
    return None


def group_result(store, trials: list[TrialResult], *, model: str = "auto") -> GroupResult:
    """Joint fit (k, d1 shared; v0 per trial) of one projectile into one medium."""
    import fitting

    from ._pipeline import fit_stored_trials

    first = trials[0]
    joint = fit_stored_trials(
        store, [t.trial_id for t in trials],
        track_versions={t.trial_id: t.track_version for t in trials}, model=model,
    )
    materials = _materials(first)
    if materials is not None:
        predicted_k, predicted_d1 = (float(v) for v in fitting.predict_drag(*materials))
    else:
        predicted_k = predicted_d1 = None
    truth = first.truth or {}
    return GroupResult(
        projectile=first.projectile,
        medium=first.medium,
        trials=tuple(trials),
        joint=joint,
        predicted_k=predicted_k,
        predicted_d1=predicted_d1,
        truth_k=None if truth.get("k") is None else float(truth["k"]),
        truth_d1=None if truth.get("d1") is None else float(truth["d1"]),
    )


def fit_power_law(x, y, y_err=None) -> tuple[float, float, float]:
    """Weighted least squares of log y = log A + b log x; returns (b, stderr of b, A).

    Errors of y (absolute, same unit as y) weight the points as
    sigma_log = y_err / y; without them the scatter sets the error (NaN for
    two points).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or x.size < 2:
        raise ValueError(f"`x` and `y` must be 1-d of equal length >= 2, got {x.shape}, {y.shape}")
    if np.any(x <= 0) or np.any(y <= 0):
        raise ValueError("`x` and `y` must be > 0 for a power law")
    log_x, log_y = np.log(x), np.log(y)
    weighted = y_err is not None
    sigma = np.asarray(y_err, dtype=float) / y if weighted else np.ones_like(y)
    weights = 1.0 / sigma**2
    design = np.array([
        [weights.sum(), (weights * log_x).sum()],
        [(weights * log_x).sum(), (weights * log_x**2).sum()],
    ])
    covar = np.linalg.inv(design)
    intercept, exponent = covar @ np.array([(weights * log_y).sum(),
                                            (weights * log_x * log_y).sum()])
    if not weighted:
        dof = x.size - 2
        residual = log_y - intercept - exponent * log_x
        covar = covar * (float(residual @ residual) / dof if dof > 0 else math.nan)
    return float(exponent), float(math.sqrt(covar[1, 1])), float(math.exp(intercept))


def _power_law(name: str, groups: list[GroupResult], x, y, y_err) -> ScalingFit | None:
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    y_err = np.asarray(y_err, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if np.unique(x[keep]).size < 2:
        return None
    errors = y_err[keep]
    usable = bool(np.all(np.isfinite(errors) & (errors > 0)))
    exponent, exponent_err, prefactor = fit_power_law(
        x[keep], y[keep], errors if usable else None)
    return ScalingFit(
        name=name,
        exponent=exponent,
        exponent_err=exponent_err,
        prefactor=prefactor,
        paper_exponent=PAPER_EXPONENTS[name],
        x=x[keep],
        y=y[keep],
        y_err=errors,
        labels=tuple(f"{g.projectile}/{g.medium}" for g, k in zip(groups, keep) if k),
    )


def scaling_fits(groups: list[GroupResult]) -> dict[str, ScalingFit]:
    """The four power laws of Figs. 3 and 4 from the groups' joint fits.

    Density series: groups in glass beads, d1/Dp' and k Dp'/(m g) against
    rho_p/rho_g. Friction series: one projectile in every medium (the one
    found in the most media), scaled parameters against mu.
    """
    fits: dict[str, ScalingFit] = {}
    usable = [g for g in groups if math.isfinite(g.d1) and g.k > 0]
    beads = [g for g in usable if g.medium == DENSITY_SERIES_MEDIUM]
    if beads:
        x = [g.density_ratio for g in beads]
        for name, values, errors in (
            ("d1_vs_density", [g.d1_scaled for g in beads],
             [g.d1_err / g.first.effective_diameter_cm for g in beads]),
            ("k_vs_density", [g.k_scaled for g in beads],
             [g.k_scaled * g.k_err / g.k for g in beads]),
        ):
            fit = _power_law(name, beads, x, values, errors)
            if fit is not None:
                fits[name] = fit
    by_projectile: dict[str | None, list[GroupResult]] = {}
    for g in usable:
        by_projectile.setdefault(g.projectile, []).append(g)
    if by_projectile:
        series = max(by_projectile.values(), key=lambda gs: len({g.medium for g in gs}))
        x = [g.first.mu for g in series]
        d1_mu = [g.d1_scaled / g.density_ratio for g in series]
        k_mu = [g.k_scaled * math.sqrt(g.density_ratio) for g in series]
        for name, values, errors in (
            ("d1_vs_mu", d1_mu, [v * g.d1_err / g.d1 for v, g in zip(d1_mu, series)]),
            ("k_vs_mu", k_mu, [v * g.k_err / g.k for v, g in zip(k_mu, series)]),
        ):
            fit = _power_law(name, series, x, values, errors)
            if fit is not None:
                fits[name] = fit
    return fits


def analyse_store(store, *, trial_ids=None, model: str = "auto") -> CampaignAnalysis:
    """Read every fitted trial of ``store`` and build the campaign analysis."""
    if trial_ids is None:
        from ._reprocess import select_trials

        trial_ids = select_trials(store)
    trials = [t for t in (trial_result(store, tid) for tid in trial_ids) if t is not None]
    grouped: dict[tuple, list[TrialResult]] = {}
    for t in trials:
        grouped.setdefault((t.projectile, t.medium), []).append(t)
    groups = [group_result(store, members, model=model) for members in grouped.values()]
    return CampaignAnalysis(trials=tuple(trials), groups=tuple(groups), scalings=scaling_fits(groups))
