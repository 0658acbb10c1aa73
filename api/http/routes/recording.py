"""A trial's recording: upload (raw body), download, acquisition runs."""

from __future__ import annotations

from functools import partial
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse

from api.core import Conflict, PayloadTooLarge
from api.http._deps import Config, Reader, Runner, Store, Writer
from api.http._responses import READ, WRITE, accepted, errors
from api.http._schemas import AcquisitionCreate, JobPublic, RecordingSummary
from api.pipeline import (
    MEDIA_TYPES,
    check_decoded_bytes,
    discard,
    media_type,
    parse_upload,
    probe_camera,
    receive_to_file,
)


from .results import QUEUE_FULL
from .trials import TrialId

# the synthetic camera renders frames in float64 before quantising them
_RENDER_BYTES_PER_PX = 8
_DEFAULT_ROWS, _DEFAULT_COLS = 512, 48  # acquisition.Optics defaults

router = APIRouter(prefix="/api/v1/trials", tags=["recordings"])

_BINARY = {"schema": {"type": "string", "format": "binary"}}
_UPLOAD_DOC = {
    "requestBody": {
        "required": True,
        "description": (
            "The recording as the raw request body: an impactlab HDF5 recording "
            "(application/x-hdf5), a multi-page TIFF (image/tiff) or an NPY stack "
            "(application/x-npy) of shape (n, rows, cols); or a high-speed camera's own file: "
            "a Phantom .cine (application/x-phantom-cine), or a Photron .mraw with its .cih "
            "or .cihx as an uncompressed tar holding exactly those two files "
            "(application/x-photron-mraw, or application/x-tar with format=mraw; "
            "`tar -cf drop.tar drop.cih drop.mraw`). Instead of the Content-Type, "
            "`format=` may name the type (with application/octet-stream or no Content-Type). "
            "Camera files keep their own timestamps (t = 0 at the trigger) and the camera's "
            "metadata (make, model, serial, exposure, frame rate, bit depth, trigger time, "
            "source file name and sha256) under /entry/instrument/camera; Photron files need "
            "pyMRAW on the server (pip install \".[mraw]\"), else 415. "
            "TIFF and NPY need "
            "`frame_interval_s` (or the trial's camera.frame_rate_hz). The size limit is the "
            "server's max_upload_bytes setting (default 2 GiB, IMPACTLAB_MAX_UPLOAD_BYTES); "
            "larger bodies get 413 and are never held in memory."
        ),
        "content": {media: _BINARY for media in MEDIA_TYPES},
    }
}


def _check_no_recording(store, trial_id: str) -> dict:
    trial = store.read_trial(trial_id)
    if trial["recording"] is not None:
        raise Conflict(f"trial {trial_id!r} already has a recording (raw data is immutable)")
    return trial


@router.put(
    "/{trial_id}/recording",
    status_code=status.HTTP_201_CREATED,
    response_model=RecordingSummary,
    responses={**WRITE, **errors(404, 408, 409, 413, 415)},
    openapi_extra=_UPLOAD_DOC,
)
async def upload_recording(
    trial_id: TrialId,
    request: Request,
    store: Store,
    principal: Writer,
    settings: Config,
    frame_interval_s: Annotated[float | None, Query(
        gt=0, le=1e3, allow_inf_nan=False,
        description="Frame interval for TIFF/NPY uploads [s].")] = None,
    file_format: Annotated[Literal["hdf5", "tiff", "npy", "cine", "mraw"] | None, Query(
        alias="format",
        description="The upload's format, when the Content-Type does not say it "
                    "(application/octet-stream, none, or application/x-tar for mraw).")] = None,
    filename: Annotated[str | None, Query(
        max_length=255, description="The client's name of a .cine file, kept as the "
                                    "camera's source_file (a tar's member names are used "
                                    "for Photron files).")] = None,
    replace: Annotated[bool, Query(description=(
        "Replace the trial's recording: the old one is kept as recording-<n>.h5, the "
        "metadata get a new version and earlier tracks and fits become stale."))] = False,
) -> dict:
    """Upload a trial's raw recording (raw body; 409 if it has one, unless ``replace``)."""
    kind = media_type(request.headers.get("content-type"), file_format)
    check = store.read_trial if replace else partial(_check_no_recording, store)
    trial = await run_in_threadpool(check, trial_id)
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > settings.max_upload_bytes:
        raise PayloadTooLarge(f"the upload exceeds the limit of {settings.max_upload_bytes} bytes")
    path = await receive_to_file(request.stream(), store.data_dir / "uploads",
                                 settings.max_upload_bytes)
    try:
        recording = await run_in_threadpool(parse_upload, path, kind, trial, frame_interval_s,
                                            max_decoded_bytes=settings.max_decoded_bytes,
                                            filename=filename)
        return await run_in_threadpool(partial(store.put_recording, replace=replace),
                                       trial_id, recording)
    finally:
        discard(path)


@router.get(
    "/{trial_id}/recording",
    response_class=FileResponse,
    responses={200: {"content": {"application/x-hdf5": _BINARY},
                     "description": "The stored HDF5 recording (NeXus layout)."},
               **READ, **errors(404)},
)
def download_recording(trial_id: TrialId, store: Store, principal: Reader) -> FileResponse:
    """Download a trial's raw recording as HDF5."""
    path = store.recording_path(trial_id)
    return FileResponse(path, media_type="application/x-hdf5", filename=f"{trial_id}.h5")


@router.post(
    "/{trial_id}/acquisitions",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=JobPublic,
    responses={**WRITE, **errors(404, 409, 503), **QUEUE_FULL},
)
def create_acquisition(trial_id: TrialId, body: AcquisitionCreate, store: Store,
                       runner: Runner, principal: Writer, response: Response,
                       settings: Config) -> dict:
    """Record into a trial with no recording yet (synthetic or a camera); 202 + job.

    n_frames x rows x cols x 8 bytes (synthetic; a camera: its own frame size, read from
    the opened camera, x its bytes per pixel) must fit the server's memory budget
    (max_decoded_bytes; without n_frames, max_acquisition_frames counts), else 422.
    Frames are streamed to disk as they come.
    A camera source that does not answer is a 503 at once ("auto" falls back to
    the synthetic camera and says so in the recording's metadata, unless the
    server's ``require_camera`` setting forbids it: then the job fails).
    """
    trial = _check_no_recording(store, trial_id)
    geometry = probe_camera(body.source, trial["meta"], body.frame_rate_hz)
    if body.n_frames is not None and body.n_frames > settings.max_acquisition_frames:
        raise ValueError(f"`n_frames` must be <= {settings.max_acquisition_frames}, "
                         f"got {body.n_frames}")
    n_frames = settings.max_acquisition_frames if body.n_frames is None else body.n_frames
    if geometry is None:  # the synthetic camera: the request's size, rendered in float64
        rows = _DEFAULT_ROWS if body.rows is None else body.rows
        cols = _DEFAULT_COLS if body.cols is None else body.cols
        check_decoded_bytes(n_frames * rows * cols * _RENDER_BYTES_PER_PX,
                            f"body: an acquisition of n_frames x rows x cols = {n_frames} x "
                            f"{rows} x {cols} ({_RENDER_BYTES_PER_PX} bytes per pixel while "
                            "rendering)", settings.max_decoded_bytes)
    else:  # the opened camera's own frames (its ROI), as they will be stored and processed
        if body.n_frames is None and geometry.n_frames is not None:
            n_frames = min(n_frames, geometry.n_frames)
        check_decoded_bytes(n_frames * geometry.rows * geometry.cols * geometry.itemsize,
                            f"body: an acquisition of n_frames x rows x cols = {n_frames} x "
                            f"{geometry.rows} x {geometry.cols} from {body.source!r} (its frame "
                            f"size; {geometry.itemsize} bytes per pixel)",
                            settings.max_decoded_bytes)
    params = {**body.model_dump(), "require_camera": settings.require_camera}
    return accepted(response, runner.submit("acquire", trial_id, params,
                                            owner=principal.key_id or principal.scope))
