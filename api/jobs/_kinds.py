"""What each kind of job does; each returns the URL of its result."""

from __future__ import annotations

import os

from api.core import write_json_atomic
from api.pipeline import acquire_into_trial, fit_stored_trial, fit_stored_trials, process_trial
from api.store import joint_fit_path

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

    acquire_into_trial(store, trial_id, progress=progress, **params)
    return f"{PREFIX}/trials/{trial_id}/recording"


KINDS = {"process": _process, "fit": _fit, "joint_fit": _joint_fit, "acquire": _acquire}
