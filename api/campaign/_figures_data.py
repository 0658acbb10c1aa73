"""The numbers behind each figure of the paper, from a :class:`CampaignAnalysis`.

Each ``figureN_data`` returns plain arrays and labels (tested directly);
:mod:`api.campaign._figures` only draws them.
"""

from __future__ import annotations

import math

import numpy as np

import fitting
from api.core import fit_params

from ._analysis import DENSITY_SERIES_MEDIUM, CampaignAnalysis, GroupResult

EMPIRICAL_PREFACTOR = fitting.EMPIRICAL_DEPTH_PREFACTOR
"""Prefactor of the empirical penetration-depth law, Eq. (12)."""


def _curve_depths(trial, n: int = 120) -> np.ndarray:
    top = float(np.nanmax(trial.segment_depth_cm)) if trial.segment_depth_cm.size else 0.0
    return np.linspace(0.0, max(top, trial.depth_cm), n)


def _fit_curve(depth_cm, v0, *, m, k, d1, f0):

    with np.errstate(invalid="ignore", over="ignore"):
        return np.asarray(
            fitting.speed_at_depth(depth_cm, v0, m=m, k=k, d1=d1, f0=f0), dtype=float
        )


def _depth_err(trial) -> float:
    """A trial's final-depth error [cm] (that of the contact), 0 when unknown."""
    value = trial.segment_depth_err_cm
    return float(value) if value is not None and math.isfinite(value) else 0.0


def selection_note(analysis: CampaignAnalysis) -> str:
    """The caption note every figure carries: what was drawn, what was left out, synthetic data.

    For example ``"12 trials (each its newest usable fit); left out: 2 failed,
    1 stale; synthetic source: 12 of 12 (not measurements)"``.
    """
    n = len(analysis.trials)
    parts = [f"{n} trial{'s' if n != 1 else ''} (each its newest usable fit)"]
    counts = analysis.left_out_counts()
    if counts:
        parts.append("left out: " + ", ".join(f"{count} {reason}"
                                              for reason, count in sorted(counts.items())))
    if analysis.n_synthetic:
        parts.append(f"synthetic source: {analysis.n_synthetic} of {n} (not measurements)")
    return "; ".join(parts)


def figure1_groups(analysis: CampaignAnalysis, max_panels: int = 4) -> list[GroupResult]:
    """The groups of Fig. 1: spheres into glass beads, up to four, spread in density.

    Falls back to the group with the most trials when the store has no such spheres.
    """
    if not analysis.groups:
        raise ValueError("the store has no fitted trials")
    spheres = sorted(
        (g for g in analysis.groups
         if g.medium == DENSITY_SERIES_MEDIUM and g.first.shape == "sphere"),
        key=lambda g: g.first.density_g_cm3,
    )
    if not spheres:
        return [max(analysis.groups, key=lambda g: len(g.trials))]
    if len(spheres) <= max_panels:
        return spheres
    picks = np.unique(np.round(np.linspace(0, len(spheres) - 1, max_panels)).astype(int))
    return [spheres[i] for i in picks]


def _figure1_panel(group: GroupResult) -> dict:
    joint = fit_params(group.joint)
    joint_v0 = joint["v0"] if isinstance(joint["v0"], list) else []
    curves = []
    for index, trial in enumerate(group.trials):
        depth = _curve_depths(trial)
        fit = fit_params(trial.fit)
        per_trial = _fit_curve(depth, fit["v0"], m=trial.mass_g, k=fit["k"], d1=fit["d1"],
                               f0=fit["f0"])
        v0_joint = float(joint_v0[index]) if index < len(joint_v0) else fit["v0"]
        shared = _fit_curve(depth, v0_joint, m=trial.mass_g, k=joint["k"], d1=joint["d1"],
                            f0=joint["f0"])
        curves.append({
            "trial_id": trial.trial_id,
            "v0_cm_s": trial.v0_cm_s,
            "depth_cm": trial.segment_depth_cm,
            "speed_cm_s": trial.segment_speed_cm_s,
            "speed_err_cm_s": trial.segment_speed_err_cm_s,
            "curve_depth_cm": depth,
            "per_trial_speed_cm_s": per_trial,
            "joint_speed_cm_s": shared,
            "synthetic": trial.synthetic,
        })
    curves.sort(key=lambda c: c["v0_cm_s"])
    return {
        "projectile": group.projectile,
        "medium": group.medium,
        "density_g_cm3": group.first.density_g_cm3,
        "k": group.k,
        "d1": group.d1,
        "k_err": group.k_err,
        "d1_err": group.d1_err,
        "n_synthetic": group.n_synthetic,
        "trials": curves,
    }


def figure1_data(analysis: CampaignAnalysis, groups: list[GroupResult] | None = None) -> dict:
    """Speed vs depth per trial with per-trial and joint fit curves, one panel per group (Fig. 1)."""
    groups = figure1_groups(analysis) if groups is None else groups
    return {"panels": [_figure1_panel(group) for group in groups],
            "note": selection_note(analysis)}


def figure2_data(analysis: CampaignAnalysis) -> dict:
    """d/Dp against rho_p/rho_g per trial; ``consistent`` marks circles (Fig. 2)."""
    rows = []
    for group in analysis.groups:
        for trial in group.trials:
            rows.append({
                "x": trial.density_g_cm3 / trial.medium_density_g_cm3,
                "y": trial.depth_cm / trial.diameter_cm,
                "y_err": _depth_err(trial) / trial.diameter_cm,
                "medium": trial.medium,
                "consistent": group.consistent,
                "trial_id": trial.trial_id,
                "synthetic": trial.synthetic,
            })
    return {
        "x": np.array([r["x"] for r in rows], dtype=float),
        "y": np.array([r["y"] for r in rows], dtype=float),
        "y_err": np.array([r["y_err"] for r in rows], dtype=float),
        "medium": [r["medium"] for r in rows],
        "consistent": np.array([r["consistent"] for r in rows], dtype=bool),
        "trial_id": [r["trial_id"] for r in rows],
        "synthetic": np.array([r["synthetic"] for r in rows], dtype=bool),
        "note": selection_note(analysis),
    }


def _scaling_panel(analysis: CampaignAnalysis, name: str) -> dict:
    fit = analysis.scalings.get(name)
    if fit is None:
        return {"x": np.array([]), "y": np.array([]), "y_err": np.array([]), "labels": [],
                "projectiles": [], "effective_diameter_cm": np.array([]), "media": [],
                "synthetic": np.array([], dtype=bool),
                "exponent": math.nan, "exponent_err": math.nan, "prefactor": math.nan,
                "paper_exponent": math.nan, "line_x": np.array([]), "line_y": np.array([]),
                "paper_line_y": np.array([])}
    line_x = np.geomspace(fit.x.min() / 1.2, fit.x.max() * 1.2, 50)
    # the paper's exponent through the points' geometric mean: the scatter about the law
    anchor = float(np.exp(np.mean(np.log(fit.y) - fit.paper_exponent * np.log(fit.x))))
    return {
        "x": fit.x,
        "y": fit.y,
        "y_err": fit.y_err,
        "labels": list(fit.labels),
        "projectiles": list(fit.projectiles),
        "effective_diameter_cm": np.asarray(fit.effective_diameters_cm, dtype=float),
        "media": list(fit.media) or [None] * fit.x.size,
        "synthetic": np.asarray(fit.synthetic or [False] * fit.x.size, dtype=bool),
        "exponent": fit.exponent,
        "exponent_err": fit.exponent_err,
        "prefactor": fit.prefactor,
        "paper_exponent": fit.paper_exponent,
        "line_x": line_x,
        "line_y": fit.prefactor * line_x**fit.exponent,
        "paper_line_y": anchor * line_x**fit.paper_exponent,
    }


def figure3_data(analysis: CampaignAnalysis) -> dict:
    """d1/Dp' and k Dp'/(m g) against rho_p in glass beads with power laws (Fig. 3).

    The x values are rho_p/rho_g (one medium, so the exponent is that of rho_p);
    ``rho_g`` is given to convert them back to rho_p.
    """
    beads = [g for g in analysis.groups if g.medium == DENSITY_SERIES_MEDIUM]
    rho_g = beads[0].first.medium_density_g_cm3 if beads else math.nan
    return {
        "rho_g": rho_g,
        "d1": _scaling_panel(analysis, "d1_vs_density"),
        "k": _scaling_panel(analysis, "k_vs_density"),
        "note": selection_note(analysis),
    }


def figure4_data(analysis: CampaignAnalysis) -> dict:
    """(d1/Dp')(rho_g/rho_p) and (k Dp'/mg)(rho_p/rho_g)^1/2 against mu (Fig. 4)."""
    return {
        "d1": _scaling_panel(analysis, "d1_vs_mu"),
        "k": _scaling_panel(analysis, "k_vs_mu"),
        "note": selection_note(analysis),
    }


def empirical_abscissa(*, mu, density_ratio, effective_diameter_cm, total_drop_cm):
    """x = mu^-1 (rho_p/rho_g)^1/2 Dp'^2/3 H^1/3 [cm], so that Eq. (12) is d = 0.14 x."""
    return (
        np.asarray(density_ratio, dtype=float) ** 0.5
        * np.asarray(effective_diameter_cm, dtype=float) ** (2.0 / 3.0)
        * np.asarray(total_drop_cm, dtype=float) ** (1.0 / 3.0)
        / np.asarray(mu, dtype=float)
    )


def _geometric_mean(values) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.exp(np.mean(np.log(values))))


def _predicted_depth(H, Dp, rho_p, rho_g, mu) -> float:
    """Force-law depth (Eqs. 3, 9, 10) of a sphere with the given properties."""

    projectile = fitting.Projectile(
        name="mean sphere", shape="sphere", density_g_cm3=float(rho_p), diameter_cm=float(Dp),
    )
    medium = fitting.Medium(
        name="mean medium", density_g_cm3=float(rho_g),
        repose_angle_deg=math.degrees(math.atan(mu)),
        grain_size_mm=next(iter(fitting.MEDIA.values())).grain_size_mm,
    )
    return float(fitting.predict_depth(projectile, medium, total_drop_cm=float(H)))


VARIABLES = ("H", "Dp", "rho_p", "rho_g", "mu")


def figure5_data(analysis: CampaignAnalysis, n_points: int = 15) -> dict:
    """All trials' depths against the empirical abscissa, with force-law curves (Fig. 5).

    The curves vary each of H, Dp, rho_p, rho_g, mu over the campaign's range
    (one at a time, the others at their geometric means over the trials).
    """
    trials = analysis.trials
    if not trials:
        raise ValueError("the store has no fitted trials")
    values = {
        "H": np.array([t.total_drop_cm for t in trials]),
        "Dp": np.array([t.effective_diameter_cm for t in trials]),
        "rho_p": np.array([t.density_g_cm3 for t in trials]),
        "rho_g": np.array([t.medium_density_g_cm3 for t in trials]),
        "mu": np.array([t.mu for t in trials]),
    }
    x = empirical_abscissa(
        mu=values["mu"], density_ratio=values["rho_p"] / values["rho_g"],
        effective_diameter_cm=values["Dp"], total_drop_cm=values["H"],
    )
    depth = np.array([t.depth_cm for t in trials])
    means = {name: _geometric_mean(v) for name, v in values.items()}

    def _point(params):
        d = _predicted_depth(params["H"], params["Dp"], params["rho_p"], params["rho_g"], params["mu"])
        xx = float(empirical_abscissa(
            mu=params["mu"], density_ratio=params["rho_p"] / params["rho_g"],
            effective_diameter_cm=params["Dp"], total_drop_cm=params["H"],
        ))
        return xx, d

    mean_x, mean_depth = _point(means)
    curves = {}
    for name in VARIABLES:
        low, high = float(values[name].min()), float(values[name].max())
        if not high > low:
            low, high = means[name] / 2.0, means[name] * 2.0
        points = [_point({**means, name: v}) for v in np.geomspace(low, high, n_points)]
        curves[name] = {
            "x": np.array([p[0] for p in points]),
            "depth_cm": np.array([p[1] for p in points]),
        }
    return {
        "x": x,
        "depth_cm": depth,
        "depth_err_cm": np.array([_depth_err(t) for t in trials]),
        "synthetic": np.array([t.synthetic for t in trials], dtype=bool),
        "note": selection_note(analysis),
        "medium": [t.medium for t in trials],
        "means": means,
        "mean_point": (mean_x, mean_depth),
        "curves": curves,
        "empirical_prefactor": EMPIRICAL_PREFACTOR,
    }
