"""A synthetic measurement campaign in a trial store (``impactlab demo``).

The paper's projectiles dropped into its media at several heights, recorded
by the synthetic camera, stored as trials, processed by velocimetry and fitted
(through :mod:`api.jobs._reprocess`, so an interrupted demo resumes).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm.auto import tqdm

import acquisition
import fitting
from api.core import TrialMeta
from api.jobs import run_reprocess, spawn_pool
from api.store import TrialStore, select_trials

from ._analysis import analyse_store
from ._figures import write_figures
from ._truth import SHAPE_EFFECT_DENSITY_RATIO, drawn_truth, scene_is_shallow, shape_effect_reason

CAMPAIGN_KEY = "campaign"


@dataclass(frozen=True)
class TrialSpec:
    """One synthetic drop.

    ``projectile`` and ``medium`` are catalogue slugs, ``free_fall_cm`` the
    drop height [cm], ``seed`` the camera's noise seed; ``k`` [g/s^2] and
    ``d1`` [cm] the scene's drag (the pair's drawn truth, ``truth_seed`` the
    campaign seed it was drawn with), ``shallow`` whether the scene has
    shallow-penetration physics and ``region`` why the drop lies in the
    paper's shape-effect region (None outside it); see :mod:`._truth`.
    """

    projectile: str
    medium: str
    free_fall_cm: float
    seed: int
    k: float | None = None
    d1: float | None = None
    truth_seed: int | None = None
    shallow: bool = False
    region: str | None = None

    @property
    def key(self) -> str:
        """Identity of the drop inside a campaign (trials are reused by key)."""
        key = f"{self.projectile}|{self.medium}|{self.free_fall_cm:g}|{self.seed}"
        if self.truth_seed is not None:
            key += f"|truth{self.truth_seed}"
        return key + ("|shallow" if self.shallow else "")

    def recording_options(self) -> dict:
        """``acquisition.synthetic_recording`` keywords of this drop's scene."""
        options = {"shallow": bool(self.shallow)}
        if self.k is not None:
            options.update(k=float(self.k), d1=float(self.d1))
        return options


# Drops into glass beads vary the projectile density (Fig. 3); drops of the
# 2.54 cm steel ball into rice, sand and sugar vary mu (Fig. 4). The four
# lightest (rho_p < 2 rho_g) lie in the paper's shape-effect region (Fig. 2's
# crosses) and are dropped from low heights as well (LIGHT_HEIGHTS_CM).
DENSITY_MEDIUM = "glass_beads"
FRICTION_PROJECTILE = "steel_ball_2p54cm"
DEMO_DENSITY_PROJECTILES = (
    "hollow_pp_ball", "wood_ball", "delrin_ball", "ptfe_ball", "steel_ball_0p635cm",
    "steel_ball_1p27cm", "steel_ball_2p54cm", "steel_ball_5p08cm", "tungsten_carbide_ball",
    "aluminum_cylinder_1p27x5p08cm",
)
DEMO_FRICTION_MEDIA = ("rice", "beach_sand", "sugar")
DEMO_HEIGHTS_CM = (3.0, 15.0, 50.0)
LIGHT_HEIGHTS_CM = (1.0, 3.0, 50.0)
"""Drop heights of the light projectiles (rho_p < 2 rho_g): two low drops, where
the paper's k, d1 vary most, and a fast one, where they settle."""
QUICK_PROJECTILES = ("delrin_ball", "steel_ball_2p54cm")
QUICK_MEDIA = ("sugar", "rice")
QUICK_HEIGHTS_CM = (5.0, 20.0)
DEMO_SHALLOW = "region"
"""Default of ``campaign_specs(shallow=...)`` for the full demo (see :mod:`._truth`)."""
QUICK_SHALLOW = "none"
"""The quick campaign checks the workflow on constant-coefficient scenes."""

DEFAULT_RECORDING_OPTIONS = {"rows": 64, "cols": 16, "rod_width_px": 8.0, "frame_rate_hz": 20_000.0}
"""Small frames keep the demo to a minute on two cores. 20 kHz: the fastest
drops (50 cm, 3.1 m/s) shift the stripes by 0.52 pitch per frame, which the
tracker follows; measured on 27 drops of dense balls (3-50 cm, 3 seeds) the
consistency test's false alarms were 2 of 9 groups at 20 kHz and 3 of 9 at
30 kHz (the former default), with 2/3 of the frames to track."""
QUICK_RECORDING_OPTIONS = dict(DEFAULT_RECORDING_OPTIONS)
"""The quick campaign's drops are slow (<= 2 m/s): the same 20 kHz."""


def campaign_specs(*, quick: bool = False, seed: int = 0, shallow: str | None = None,
                   scatter: bool = True) -> list[TrialSpec]:
    """The demo campaign's drops.

    Parameters
    ----------
    quick : bool
        2 projectiles into glass beads and the steel ball into sugar and
        rice, 2 heights each (a workflow check).
    seed : int
        Campaign seed (>= 0): the drawn truths (``fitting.scattered_drag``)
        and, offset per drop, the cameras' noise.
    shallow : {"region", "all", "none"}, optional
        Where scenes get shallow-penetration physics (:mod:`._truth`);
        default "region" (full) or "none" (quick).
    scatter : bool
        Draw k, d1 about the scaling laws (default); False puts them on the
        laws (the synthetic camera's own default).
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"`seed` must be an integer >= 0, got {seed!r}")
    shallow = (QUICK_SHALLOW if quick else DEMO_SHALLOW) if shallow is None else shallow
    scene_is_shallow(shallow, None)  # checks the mode
    projectiles = QUICK_PROJECTILES if quick else DEMO_DENSITY_PROJECTILES
    media = QUICK_MEDIA if quick else DEMO_FRICTION_MEDIA
    heights = QUICK_HEIGHTS_CM if quick else DEMO_HEIGHTS_CM
    pairs = [(p, DENSITY_MEDIUM) for p in projectiles]
    pairs += [(FRICTION_PROJECTILE, m) for m in media]
    specs = []
    for projectile, medium in pairs:
        if scatter:
            truth = drawn_truth(projectile, medium, seed=seed)
            k, d1 = truth.k, truth.d1
        else:
            k, d1 = (float(v) for v in fitting.predict_drag(projectile, medium))
        light = (fitting.PROJECTILES[projectile].density_g_cm3
                 < SHAPE_EFFECT_DENSITY_RATIO * fitting.MEDIA[medium].density_g_cm3)
        drops = LIGHT_HEIGHTS_CM if light and not quick else heights
        for height in drops:
            reason = shape_effect_reason(projectile, medium, free_fall_cm=height, k=k, d1=d1)
            specs.append(TrialSpec(
                projectile, medium, float(height), seed + len(specs),
                k=float(k), d1=float(d1), truth_seed=seed if scatter else None,
                shallow=scene_is_shallow(shallow, reason), region=reason,
            ))
    return specs


def trial_meta_from_recording(recording, **extra) -> dict:
    """Trial metadata (the store's layout) from a recording's ``meta``.

    :meth:`api.core.TrialMeta.from_recording`: ``projectile`` and ``medium``
    (slug, properties), ``free_fall_cm``, ``camera`` (calibration),
    ``source``, and for synthetic recordings the scalar ``truth`` (k, d1, v0,
    final depth; arrays stay in the recording); ``extra`` keys are kept.
    """
    return TrialMeta.from_recording(recording, **extra).to_dict()


def record_trial(data_dir: str, spec: TrialSpec, campaign: str, recording_options: dict) -> str:
    """Worker: record one synthetic drop and store it as a trial; return its id."""

    recording = acquisition.synthetic_recording(
        spec.projectile, spec.medium, free_fall_cm=spec.free_fall_cm, seed=spec.seed,
        **{**recording_options, **spec.recording_options()},
    )
    store = TrialStore(data_dir)
    trial_id = store.create_trial(trial_meta_from_recording(
        recording, **{CAMPAIGN_KEY: {"name": campaign, "key": spec.key, "spec": asdict(spec)}},
    ))
    store.put_recording(trial_id, recording)
    return trial_id


def existing_trials(store, campaign: str) -> dict[str, str]:
    """Spec key -> trial id of the campaign's trials already recorded in ``store``."""

    found = {}
    for trial_id in select_trials(store):
        tag = store.read_trial(trial_id)["meta"].get(CAMPAIGN_KEY) or {}
        if tag.get("name") == campaign and tag.get("key"):
            found.setdefault(tag["key"], trial_id)
    return found


def record_campaign(
    store,
    specs: Sequence[TrialSpec],
    *,
    campaign: str = "demo",
    recording_options: dict | None = None,
    n_workers: int = 2,
    progress: bool = True,
) -> list[str]:
    """Record every spec not yet in the store (in parallel); return the trial ids in order."""

    recording_options = {**DEFAULT_RECORDING_OPTIONS, **(recording_options or {})}
    have = existing_trials(store, campaign)
    missing = [spec for spec in specs if spec.key not in have]
    bar = tqdm(total=len(specs), initial=len(specs) - len(missing), desc="record",
               unit="trial", disable=not progress)
    try:
        if n_workers <= 1 or len(missing) <= 1:
            for spec in missing:
                have[spec.key] = record_trial(str(store.data_dir), spec, campaign, recording_options)
                bar.update(1)
        else:
            with spawn_pool(n_workers) as pool:
                futures = {
                    pool.submit(record_trial, str(store.data_dir), spec, campaign, recording_options): spec
                    for spec in missing
                }
                for future in as_completed(futures):
                    have[futures[future].key] = future.result()
                    bar.update(1)
    finally:
        bar.close()
    return [have[spec.key] for spec in specs]


def run_campaign(
    data_dir: Path,
    *,
    quick: bool = False,
    seed: int = 0,
    shallow: str | None = None,
    settings: dict | None = None,
    n_workers: int = 2,
    recording_options: dict | None = None,
    progress: bool = True,
    figures: bool = True,
    campaign: str = "demo",
    specs: Sequence[TrialSpec] | None = None,
):
    """Record, process, fit and analyse the demo campaign under ``data_dir``.

    ``quick``, ``seed`` and ``shallow`` choose the drops
    (:func:`campaign_specs`), unless ``specs`` gives them. The analysis
    reads each trial's impact from its stored fit (no second
    ``locate_impact``), so a rerun on a finished store only reads.

    Returns ``(analysis, report, figure_paths)``: the
    :class:`~api.campaign._analysis.CampaignAnalysis`, the reprocess report and
    a dict of written figure paths (empty without ``figures``).
    """

    store = TrialStore(data_dir)
    if specs is None:
        specs = campaign_specs(quick=quick, seed=seed, shallow=shallow)
    defaults = QUICK_RECORDING_OPTIONS if quick else DEFAULT_RECORDING_OPTIONS
    trial_ids = record_campaign(
        store, specs, campaign=campaign,
        recording_options={**defaults, **(recording_options or {})},
        n_workers=n_workers, progress=progress,
    )
    report = run_reprocess(store, trial_ids, settings or {}, n_workers=n_workers, progress=progress)
    fitted = [o.trial_id for o in report.outcomes if o.status != "failed"]
    analysis = analyse_store(store, trial_ids=fitted, n_workers=n_workers, progress=progress,
                             cache=True)
    paths = {}
    if figures and analysis.trials:

        paths = write_figures(analysis, Path(data_dir) / "figures")
    return analysis, report, paths


def within(value: float, truth: float, error: float | None, *, n_sigma: float = 3.0,
           rtol: float = 0.05) -> bool:
    """Whether ``value`` agrees with ``truth`` within n_sigma errors or rtol."""
    if value is None or truth is None or not math.isfinite(value):
        return False
    tolerance = rtol * abs(truth)
    if error is not None and math.isfinite(error):
        tolerance = max(tolerance, n_sigma * error)
    return abs(value - truth) <= tolerance
