"""What each kind of job does; each returns the URL of its result."""

from __future__ import annotations

import os

from ._atomic import write_json_atomic
from ._jobs import joint_fit_path
from ._pipeline import fit_stored_trial, fit_stored_trials, process_trial

PREFIX = "/api/v1"


def _process(store, job_id, trial_id, params, progress) -> str:
    version = process_trial(store, trial_id, params.get("settings"), progress=progress)
    return f"{PREFIX}/trials/{trial_id}/tracks/{version}"


def _fit(store, job_id, trial_id, params, progress) -> str:
    progress(0.1)
    version = fit_stored_trial(store, trial_id, params.get("track_version"),
                               model=params.get("model", "auto"))
    return f"{PREFIX}/trials/{trial_id}/fits/{version}"


def _joint_fit(store, job_id, trial_id, params, progress) -> str:
    progress(0.1)
    result = fit_stored_trials(store, params["trial_ids"], model=params.get("model", "auto"))
    path = joint_fit_path(store, job_id)
    os.makedirs(path.parent, exist_ok=True)
    write_json_atomic(path, {**result, "job_id": job_id})
    return f"{PREFIX}/joint-fits/{job_id}"


def _acquire(store, job_id, trial_id, params, progress) -> str:
    from ._acquire import acquire_into_trial

    acquire_into_trial(store, trial_id, progress=progress, **params)
    return f"{PREFIX}/trials/{trial_id}/recording"


KINDS = {"process": _process, "fit": _fit, "joint_fit": _joint_fit, "acquire": _acquire}
