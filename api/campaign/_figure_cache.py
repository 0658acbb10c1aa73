"""The cache of rendered figures, one file per figure, format, query and store state.

Rendered bytes are kept in ``<data>/campaign/figure-<name>-<query>-<state>.<fmt>``
(:func:`cached_figures`), named by the figure, the format, the query and
the state of the store the figure depends on: each selected trial's id,
metadata version, latest track version and usable fit version. A new fit or
track, a metadata edit or a deleted trial changes that name, so the old
bytes are never served again (and are removed when the new ones are written).
Drawing is :mod:`api.campaign._figures`' job.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from api.core import NotFound, atomic_path, software_version
from api.store import select_trials

from . import _figures
from ._analysis import analyse_store
from ._figures import FIGURES, _write


FIGURE_CACHE_DIR = "campaign"
"""``<data>/campaign/figure-<name>-<query>-<state>.<fmt>``: rendered figures."""


def _digest(value) -> str:
    text = json.dumps(value, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def figure_state(store, trial_ids) -> list:
    """What a figure of ``trial_ids`` depends on: per trial [id, metadata version,
    latest track version, usable fit version, left-out reason, synthetic]."""
    state = []
    for trial_id in trial_ids:
        trial = store.read_trial(trial_id)
        version, reason = store.usable_fit(trial_id) if trial["fits"] else (None, None)
        state.append([trial_id, trial.get("meta_version", 1), max(trial["tracks"], default=None),
                      version, reason, bool(trial.get("synthetic"))])
    return state


def selection_summary(state: list) -> dict:
    """From a :func:`figure_state`: trials drawn, left out (reason -> count), synthetic drawn."""
    used = [row for row in state if row[3] is not None]
    left_out: dict[str, int] = {}
    for row in state:
        if row[4] is not None:
            left_out[row[4]] = left_out.get(row[4], 0) + 1
    return {"n_trials": len(used), "left_out": left_out,
            "n_synthetic": sum(bool(row[5]) for row in used)}


def figure_cache_path(store, name: str, *, fmt: str, trial_ids, model: str = "auto",
                      query: dict | None = None) -> Path:
    """Where figure ``name`` of this store state, format and query is kept."""
    _figures._check(name, fmt)
    query_hash = _digest({"query": query or {}, "model": model, "software": software_version()})
    state_hash = _digest(figure_state(store, trial_ids))
    return (Path(store.data_dir) / FIGURE_CACHE_DIR
            / f"figure-{name}-{query_hash}-{state_hash}.{fmt}")


def cached_figures(store, names=None, *, fmt: str = "png", trial_ids=None, model: str = "auto",
                   query: dict | None = None, n_workers: int = 1) -> dict[str, bytes]:
    """Figures ``names`` (all by default) of the store's trials, rendered or from the cache.

    ``trial_ids`` selects the trials (all by default; ``query`` names the
    selection, e.g. ``{"projectile": ..., "medium": ...}``). Bytes are reused
    while the store state of :func:`figure_state` is unchanged; the analysis
    (:func:`analyse_store`, with its joint-fit cache) runs only when a figure
    must be drawn.

    Raises
    ------
    NotFound
        If no selected trial has a usable fit (the message says how many
        were left out and why).
    """
    names = list(names or FIGURES)
    trial_ids = list(select_trials(store) if trial_ids is None else trial_ids)
    out, analysis = {}, None
    for name in names:
        path = figure_cache_path(store, name, fmt=fmt, trial_ids=trial_ids, model=model,
                                 query=query)
        try:
            out[name] = path.read_bytes()
            continue
        except OSError:
            pass
        if analysis is None:
            analysis = analyse_store(store, trial_ids=trial_ids, model=model, cache=True,
                                     n_workers=n_workers)
            if not analysis.trials:
                counts = analysis.left_out_counts()
                why = (" (left out: " + ", ".join(f"{n} {r}" for r, n in sorted(counts.items()))
                       + ")") if counts else ""
                raise NotFound(f"the store has no usable fits to draw{why}")
        out[name] = _figures._render(analysis, name, fmt)
        path.parent.mkdir(parents=True, exist_ok=True)
        for old in path.parent.glob("-".join(path.stem.split("-")[:3]) + f"-*.{fmt}"):
            old.unlink(missing_ok=True)  # the same figure and query of an earlier store state
        with atomic_path(path, exclusive=False) as tmp:
            tmp.write_bytes(out[name])
    return out


def cached_figure(store, name: str, **options) -> bytes:
    """One figure through :func:`cached_figures` (same options)."""
    return cached_figures(store, [name], **options)[name]


def write_store_figures(store, out_dir: Path, names=None, *, fmt: str = "png",
                        **options) -> dict[str, Path]:
    """Write figures ``names`` of a store to ``out_dir`` (through the cache); return the paths."""
    return _write(out_dir, cached_figures(store, names, fmt=fmt, **options), fmt)


__all__ = ["cached_figure", "cached_figures", "figure_cache_path", "figure_state",
           "selection_summary", "write_store_figures"]
