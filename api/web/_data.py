"""JSON and PNG the pages need beyond the public API (prefix /web/api).

The trials table (sorted over all matching trials, with errors, final depth
and the latest job), a recording's frames and kymograph as PNG, a fit's v(z)
data with the fitted curve and residuals, a track's HDF5 file, and the
campaign as numbers. Reads only, with the API's own read dependency.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from datetime import date, timedelta
from typing import Annotated, Literal

import numpy as np
from fastapi import APIRouter, Path, Query, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse

import acquisition
import fitting

from ._bridge import (PAPER_EXPONENTS, SCALING_LABELS, TRIAL_ID_PATTERN, NotFound, Reader, Store,
                      analyse_store, fit_params, impact_segment, json_flagged, list_jobs,
                      read_fit_json)
from ._images import frame_png, frame_stack, kymograph_png

router = APIRouter(prefix="/web/api", include_in_schema=False)

TrialId = Annotated[str, Path(pattern=TRIAL_ID_PATTERN)]
Version = Annotated[int, Path(ge=1, le=10**9)]
SortKey = Literal["created", "projectile", "medium", "free_fall_cm", "v0", "depth", "k", "d1",
                  "model", "status"]
_NO_CACHE = {"Cache-Control": "no-store"}


def _day(moment: date | None, *, next_day: bool = False) -> str | None:
    """A date as the store's UTC timestamp strings (start of that day or the next)."""
    if moment is None:
        return None
    if next_day:
        moment = moment + timedelta(days=1)
    return f"{moment.isoformat()}T00:00:00.000000+00:00"


def _finite(value) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _d1(fit: dict) -> float | None:
    """d1 [cm] for the pages: a number, inf (no inertial drag: null flagged
    ``"nonfinite": {"d1_cm": "inf"}`` in the JSON) or None (unknown)."""
    value = fit.get("d1_cm")
    if value is None and ((fit.get("nonfinite") or {}).get("d1_cm") == "inf"):
        return math.inf
    if value is not None and float(value) == math.inf:
        return math.inf
    return _finite(value)


def _fit_row(fit: dict | None) -> dict | None:
    """What the table shows of a fit: parameters with errors, model, v0 and final depth."""
    if not fit:
        return None
    fit = read_fit_json(fit)
    stderr = fit.get("stderr") or {}
    impact = fit.get("impact") or {}
    return {
        "version": fit.get("version"), "model": fit.get("model"), "success": fit.get("success"),
        "k_g_s2": _finite(fit.get("k_g_s2")), "k_err_g_s2": _finite(stderr.get("k_g_s2")),
        "d1_cm": _d1(fit), "d1_err_cm": _finite(stderr.get("d1_cm")),
        "v0_cm_s": _finite(fit.get("v0_cm_s")), "v0_err_cm_s": _finite(stderr.get("v0_cm_s")),
        "depth_cm": _finite(impact.get("depth_cm")),
        "status": fit.get("status"),
        "reasons": [reason.get("message") for reason in fit.get("reasons") or []
                    if isinstance(reason, dict)],
    }


def _summary_row(trial: dict) -> dict:
    meta = trial["meta"]
    projectile, medium = meta.get("projectile") or {}, meta.get("medium") or {}
    latest = read_fit_json(trial.get("latest_fit") or {})
    return {
        "trial_id": trial["trial_id"], "created": trial["created"],
        "projectile": projectile.get("slug"), "projectile_name": projectile.get("name"),
        "medium": medium.get("slug"), "medium_name": medium.get("name"),
        "free_fall_cm": meta.get("free_fall_cm"), "total_drop_cm": meta.get("total_drop_cm"),
        "n_frames": (trial.get("recording") or {}).get("n_frames"),
        "tracks": len(trial["tracks"]), "fits": len(trial["fits"]),
        "fit": {"k_g_s2": _finite(latest.get("k_g_s2")), "d1_cm": _d1(latest),
                "v0_cm_s": _finite(latest.get("v0_cm_s")), "model": latest.get("model")}
        if latest else None,
    }


def _latest_job(store, trial_id: str) -> dict | None:
    jobs = list_jobs(store, trial_id=trial_id, limit=1)
    if not jobs:
        return None
    job = jobs[0]
    return {key: job[key] for key in ("job_id", "kind", "status", "progress", "error")}


def _sort_value(row: dict, key: str):
    """A sortable (missing last, then value) pair for ``key``."""
    fit = row.get("fit") or {}
    value = {
        "created": row["created"], "projectile": row["projectile"], "medium": row["medium"],
        "free_fall_cm": row["free_fall_cm"], "v0": fit.get("v0_cm_s"),
        "depth": fit.get("depth_cm"), "k": fit.get("k_g_s2"),
        "d1": fit.get("d1_cm"), "model": fit.get("model"),
        "status": (row.get("job") or {}).get("status"),
    }[key]
    return (value is None, value if value is not None else 0)


@router.get("/trials")
def trials_table(
    store: Store,
    principal: Reader,
    projectile: Annotated[str | None, Query(max_length=64)] = None,
    medium: Annotated[str | None, Query(max_length=64)] = None,
    created_from: Annotated[date | None, Query(description="First day, UTC.")] = None,
    created_to: Annotated[date | None, Query(description="Last day (inclusive), UTC.")] = None,
    sort: SortKey = "created",
    order: Literal["asc", "desc"] = "asc",
    limit: Annotated[int, Query(ge=1, le=500)] = 25,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> dict:
    """The trials table: all matching trials sorted by ``sort``, one page of rows."""
    filters = {"projectile": projectile or None, "medium": medium or None,
               "created_after": _day(created_from), "created_before": _day(created_to,
                                                                           next_day=True)}
    count = store.count_trials(**filters)
    if sort == "created":  # the store's own order: read one page only
        if order == "asc":
            trials = store.list_trials(limit=limit, offset=offset, **filters)
        else:
            start = max(0, count - offset - limit)
            trials = store.list_trials(limit=max(0, count - offset - start), offset=start,
                                       **filters)[::-1] if offset < count else []
        offset_in_rows = 0
    else:  # sorted over every matching trial
        trials = store.list_trials(limit=max(count, 1), offset=0, **filters)
        offset_in_rows = offset
    rows = [_summary_row(trial) for trial in trials]
    fitted = {row["trial_id"] for row in rows if row["fits"]}

    def complete(row: dict) -> None:
        if row["trial_id"] in fitted and "k_err_g_s2" not in (row["fit"] or {}):
            row["fit"] = _fit_row(store.read_fit(row["trial_id"]))
        if "job" not in row:
            row["job"] = _latest_job(store, row["trial_id"])

    if sort == "depth":
        for row in rows:
            complete(row)
    elif sort == "status":
        for row in rows:
            row["job"] = _latest_job(store, row["trial_id"])
    if sort != "created":
        rows.sort(key=lambda row: _sort_value(row, sort), reverse=(order == "desc"))
        if order == "desc":  # missing values last in both orders
            rows.sort(key=lambda row: _sort_value(row, sort)[0])
    page = rows[offset_in_rows:offset_in_rows + limit]
    for row in page:
        complete(row)
    return {"count": count, "limit": limit, "offset": offset, "sort": sort, "order": order,
            "data": json_flagged(page)}


def _stack(store, trial_id: str):
    return frame_stack(store.recording_path(trial_id), acquisition.read_recording)


@router.get("/trials/{trial_id}/frames/{index}.png")
async def read_frame(trial_id: TrialId, index: Annotated[int, Path(ge=0, le=10**9)],
                     store: Store, principal: Reader) -> Response:
    """Frame ``index`` of the trial's recording as PNG (time in ``X-Frame-Time-S``)."""
    stack = await run_in_threadpool(_stack, store, trial_id)
    n = stack.frames.shape[0]
    if index >= n:
        raise NotFound(f"trial {trial_id!r} has {n} frames; no frame {index}")
    png = await run_in_threadpool(frame_png, stack, index)
    headers = {"X-Frame-Time-S": repr(float(stack.timestamps_s[index])),
               "X-Frame-Count": str(n), "Cache-Control": "private, max-age=3600"}
    return Response(png, media_type="image/png", headers=headers)


@router.get("/trials/{trial_id}/kymograph.png")
async def read_kymograph(trial_id: TrialId, store: Store, principal: Reader,
                         max_columns: Annotated[int, Query(ge=16, le=8000)] = 1200) -> Response:
    """The recording's column profile (rows) against time (columns) as PNG."""
    stack = await run_in_threadpool(_stack, store, trial_id)
    png, every = await run_in_threadpool(kymograph_png, stack, max_columns)
    t = stack.timestamps_s
    headers = {"X-Every": str(every), "X-Frame-Count": str(t.size),
               "X-T-Start-S": repr(float(t[0])), "X-T-End-S": repr(float(t[-1])),
               "Cache-Control": "private, max-age=3600"}
    return Response(png, media_type="image/png", headers=headers)


@router.get("/trials/{trial_id}/tracks/{version}/file")
def download_track(trial_id: TrialId, version: Version, store: Store,
                   principal: Reader) -> FileResponse:
    """A track version's HDF5 file (NeXus layout)."""
    if version not in store.read_trial(trial_id)["tracks"]:
        raise NotFound(f"trial {trial_id!r} has no track version {version}")
    path = store.trial_dir(trial_id) / f"track-{version}.h5"
    return FileResponse(path, media_type="application/x-hdf5",
                        filename=f"{trial_id}-track-{version}.h5")


def _decimate(n: int, max_points: int) -> slice:
    return slice(None, None, max(1, math.ceil(n / max_points)))


_SEGMENTS: OrderedDict[tuple, tuple[dict, dict]] = OrderedDict()
_SEGMENTS_SIZE = 8
_segments_lock = threading.Lock()


def _fit_segment(store, trial_id: str, fit: dict, g: float) -> tuple[dict, dict]:
    """The samples the fit was made from (``impact_segment`` of its track), cached.

    Locating the impact again costs what the fit did (seconds for a long
    track); fit and track versions never change, so the answer is kept.
    """
    key = (str(store.data_dir), trial_id, int(fit["version"]))
    with _segments_lock:
        if key in _SEGMENTS:
            _SEGMENTS.move_to_end(key)
            return _SEGMENTS[key]
    answer = impact_segment(store.read_track(trial_id, fit.get("track_version")), g=g)
    with _segments_lock:
        _SEGMENTS[key] = answer
        while len(_SEGMENTS) > _SEGMENTS_SIZE:
            _SEGMENTS.popitem(last=False)
    return answer


def _curve(store, trial_id: str, version: int, max_points: int, samples: bool) -> dict:
    trial = store.read_trial(trial_id)
    if version not in trial["fits"]:
        raise NotFound(f"trial {trial_id!r} has no fit version {version}")
    fit = store.read_fit(trial_id, version)
    g = float(fit.get("g_cm_s2") or trial["meta"].get("g_cm_s2") or fitting.G_CM_S2)
    law = fit_params(fit)
    params = {"m": float(fit["mass_g"]), "k": law["k"], "d1": law["d1"], "g": g, "f0": law["f0"]}
    v0 = law["v0"]
    final = float(fitting.final_depth(v0, **params))
    answer = {"trial_id": trial_id, "fit_version": version,
              "track_version": fit.get("track_version"), "final_depth_cm": final,
              "impact": fit.get("impact")}
    if samples:
        segment, impact = _fit_segment(store, trial_id, fit, g)
        depth = np.asarray(segment["depth_cm"], dtype=float)
        speed = np.asarray(segment["speed_cm_s"], dtype=float)
        model = np.asarray(fitting.speed_at_depth(depth, v0, **params), dtype=float)
        keep = _decimate(depth.size, max_points)
        err = segment["speed_err_cm_s"]
        answer.update({
            "n_points": int(depth.size), "every": keep.step,
            "depth_cm": depth[keep], "speed_cm_s": speed[keep],
            "speed_err_cm_s": None if err is None else np.asarray(err, dtype=float)[keep],
            "fit_speed_cm_s": model[keep], "residual_cm_s": (speed - model)[keep],
            "impact": impact,
        })
        top = final if math.isfinite(final) else float(np.nanmax(depth))
    else:
        impact = fit.get("impact") or {}
        top = final if math.isfinite(final) else float(impact.get("depth_cm") or 0.0)
    grid = np.linspace(0.0, top, 400)
    answer["curve_depth_cm"] = grid
    answer["curve_speed_cm_s"] = np.asarray(fitting.speed_at_depth(grid, v0, **params),
                                            dtype=float)
    return json_flagged(answer)


@router.get("/trials/{trial_id}/fits/{version}/curve")
async def read_fit_curve(
    trial_id: TrialId, version: Version, store: Store, principal: Reader,
    max_points: Annotated[int, Query(ge=10, le=10**7)] = 2000,
    samples: Annotated[bool, Query(description="Also the fitted samples and residuals "
                                               "(slow for a long track the first time).")] = True,
) -> dict:
    """The fitted curve v(depth), and the fit's own samples (decimated) with residuals."""
    return await run_in_threadpool(_curve, store, trial_id, version, max_points, samples)


def _campaign(store) -> dict:
    analysis = analyse_store(store)
    exponents, labels = PAPER_EXPONENTS, SCALING_LABELS
    groups = [{
        "projectile": g.projectile, "medium": g.medium, "n_trials": len(g.trials),
        "trial_ids": [t.trial_id for t in g.trials], "model": g.joint.get("model"),
        "k_g_s2": g.k, "k_err_g_s2": g.k_err, "d1_cm": g.d1, "d1_err_cm": g.d1_err,
        "consistent": g.joint.get("consistent"),
        "predicted_k_g_s2": g.predicted_k, "predicted_d1_cm": g.predicted_d1,
        "n_synthetic": g.n_synthetic,
    } for g in analysis.groups]
    scalings = [{
        "name": name, "label": labels.get(name, name), "paper_exponent": exponents.get(name),
        "exponent": panel.exponent if panel else None,
        "exponent_err": panel.exponent_err if panel else None,
    } for name in exponents for panel in [analysis.scalings.get(name)]]
    return json_flagged({
        "n_trials": len(analysis.trials), "n_synthetic": analysis.n_synthetic,
        "groups": groups, "scalings": scalings,
        "skipped": [{"trial_id": t, "reason": r} for t, r in analysis.skipped],
        "left_out": [{"trial_id": t, "reason": r} for t, r in analysis.left_out]})


@router.get("/campaign")
async def read_campaign(store: Store, principal: Reader) -> Response:
    """Joint fits per projectile and medium with consistency, and the scaling exponents."""
    from fastapi.responses import JSONResponse

    return JSONResponse(await run_in_threadpool(_campaign, store), headers=_NO_CACHE)
