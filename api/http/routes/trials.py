"""Trials: create, list/search, read, correct (PATCH, versioned), delete."""

from __future__ import annotations

import json
from dataclasses import replace
from datetime import datetime, UTC
from typing import Annotated, Literal

import anyio
import anyio.to_thread
from fastapi import APIRouter, Path, Request, Response, status
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, Field, ValidationError

from api.core import (CameraCalibration, Catalogue, TrialMeta, catalogue_for, json_safe,
                      medium_record, projectile_record)
from api.http._deps import Config, Reader, Store, Writer
from api.http._memo import AnswerMemo
from api.http._threads import ThreadLimit
from api.http._responses import READ, WRITE, errors, model_json
from api.http._schemas import (MetaHistoryPublic, TrialCreate, TrialPublic, TrialsPublic,
                               TrialUpdate)
from api.store import TRIAL_ID_PATTERN, CorruptTrial, TrialStore

router = APIRouter(prefix="/api/v1/trials", tags=["trials"])

TrialId = Annotated[str, Path(pattern=TRIAL_ID_PATTERN, description="Server-generated trial id.")]


def trial_meta(body: TrialCreate, catalogue: Catalogue | None = None) -> TrialMeta:
    """The metadata a trial stores, with materials resolved (mass_g always present)."""
    return TrialMeta(
        projectile=projectile_record(body.projectile, catalogue),
        medium=medium_record(body.medium, catalogue),
        free_fall_cm=body.free_fall_cm,
        total_drop_cm=body.total_drop_cm,
        camera=CameraCalibration(**body.camera.model_dump()),
        g_cm_s2=body.g_cm_s2,
        notes=body.notes,
    )


@router.post("", status_code=status.HTTP_201_CREATED, response_model=TrialPublic, responses=WRITE)
def create_trial(body: TrialCreate, store: Store, principal: Writer, settings: Config) -> dict:
    """Create a trial from validated metadata; the server chooses its id."""
    meta = trial_meta(body, catalogue_for(settings.catalogue))
    return store.read_trial(store.create_trial(meta.to_dict()))


LISTED = AnswerMemo(max_entries=4096, max_bytes=32 * 2**20)
"""Each listed trial's JSON, by its index row's values: a listing of unchanged trials
is then the SQL statement and a look-up per row (~0.5 ms of validation and encoding
saved per 50-trial page: bench_api.py)."""


def _listed(row) -> bytes:
    """The JSON of one listed trial from its index row (kept by the row's values)."""
    return LISTED.get(tuple(row), lambda: _public_json(TrialStore.trial_from_row(row)))


def _public_json(trial: dict) -> bytes:
    """One listed trial as JSON (``TrialPublic``); a trial that is not, listed with ``error``.

    A trial whose stored row cannot be read or does not validate as
    ``TrialPublic`` keeps its place in the listing: its id, creation time,
    what could be read, and ``error`` saying what is wrong (GET of that
    trial answers 409 with the same words).
    """
    error = trial.get("error")
    if error is None:
        try:
            return TrialPublic.model_validate(trial).model_dump_json().encode()
        except ValidationError as invalid:
            issues = "; ".join(f"{'.'.join(map(str, issue['loc']))}: {issue['msg']}"
                               for issue in invalid.errors(include_url=False)[:5])
            error = f"the stored trial does not validate ({issues})"
    created = trial.get("created")
    marked = {
        "trial_id": trial["trial_id"], "created": created if isinstance(created, str) else "",
        "meta": {}, "recording": None, "tracks": [], "fits": [], "latest_fit": None,
        "meta_version": 1, "synthetic": False, "error": error,
    }
    return json.dumps(json_safe(marked), separators=(",", ":")).encode()


class TrialFilters(BaseModel):
    """The listing's query: filters and the page, validated in one pydantic call (FastAPI's
    eleven parameter look-ups cost ~0.4 ms of every listing: bench_api.py)."""

    projectile: str | None = Field(None, max_length=64, description="Catalogue slug.")
    medium: str | None = Field(None, max_length=64, description="Catalogue slug.")
    created_after: datetime | None = Field(None, description="UTC, ISO 8601.")
    created_before: datetime | None = Field(None, description="UTC, ISO 8601.")
    free_fall_min_cm: float | None = Field(None, ge=0, allow_inf_nan=False,
                                           description="Lowest drop height [cm].")
    free_fall_max_cm: float | None = Field(None, ge=0, allow_inf_nan=False,
                                           description="Highest drop height [cm].")
    has_recording: bool | None = None
    fit_status: Literal["ok", "warning", "failed"] | None = Field(
        None, description="Only trials whose latest fit has this verdict.")
    synthetic: bool | None = Field(
        None, description="Only trials from (true) or not from (false) the synthetic camera.")
    limit: int = Field(100, ge=1, le=1000)
    offset: int = Field(0, ge=0, le=10**9)


def _query_parameters(model: type[BaseModel]) -> list[dict]:
    """OpenAPI query parameters of a model's fields (documented as FastAPI would)."""
    schema = model.model_json_schema()
    return [{"name": name, "in": "query", "required": False, "schema": field,
             **({"description": field["description"]} if "description" in field else {})}
            for name, field in schema["properties"].items()]


def _trial_filters(request: Request) -> TrialFilters:
    """The listing's query, validated in one pydantic call (422 naming the parameter)."""
    try:
        return TrialFilters.model_validate(dict(request.query_params))
    except ValidationError as invalid:
        raise RequestValidationError([{**error, "loc": ("query", *error["loc"])}
                                      for error in invalid.errors(include_url=False)]) from None


@router.get("", response_model=TrialsPublic, responses=READ,
            openapi_extra={"parameters": _query_parameters(TrialFilters)})
async def list_trials(request: Request, store: Store, principal: Reader) -> Response:
    """List trials, oldest first, filtered by materials, date, drop height, the latest fit's
    verdict and the synthetic flag. A trial whose stored record cannot be read is listed
    with `error` saying what is wrong."""
    query = _trial_filters(request)
    return await anyio.to_thread.run_sync(_listing, store, query,
                                          limiter=LISTING_THREADS.limiter())


LISTING_THREADS = ThreadLimit(2)
"""Listings computed at once: each is one SQL statement and pure CPU after it, so more
threads only contend (16 clients: 0.45 -> 0.70 of the ceiling, p99 80 -> 31 ms; bench_api.py)."""
def _listing(store, query: TrialFilters) -> Response:
    filters = {
        "projectile": query.projectile, "medium": query.medium,
        "created_after": _utc(query.created_after), "created_before": _utc(query.created_before),
        "free_fall_min_cm": query.free_fall_min_cm, "free_fall_max_cm": query.free_fall_max_cm,
        "has_recording": query.has_recording, "fit_status": query.fit_status,
        "synthetic": query.synthetic,
    }
    limit, offset = query.limit, query.offset
    rows = store.trial_rows(limit=limit, offset=offset, **filters)
    count = store.count_trials(**filters)
    # each trial is validated on its own (one bad row cannot fail the page) and
    # serialized by pydantic's JSON encoder, which is what the response model did
    body = b"".join((b'{"data":[', b",".join(_listed(row) for row in rows),
                     b'],"count":%d,"limit":%d,"offset":%d}' % (count, limit, offset)))
    return Response(body, media_type="application/json")


def _utc(moment: datetime | None) -> str | None:
    if moment is None:
        return None
    if moment.tzinfo is not None:

        moment = moment.astimezone(UTC)
    return moment.replace(tzinfo=None).isoformat(timespec="microseconds") + "+00:00"


@router.get("/{trial_id}", response_model=TrialPublic,
            responses={**READ, **errors(404, 409)})
def read_trial(trial_id: TrialId, store: Store, principal: Reader) -> dict:
    """A trial: metadata, recording summary, track and fit versions, latest fit (409, saying
    what is wrong, when its stored record cannot be read)."""
    trial = store.read_trial(trial_id)
    try:
        return model_json(TrialPublic, trial)
    except ValidationError as invalid:
        issues = "; ".join(f"{'.'.join(map(str, issue['loc']))}: {issue['msg']}"
                           for issue in invalid.errors(include_url=False)[:5])
        raise CorruptTrial(f"trial {trial_id!r} cannot be read from the index: the stored "
                           f"trial does not validate ({issues}); correct or delete it") from None


def updated_meta(current: dict, body: TrialUpdate, catalogue: Catalogue | None = None) -> TrialMeta:
    """The trial's metadata with the fields of ``body`` that were given replaced."""
    record = TrialMeta.from_dict(current)
    given = body.model_fields_set
    changes: dict = {}
    if "projectile" in given and body.projectile is not None:
        changes["projectile"] = projectile_record(body.projectile, catalogue)
    if "medium" in given and body.medium is not None:
        changes["medium"] = medium_record(body.medium, catalogue)
    for name in ("free_fall_cm", "total_drop_cm", "notes", "g_cm_s2"):
        if name in given and (getattr(body, name) is not None or name == "free_fall_cm"):
            changes[name] = getattr(body, name)
    if "camera" in given and body.camera is not None:
        camera = body.camera.model_dump(include=body.camera.model_fields_set)
        changes["camera"] = replace(record.camera, **camera)
    return replace(record, **changes)


@router.patch("/{trial_id}", response_model=TrialPublic,
              responses={**WRITE, **errors(404, 409)})
def update_trial(trial_id: TrialId, body: TrialUpdate, store: Store, principal: Writer,
                 settings: Config) -> dict:
    """Correct a trial's metadata (a new metadata version; earlier tracks and fits become stale)."""
    current = store.read_trial(trial_id)["meta"]
    new = updated_meta(current, body, catalogue_for(settings.catalogue))
    store.update_trial_meta(trial_id, new.to_dict())
    return store.read_trial(trial_id)


@router.get("/{trial_id}/history", response_model=MetaHistoryPublic,
            responses={**READ, **errors(404)})
def read_trial_history(trial_id: TrialId, store: Store, principal: Reader) -> Response:
    """Every version of a trial's metadata, oldest first."""
    return model_json(MetaHistoryPublic, {"data": store.meta_history(trial_id)})


@router.delete("/{trial_id}", status_code=status.HTTP_204_NO_CONTENT,
               responses={**WRITE, **errors(404, 409)})
def delete_trial(trial_id: TrialId, store: Store, principal: Writer) -> Response:
    """Delete a trial and all its files (409 while a job works on it)."""
    store.delete_trial(trial_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
