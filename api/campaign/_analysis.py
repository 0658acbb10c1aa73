"""A store's campaign as numbers: per-trial and joint fits, scaling exponents.

This is the data behind ``impactlab demo``'s table and every figure of
``impactlab figures``: trials are grouped by projectile and medium, each
group gets a joint fit (``fitting.fit_trials``, k and d1 shared) whose
consistency test says whether k and d1 are constant over impact speeds
(Fig. 2's circles and crosses), and the scaled drag parameters of the
constant groups are fitted with power laws against rho_p/rho_g and mu (the
paper's Figs. 3 and 4, expected exponents 1, -1/2, -1, +1; like the paper,
"we restrict attention to conditions where the deduced k and d1 values do
not depend on impact speed"). Each trial's segment is cut with the impact
its fit stored (:func:`api.pipeline.cut_segment`), or, with
``stated_noise``, by :func:`api.pipeline.impact_segment` with the
track's stated error model, whose ``fitting.SegmentNoise`` and scale error
the joint fits then carry (their consistency test is then the score test
whitened by that noise; see :data:`STATED_NOISE` for why the demo does not
use it by default).

Which fit of a trial is taken is the store's rule
(:meth:`api.store.TrialStore.usable_fit`): the newest fit of the trial's
latest track version, made under its current metadata, whose verdict is not
``failed``. The joint fits, the scaling exponents and every figure use those
fits and only those; the trials without one are counted in ``left_out``
with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

import fitting
from api.core import TrialMeta, read_fit_json, write_json_atomic
from api.pipeline import cut_segment, impact_segment
from api.store import TrialStore, select_trials

from ._scaling import (  # noqa: F401  (re-exported for the figures and demo)
    COVERAGE,
    DENSITY_SERIES_MEDIUM,
    PAPER_EXPONENTS,
    SCALING_LABELS,
    ScalingPanel,
    scaling_fits,
    truth_exponents,
)
from ._joint import joint_fit, joint_fits, joint_cache_path, read_joint
from ._truth import shape_effect_reason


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
    segment_depth_err_cm: float | None = None
    truth: dict | None = None
    track_version: int | None = None
    fit_version: int | None = None
    region: str | None = None
    synthetic: bool = False
    """Whether the recording comes from the synthetic camera (not a measurement)."""
    meta_version: int = 1
    segment_noise: fitting.SegmentNoise | None = None
    """How the segment derives from the track's stated position noise (``stated_noise`` only)."""
    scale_rel_err: float = 0.0
    """The track's relative length-scale error (``stated_noise`` only; else 0)."""

    @property
    def shallow(self) -> bool | None:
        """Whether the synthetic scene had shallow-penetration physics (None: no truth)."""
        return None if self.truth is None else bool(self.truth.get("shallow", False))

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
        return _as_float(self.joint.get("k_g_s2"))

    @property
    def d1(self) -> float:
        return _as_float(self.joint.get("d1_cm"))

    @property
    def k_err(self) -> float:
        return _as_float((self.joint.get("stderr") or {}).get("k_g_s2"))

    @property
    def d1_err(self) -> float:
        return _as_float((self.joint.get("stderr") or {}).get("d1_cm"))

    @property
    def n_synthetic(self) -> int:
        """How many of the group's trials are synthetic-camera recordings."""
        return sum(t.synthetic for t in self.trials)

    @property
    def consistent(self) -> bool:
        return bool(self.joint.get("consistent", False))

    @property
    def consistency_pvalue(self) -> float | None:
        value = self.joint.get("consistency_pvalue")
        return None if value is None else float(value)

    @property
    def region(self) -> str | None:
        """Why the group lies in the paper's shape-effect region (a trial's reason), or None."""
        return next((t.region for t in self.trials if t.region), None)

    @property
    def expected_consistent(self) -> bool | None:
        """The verdict the truth calls for: constant iff no scene had shallow physics.

        None when a trial has no synthetic truth (real data).
        """
        if any(t.shallow is None for t in self.trials):
            return None
        return not any(t.shallow for t in self.trials)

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

        return self.k * self.first.effective_diameter_cm / (self.first.mass_g * fitting.G_CM_S2)


@dataclass(frozen=True)
class CampaignAnalysis:
    """Everything the demo table and the figures show."""

    trials: tuple[TrialResult, ...]
    groups: tuple[GroupResult, ...]
    scalings: dict[str, ScalingPanel] = field(default_factory=dict)
    skipped: tuple[tuple[str, str], ...] = ()
    truth_scalings: dict[str, tuple[float, float]] = field(default_factory=dict)
    """Exponent name -> (exponent, error) of the same power laws fitted to the
    groups' true k and d1 (synthetic stores only): the generating values."""
    left_out: tuple[tuple[str, str], ...] = ()
    """(trial_id, reason) of fitted trials whose fits are not used: ``failed``
    (verdict), ``stale`` (metadata changed since) or ``older track`` (the
    fit is of a track that a newer processing run replaced)."""

    @property
    def n_synthetic(self) -> int:
        """How many of the analysed trials are synthetic-camera recordings."""
        return sum(t.synthetic for t in self.trials)

    def left_out_counts(self) -> dict[str, int]:
        """Reason -> number of trials left out for it (``left_out`` and ``skipped``)."""
        counts: dict[str, int] = {}
        for _, reason in self.left_out:
            counts[reason] = counts.get(reason, 0) + 1
        if self.skipped:
            counts["unreadable"] = len(self.skipped)
        return counts

    @property
    def scaling_groups(self) -> tuple[GroupResult, ...]:
        """The groups the exponents are fitted to: those whose k, d1 are constant."""
        return tuple(g for g in self.groups if g.consistent)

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

    Trial metadata (see :func:`api.campaign._demo.trial_meta_from_recording`) has
    ``projectile`` and ``medium`` dicts (slug, densities, sizes, mass, mu) and
    ``free_fall_cm``.
    """
    record = TrialMeta.from_dict(meta)
    projectile, medium = record.projectile, record.medium
    if projectile is None or medium is None or medium.mu is None:
        missing = [name for name, absent in (("projectile", projectile is None),
                                             ("medium", medium is None),
                                             ("medium.mu", medium is not None and medium.mu is None))
                   if absent]
        raise ValueError(f"trial metadata lacks {', '.join(missing)}")
    return {
        "projectile": projectile.slug,
        "medium": medium.slug,
        "shape": projectile.shape,
        "diameter_cm": float(projectile.diameter_cm),
        "length_cm": projectile.length_cm,
        "density_g_cm3": float(projectile.density_g_cm3),
        "mass_g": float(projectile.mass_g),
        "effective_diameter_cm": projectile.effective_diameter_cm,
        "medium_density_g_cm3": float(medium.density_g_cm3),
        "mu": float(medium.mu),
        "free_fall_cm": float(record.free_fall_cm or 0.0),
        "g_cm_s2": float(record.g_cm_s2),
    }


def _region(meta: dict, materials: dict, truth: dict | None) -> str | None:
    """The campaign's shape-effect reason of a trial (from its spec, else from its truth)."""
    spec = (meta.get("campaign") or {}).get("spec") or {}
    if "region" in spec:
        return spec["region"]
    if (truth and truth.get("k") and truth.get("d1") and materials["projectile"] in fitting.PROJECTILES
            and materials["medium"] in fitting.MEDIA):
        d1 = math.inf if truth["d1"] is None else float(truth["d1"])
        return shape_effect_reason(materials["projectile"], materials["medium"],
                                   free_fall_cm=materials["free_fall_cm"], k=float(truth["k"]),
                                   d1=d1)
    return None


STATED_NOISE = False
"""Whether :func:`analyse_store` gives the joint fits the tracks' stated noise by default.

Not by default, though the stated noise is now honest enough by its own
measures since the fast frames' white part is stated (bench_demo.py --seeds
0 1 2 3 4 --stated-noise --white-by-speed, 135 constant-coefficient trials,
45 constant groups): single-trial pull spreads of k, 1/d1 and v0 1.01, 1.09
and 1.15 (1.03, 1.12, 1.22 before), and the score test on the stated noise
rejects 4 of the 45 constant groups at p < 0.05 (chance 2.25, P(>= 4) =
0.19; p mean 0.46; 5 of 45, p mean 0.44 before). What holds it back is the
demo's verdicts: with ``STATED_NOISE = True`` 61 of 65 are right (all 20
non-constant groups found; the 4 misses are those false alarms: seed 0's
0.635 cm steel, tungsten carbide and 2.54 cm steel into sand, p 0.022,
0.012, 0.030, and seed 3's 2.54 cm steel into rice, 0.017), seed 0, the
demo's default, 10 of 13; the old statistic (inflation-scale likelihood
ratio) gives 64 of 65 (1 of 45 false alarms, p mean 0.57; seed 0 12 of
13). A test of honest size misses ~2 of 45 by design; whether the demo
should show that is a choice, and flipping this constant is all it takes.

What it was. The excess sat in the first third of the penetration and in
the order of those frames' errors, not in their variograms along the rod
(pooled, 0.94-0.98 of the stated at 2-128 px). The fits' parameter errors
are linear in the track's position errors (``dx = -G e``; G reproduced the
actual fits' errors to 1e-3 of their stderr), so ``(G e)^2`` against ``G
Sigma G'`` splits exactly by pairs of samples: the excess was in pairs
8-255 frames apart in the free fall before the contact and the early
penetration, where the variance of differences was 1.4-1.7x the stated at
16-300 frames (1.0-1.1 in the perfect scene). Then the actual errors'
third differences over the stated white part by the frames' speed, against
the truth (seeds 0-4): 0.70, 0.92, 1.37, 1.88 and 4.09 at 0-1, 1-2, 2-3,
3-4 and 4-5 px per frame, with velocimetry's one calibration factor per
track (set by the slow frames).
Scene by scene (seed 0): without motion blur, flicker or the light's
shading the same; with a perfectly periodic print (``print_jitter_px=0``)
0.9-1.1 at every speed. So: a frame moving a few px sees a part of the
irregular print its neighbours do not, and what the rod map and its warp
correction leave of the print changes from frame to frame; the fastest
frames are those before and after the contact, from which v0 and d1 come.
Not peak locking (sub-pixel-phase harmonics explain 2 % of the fast
frames' error; ``peak_locking=False`` changes nothing), nor a bias with the
speed or the deceleration, nor the contact (no transient in the error
aligned at the contact over 27 drops). The fix
(:func:`api.pipeline._white_speed.white_by_speed`, in
:func:`api.pipeline._segment.track_noise_model`) scales the fast samples'
white part to the track's own third differences at their speed: against the
truth then 0.70, 0.83, 0.92, 0.96 and 0.98 (bench_demo.py --white-by-speed).
velocimetry's own error model and ``z_err_cm`` still carry the one factor.

What remains: v0 1.15 and 1/d1 1.09. With the perfect scene (no print
jitter, blur, flicker, flat light) the RMS pulls of inertial+friction fits
(``api.pipeline.fit_segment``) of the seeds' 135 drops are 0.94, 1.03,
1.10 (seed 0's 27 alone: 0.85, 1.32, 1.28, that seed's draw). A part of
the print's residual correlated over a few px along the rod, larger where
the rod passed fast (not a stationary part: the variograms along the rod
are honest), would hold the rest: from the truth, 4x the white excess as a
part of 16 px overshoots (0.84-0.89 on those fits, 1.03/1.12/1.22 before,
1.02/1.10/1.17 with the white part alone); ``fitting.TrackNoise`` has no
part of varying variance yet, and velocimetry would have to state it.
"""


def trial_result(store, trial_id: str, *, stated_noise: bool = False) -> TrialResult | str | None:
    """The usable fit of a stored trial and the segment it was made from.

    The fit is :meth:`api.store.TrialStore.usable_fit`'s; returns None for a
    trial without fits and the reason (``"failed"``, ``"stale"``, ``"older
    track"``) for one whose fits are all unusable. The segment is cut with
    the fit's stored ``impact``; fits stored without its sample indices get
    the impact located again. With ``stated_noise`` the segment is
    :func:`api.pipeline.impact_segment`'s (the impact located again with the
    track's stated error model, as the fit was made), and the result
    carries its ``segment_noise`` and ``scale_rel_err``.
    """

    trial = store.read_trial(trial_id)
    if not trial["fits"]:
        return None
    version, reason = store.usable_fit(trial_id)
    if version is None:
        return reason
    materials = trial_materials(trial["meta"])
    fit = read_fit_json(store.read_fit(trial_id, version))
    track_version = fit.get("track_version")
    track = store.read_track(trial_id, track_version)
    impact = fit.get("impact") or {}
    if stated_noise:
        segment, located = impact_segment(track, g=materials["g_cm_s2"])
        impact = impact if impact.get("depth_cm") is not None else located
    elif impact.get("contact_index") is not None and impact.get("stop_index") is not None:
        segment = cut_segment(track, impact)
    else:
        segment, impact = impact_segment(track, g=materials["g_cm_s2"])
    truth = trial["meta"].get("truth")
    return TrialResult(
        trial_id=trial_id,
        projectile=materials["projectile"],
        medium=materials["medium"],
        shape=materials["shape"],
        diameter_cm=materials["diameter_cm"],
        effective_diameter_cm=materials["effective_diameter_cm"],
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
        segment_depth_err_cm=segment.get("depth_err_cm"),
        truth=truth,
        track_version=track_version,
        fit_version=int(fit["version"]),
        region=_region(trial["meta"], materials, truth),
        synthetic=bool(trial.get("synthetic")),
        meta_version=int(trial.get("meta_version", 1)),
        segment_noise=segment.get("noise") if stated_noise else None,
        scale_rel_err=float(segment.get("scale_rel_err", 0.0)) if stated_noise else 0.0,
    )


def _materials(trial: TrialResult):

    if trial.projectile in fitting.PROJECTILES and trial.medium in fitting.MEDIA:
        return fitting.PROJECTILES[trial.projectile], fitting.MEDIA[trial.medium]
    return None


def group_result(trials: list[TrialResult], *, model: str = "auto",
                 joint: dict | None = None) -> GroupResult:
    """Joint fit (k, d1 shared; v0 per trial) of one projectile into one medium.

    Uses the trials' impact segments already located (no second
    ``locate_impact``), in the way ``api.pipeline.fit_stored_trials`` does;
    ``joint`` gives a joint fit already made (:func:`joint_fit`) instead.
    """

    first = trials[0]
    if joint is None:
        joint = read_fit_json(joint_fit(trials, model=model))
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


LEFT_OUT_REASONS = ("failed", "stale", "older track")
"""Why a fitted trial's fits are not used (:meth:`api.store.TrialStore.usable_fit`)."""


def _trial_result_or_reason(data_dir: str, trial_id: str, stated_noise: bool = False):
    """Worker: the TrialResult, None (not fitted), a left-out reason or why it cannot be shown."""

    try:
        return trial_result(TrialStore(data_dir), trial_id, stated_noise=stated_noise)
    except ValueError as error:
        return f"{type(error).__name__}: {error}"


def _trial_results(store, trial_ids: list[str], progress: bool = False, stated_noise: bool = False):
    """(trial_id, result) for each trial, read in this process (~15 CPU-ms each)."""

    data_dir = str(store.data_dir)
    results = []
    with tqdm(total=len(trial_ids), desc="analyse", unit="trial", disable=not progress) as bar:
        for tid in trial_ids:
            results.append((tid, _trial_result_or_reason(data_dir, tid, stated_noise)))
            bar.update(1)
    return results


def analyse_store(store, *, trial_ids=None, model: str = "auto", n_workers: int = 1,
                  progress: bool = False, cache: bool = False,
                  stated_noise: bool | None = None) -> CampaignAnalysis:
    """Read every fitted trial of ``store`` and build the campaign analysis.

    Trials whose stored track cannot be segmented again, and groups whose
    joint fit has no answer, are left out and listed in ``skipped`` (with the
    reason) instead of failing the whole analysis. The scaling exponents are
    fitted to the groups whose k, d1 are constant (``scaling_groups``).
    ``n_workers`` > 1 makes the joint fits (0.1-8 CPU-s each) on that many
    local processes; ``progress`` shows a tqdm bar while the trials are
    read. With ``cache``, each joint fit is kept in
    ``<data>/campaign/joint-<hash>.json`` (named by the group's trial ids and
    fit versions, the model and the software version) and reused while
    those are unchanged. ``stated_noise`` (default :data:`STATED_NOISE`)
    gives the joint fits each track's stated noise (:func:`trial_result`).
    """
    stated_noise = STATED_NOISE if stated_noise is None else bool(stated_noise)
    if trial_ids is None:

        trial_ids = select_trials(store)
    trials, skipped, left_out = [], [], []
    for trial_id, result in _trial_results(store, list(trial_ids), progress, stated_noise):
        if result in LEFT_OUT_REASONS:
            left_out.append((trial_id, result))
        elif isinstance(result, str):  # no segment to show (InvalidInput, ImpactNotFound)
            skipped.append((trial_id, result))
        elif result is not None:
            trials.append(result)
    grouped: dict[tuple, list[TrialResult]] = {}
    for t in trials:
        grouped.setdefault((t.projectile, t.medium, round(t.mass_g, 6)), []).append(t)
    members_list = list(grouped.values())
    joints: list = [None] * len(members_list)
    paths = [None] * len(members_list)
    if cache:
        for i, members in enumerate(members_list):
            paths[i] = joint_cache_path(store.data_dir, members, model)
            joints[i] = read_joint(paths[i])
    todo = [i for i, joint in enumerate(joints) if joint is None]
    for i, joint in zip(todo, joint_fits([members_list[i] for i in todo], model, n_workers)):
        joints[i] = joint
        if cache and isinstance(joint, dict):
            paths[i].parent.mkdir(parents=True, exist_ok=True)
            write_json_atomic(paths[i], joint, exclusive=False)
    groups = []
    for members, joint in zip(members_list, joints):
        if isinstance(joint, str):
            skipped.extend((t.trial_id, joint) for t in members)
        else:
            groups.append(group_result(members, model=model, joint=read_fit_json(joint)))
    kept = {t.trial_id for g in groups for t in g.trials}
    constant = [g for g in groups if g.consistent]
    return CampaignAnalysis(
        trials=tuple(t for t in trials if t.trial_id in kept),
        groups=tuple(groups),
        scalings=scaling_fits(constant),
        skipped=tuple(skipped),
        truth_scalings=truth_exponents(constant),
        left_out=tuple(left_out),
    )
