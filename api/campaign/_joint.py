"""Joint fits of a campaign's groups (k, d1 shared per projectile and medium) and their cache.

The joint fits are the analysis's costliest step (0.1-8 CPU-s per group
with ``model="auto"``; the light projectiles' shallow drops are the
slowest): they run on a process pool and are kept in
``<data>/campaign/joint-<hash>.json`` so that a rerun on a finished store
only reads them.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import fitting
from api.core import fit_json, json_flagged, software_version
from api.jobs import spawn_pool


def _stated_noise(trials: list) -> bool:
    """Whether the trials carry their segments' stated noise (``TrialResult.segment_noise``)."""
    return any(getattr(t, "segment_noise", None) is not None for t in trials)


def joint_fit(trials: list, *, model: str = "auto") -> dict:
    """``fitting.fit_trials`` of the trials' stored segments (k, d1 shared), as fit JSON
    (units in the names, :func:`api.core.fit_json`; non-finite numbers flagged).

    Trials that carry a ``segment_noise`` (``analyse_store(stated_noise=True)``)
    pass it and their ``scale_rel_err``, as ``api.pipeline.fit_stored_trials``
    does: the consistency test is then the score test whitened by that noise.
    """
    segments = [(t.segment_depth_cm, t.segment_speed_cm_s, t.segment_speed_err_cm_s,
                 t.segment_depth_err_cm) for t in trials]
    scale_errors = 0.0
    if _stated_noise(trials):
        segments = [(*segment, getattr(t, "segment_noise", None))
                    for segment, t in zip(segments, trials)]
        scale_errors = [float(getattr(t, "scale_rel_err", 0.0)) for t in trials]
    joint = fitting.fit_trials(segments, m=trials[0].mass_g, model=model,
                               scale_rel_err=scale_errors).to_dict()
    joint["trial_ids"] = [t.trial_id for t in trials]
    return json_flagged(fit_json(joint))


JOINT_CACHE_DIR = "campaign"
"""``<data>/campaign/joint-<hash>.json``: the analysis's joint fits, reused by a rerun."""


def joint_cache_path(data_dir, trials: list, model: str) -> Path:
    """Where a group's joint fit is kept: named by its trials' fit versions, model, software
    (and whether the trials carry their stated noise)."""
    identity = {"trials": [[t.trial_id, t.fit_version] for t in trials],
                "model": model, "software_version": software_version()}
    if _stated_noise(trials):
        identity["stated_noise"] = True
    identity = json.dumps(identity, sort_keys=True)
    digest = hashlib.sha256(identity.encode("utf-8")).hexdigest()[:20]
    return Path(data_dir) / JOINT_CACHE_DIR / f"joint-{digest}.json"


def read_joint(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _joint_or_reason(trials: list, model: str):
    """Worker: the joint fit of a group, or the reason it has none."""
    try:
        return joint_fit(trials, model=model)
    except ValueError as error:
        return f"joint fit: {error}"


def joint_fits(groups: list[list], model: str, n_workers: int) -> list:
    """Each group's joint fit (dict) or reason (str), on ``n_workers`` processes when > 1."""
    if n_workers <= 1 or len(groups) < 2:
        return [_joint_or_reason(members, model) for members in groups]
    with spawn_pool(min(n_workers, len(groups))) as pool:
        return list(pool.map(_joint_or_reason, groups, [model] * len(groups)))
