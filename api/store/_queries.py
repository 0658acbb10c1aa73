"""Queries over the store that several rooms share: trial selection, result paths."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def select_trials(store, *, trial_ids: Sequence[str] | None = None, **filters) -> list[str]:
    """Ids of the store's trials with a recording, filtered (see ``list_trials``)."""
    if trial_ids:
        for trial_id in trial_ids:
            store.read_trial(trial_id)  # NotFound for a bad id, before any work
        return list(trial_ids)
    selected, offset, page = [], 0, 500
    while True:
        rows = store.list_trials(limit=page, offset=offset, has_recording=True, **filters)
        selected += [row["trial_id"] for row in rows]
        if len(rows) < page:
            return selected
        offset += page


def joint_fit_path(store, job_id: str) -> Path:
    """Where a joint-fit job keeps its result."""
    return store.data_dir / "joint-fits" / f"{job_id}.json"
