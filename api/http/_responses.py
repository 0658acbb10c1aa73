"""OpenAPI documentation of the error answers each route can give, and answers as JSON."""

from __future__ import annotations

from fastapi import Response
from pydantic import BaseModel

from ._schemas import ErrorBody

_DESCRIPTIONS = {
    400: ("A Host header that is not one of the server's trusted hosts (the DNS-rebinding "
          "guard)."),
    401: "Missing or invalid API key (Authorization: Bearer <key>).",
    403: "The API key's scope does not allow this.",
    404: "Unknown trial, version or job.",
    409: "Conflicts with the current state.",
    413: "Upload larger than the configured limit.",
    415: "Unsupported Content-Type.",
    408: ("The request body stalled: no data arrived within the server's body_timeout_s "
          "(slow clients do not hold a socket forever); send it again."),
    422: "Invalid value; the detail names the field.",
    429: ("Too many jobs: the queue (or this caller's share of it) is full; retry after "
          "the Retry-After header's seconds."),
    503: ("Camera unavailable, the trial index busy (Retry-After) or the data directory "
          "held by another server."),
    507: ("Insufficient storage: the data directory's disk is full (or over quota); nothing "
          "was written and reads still work."),
}


def errors(*codes: int) -> dict:
    """``responses=`` entries for the given error status codes."""
    return {code: {"model": ErrorBody, "description": _DESCRIPTIONS[code]} for code in codes}


READ = errors(400, 401, 422)
WRITE = errors(400, 401, 403, 422, 507)


def accepted(response, job: dict) -> dict:
    """A 202 answer for a new job: its fields, with ``Location`` pointing at its status."""
    response.headers["Location"] = f"/api/v1/jobs/{job['job_id']}"
    return job


def model_json(model: type[BaseModel], value) -> Response:
    """``value`` validated as the route's ``response_model`` and encoded, as FastAPI would.

    A sync route that returns a dict has FastAPI validate it in a second
    thread-pool round trip after the route's own (~0.2-0.5 ms of server CPU
    per request under load: bench_api.py); validated and encoded here, in
    the route's thread, the answer is returned as is.
    """
    validated = value if isinstance(value, model) else model.model_validate(value)
    return Response(validated.model_dump_json(), media_type="application/json")
