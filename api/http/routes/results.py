"""Processing and fit jobs, job status, a trial's tracks and fits (JSON, CSV), joint fits."""

from __future__ import annotations

import json
import math
from typing import Annotated, Literal

import numpy as np

from fastapi import APIRouter, Path, Query, Response, status

from api.core import Conflict, NotFound, fit_json, json_flagged, json_safe
from api.http._deps import Reader, Runner, Store, Writer
from api.http._memo import AnswerMemo
from api.http._responses import READ, WRITE, accepted, errors, model_json
from api.http._schemas import (
    ErrorBody,
    FitCreate,
    FitPublic,
    JobPublic,
    JobsPublic,
    JointFitCreate,
    JointFitPublic,
    ProcessCreate,
    TrackPublic,
    VersionsPublic,
)
from api.jobs import JOB_ID_PATTERN, list_jobs, read_job
from api.pipeline import z_from_surface
from api.store import joint_fit_path

from .trials import TrialId

router = APIRouter(prefix="/api/v1", tags=["results"])

Version = Annotated[int, Path(ge=1, le=10**9, description="Version number (1, 2, ...).")]
JobId = Annotated[str, Path(pattern=JOB_ID_PATTERN, description="Job id.")]
Format = Annotated[Literal["json", "csv"], Query(description="Answer as JSON or CSV.")]
_CSV = {"text/csv": {"schema": {"type": "string"}}}
_SERIES = ("t_s", "z_cm", "v_cm_s", "a_cm_s2", "z_err_cm", "v_err_cm_s", "a_err_cm_s2")
QUEUE_FULL = {429: {"model": ErrorBody, "description": (
    "The job queue (or this caller's share of it) is full; retry after Retry-After seconds."),
    "headers": {"Retry-After": {"schema": {"type": "integer"},
                                "description": "Seconds to wait before retrying."}}}}


def owner(principal) -> str:
    """Whose job it is, for the per-caller queue share (key id, or 'open'/'anonymous')."""
    return principal.key_id or principal.scope


def _csv_cell(value) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return repr(float(value)) if isinstance(value, float) else str(value)


def _csv(header: list[str], rows, comment: str | None = None) -> Response:
    lines = [] if comment is None else [f"# {comment}"]
    lines += [",".join(header)] + [",".join(_csv_cell(v) for v in row) for row in rows]
    return Response("\n".join(lines) + "\n", media_type="text/csv")


@router.post("/trials/{trial_id}/tracks", status_code=status.HTTP_202_ACCEPTED,
             response_model=JobPublic, responses={**WRITE, **errors(404, 409), **QUEUE_FULL})
def create_track(trial_id: TrialId, store: Store, runner: Runner, principal: Writer,
                 response: Response,
                 body: ProcessCreate | None = None) -> dict:
    """Start a processing run (velocimetry) of the trial's recording; 202 + job."""
    if store.read_trial(trial_id)["recording"] is None:
        raise Conflict(f"trial {trial_id!r} has no recording yet; upload or acquire one first")
    settings = (body or ProcessCreate()).as_settings()
    return accepted(response, runner.submit("process", trial_id, {"settings": settings},
                                            owner=owner(principal)))


@router.get("/trials/{trial_id}/tracks", response_model=VersionsPublic,
            responses={**READ, **errors(404)})
def list_tracks(trial_id: TrialId, store: Store, principal: Reader) -> Response:
    """A trial's track versions with their summaries."""
    return model_json(VersionsPublic, {"data": store.track_summaries(trial_id, "tracks")})


@router.get("/trials/{trial_id}/tracks/{version}", response_model=TrackPublic,
            responses={200: {"content": _CSV}, **READ, **errors(404)})
def read_track(
    trial_id: TrialId, version: Version, store: Store, principal: Reader,
    format: Format = "json",
    every: Annotated[int, Query(ge=1, le=10**6, description="Keep every n-th sample.")] = 1,
    max_points: Annotated[int | None, Query(ge=1, le=10**7, description=(
        "Decimate further so at most this many samples are returned."))] = None,
):
    """A track: t, z, v, a and their errors (JSON or CSV, optionally decimated).

    z is from the surface (z = 0 at contact, z < 0 below) once a fit of this
    track has located the contact, else from the first frame; ``z_origin``
    (and the CSV's first line, ``# z_origin: ...``) says which.
    """
    trial = store.read_trial(trial_id)  # 404 for an unknown trial, 409 for a corrupt row
    # a track file never changes; the answer also depends on the fits (the newest of this
    # track places z = 0 at the surface) and on the metadata version (stale): all in the key
    key = (trial_id, trial["created"], version, trial["meta_version"], tuple(trial["fits"]),
           format, every, max_points)
    body = TRACK_ANSWERS.get(key, lambda: _track_answer(store, trial_id, version, format,
                                                        every, max_points))
    return Response(body, media_type="text/csv" if format == "csv" else "application/json")


TRACK_ANSWERS = AnswerMemo(max_entries=256, max_bytes=128 * 2**20)
"""Encoded track answers (JSON or CSV), by everything they depend on: a repeated read is
a look-up instead of an HDF5 read, a flagging pass and an encoding (bench_api.py)."""


def _track_answer(store, trial_id: str, version: int, format: str, every: int,
                  max_points: int | None) -> bytes:
    """A track answer's bytes: CSV, or JSON as the response model ``TrackPublic`` gives it."""
    track = store.read_track(trial_id, version)
    z_cm, z_origin = z_from_surface(track, _contact_of(store, trial_id, int(track["version"])))
    track = {**track, "z_cm": z_cm}
    n = len(track["t_s"])
    if max_points is not None:
        every = max(every, math.ceil(n / max_points))
    valid = np.asarray(track["valid"][::every], dtype=bool)
    if format == "csv":
        columns = {name: json_safe(track[name][::every]) for name in _SERIES}
        header = [*_SERIES, "valid"]
        return _csv(header, zip(*(columns[name] for name in _SERIES), valid.tolist()),
                    comment=f"z_origin: {z_origin}").body
    series = {name: np.asarray(track[name][::every], dtype=float) for name in _SERIES}
    document = json_flagged({
        "trial_id": trial_id, "version": track["version"], "created": track["created"],
        "every": every, **series, "valid": valid, "z_origin": z_origin,
        "cm_per_px": track["cm_per_px"],
        "settings": track["settings"], "quality": track["quality"],
        "provenance": track["provenance"],
        **_verdict_fields(track),
    })
    return TrackPublic.model_validate(document).model_dump_json().encode()


def _contact_of(store, trial_id: str, track_version: int) -> dict | None:
    """The ``impact`` of the newest fit made from ``track_version`` (None before any)."""
    for fit_version in reversed(store.list_fits(trial_id)):
        fit = store.read_fit(trial_id, fit_version)
        if fit.get("track_version") == track_version and fit.get("impact"):
            return fit["impact"]
    return None


def _verdict_fields(track: dict) -> dict:
    """A track's verdict (status, reasons) and whether the trial's metadata changed since."""
    verdict = track.get("verdict") or {}
    return {"status": verdict.get("status"), "reasons": verdict.get("reasons") or [],
            "meta_version": track.get("meta_version", 1), "stale": bool(track.get("stale"))}


@router.post("/trials/{trial_id}/fits", status_code=status.HTTP_202_ACCEPTED,
             response_model=JobPublic, responses={**WRITE, **errors(404, 409), **QUEUE_FULL})
async def create_fit(trial_id: TrialId, store: Store, runner: Runner, principal: Writer,
                     response: Response,
                     body: FitCreate | None = None) -> dict:
    """Start a force-law fit of the trial's track (latest by default); 202 + job."""
    body = body or FitCreate()

    def check() -> None:  # in the thread that commits this submission with the others
        tracks = store.read_trial(trial_id)["tracks"]
        if body.track_version is not None and body.track_version not in tracks:
            raise NotFound(f"trial {trial_id!r} has no track version {body.track_version}")
        if not tracks:
            raise Conflict(f"trial {trial_id!r} has no track yet; POST .../tracks first")

    job = await runner.submit_async("fit", trial_id, body.model_dump(), owner=owner(principal),
                                    check=check)
    return accepted(response, job)


@router.get("/trials/{trial_id}/fits", response_model=VersionsPublic,
            responses={**READ, **errors(404)})
def list_fits(trial_id: TrialId, store: Store, principal: Reader) -> Response:
    """A trial's fit versions with their summaries (k_g_s2, d1_cm, v0_cm_s, f0_dyn, model)."""
    return model_json(VersionsPublic, {"data": store.track_summaries(trial_id, "fits")})


@router.get("/trials/{trial_id}/fits/{version}", response_model=FitPublic,
            responses={200: {"content": _CSV}, **READ, **errors(404)})
def read_fit(trial_id: TrialId, version: Version, store: Store, principal: Reader,
             format: Format = "json"):
    """A fit: k_g_s2, d1_cm, v0_cm_s, f0_dyn, stderr, model, status, ... (JSON or CSV).

    A null that stands for inf or NaN is flagged in ``nonfinite`` (d1_cm:
    "inf" when the inertial term is not supported); the CSV spells it ``inf``.
    """
    fit = store.read_fit(trial_id, version)
    if format == "csv":
        stderr = fit.get("stderr") or {}
        flags = {**{k: v for k, v in (fit.get("nonfinite") or {}).items() if isinstance(v, str)}}
        se_flags = (stderr.get("nonfinite") or {})
        rows = []
        for name, unit in (("k_g_s2", "g/s^2"), ("d1_cm", "cm"), ("v0_cm_s", "cm/s"),
                           ("f0_dyn", "dyn")):
            value = float(flags[name]) if fit.get(name) is None and name in flags else fit.get(name)
            err = (float(se_flags[name]) if stderr.get(name) is None and name in se_flags
                   else stderr.get(name))
            rows.append((name, value, err, unit))
        return _csv(["parameter", "value", "stderr", "units"], rows)
    return model_json(FitPublic, fit)


@router.get("/jobs/{job_id}", response_model=JobPublic, responses={**READ, **errors(404)})
def read_job_status(job_id: JobId, store: Store, principal: Reader) -> Response:
    """A job's status (queued, running, succeeded, failed), progress, result URL, error."""
    return model_json(JobPublic, read_job(store, job_id))


@router.delete("/jobs/{job_id}", response_model=JobPublic,
               responses={**WRITE, **errors(404, 409)})
def cancel_job(job_id: JobId, runner: Runner, principal: Writer) -> dict:
    """Cancel a queued or running job: it ends failed, "cancelled by request" (409 if ended)."""
    return runner.cancel(job_id)


@router.get("/jobs", response_model=JobsPublic, responses=READ)
def list_job_status(
    store: Store, principal: Reader,
    trial_id: Annotated[str | None, Query(pattern=r"^[0-9a-f]{16}$")] = None,
    status_: Annotated[Literal["queued", "running", "succeeded", "failed"] | None,
                       Query(alias="status")] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> dict:
    """Jobs, newest first, optionally of one trial or one status."""
    return {"data": list_jobs(store, trial_id=trial_id, status=status_, limit=limit)}


@router.post("/joint-fits", status_code=status.HTTP_202_ACCEPTED, response_model=JobPublic,
             responses={**WRITE, **errors(404, 409), **QUEUE_FULL})
def create_joint_fit(body: JointFitCreate, store: Store, runner: Runner,
                     principal: Writer, response: Response) -> dict:
    """Start a joint fit (shared k, d1; v0 per trial) over trials with tracks; 202 + job.

    Each trial's latest track is fitted; like the campaign's joint fits and
    the figures, a track made under older metadata (``stale``) or judged
    ``failed`` is refused (409): reprocess the trial first.
    """
    for trial_id in body.trial_ids:
        if not store.read_trial(trial_id)["tracks"]:
            raise Conflict(f"trial {trial_id!r} has no track yet")
        latest = store.track_summaries(trial_id, "tracks")[-1]
        if latest["stale"]:
            raise Conflict(f"trial {trial_id!r}: its latest track (version {latest['version']}) "
                           "is stale (the metadata changed since); POST .../tracks first")
        if latest.get("status") == "failed":
            raise Conflict(f"trial {trial_id!r}: its latest track (version {latest['version']}) "
                           "was judged failed; see its reasons, correct and reprocess")
    return accepted(response, runner.submit("joint_fit", None, body.model_dump(),
                                            owner=owner(principal)))


@router.get("/joint-fits/{job_id}", response_model=JointFitPublic,
            responses={**READ, **errors(404)})
def read_joint_fit(job_id: JobId, store: Store, principal: Reader) -> dict:
    """A joint fit's result (once its job succeeded): k_g_s2, d1_cm shared, v0_cm_s per trial."""
    path = joint_fit_path(store, job_id)
    if not path.is_file():
        raise NotFound(f"no joint fit result for job {job_id!r}")
    return json_flagged(fit_json(json.loads(path.read_text(encoding="utf-8"))))
