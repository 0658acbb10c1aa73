"""The one place where domain errors become HTTP answers (JSON ``{"detail": ...}``)."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

import acquisition
from api.core import (
    Conflict,
    InvalidInput,
    NotFound,
    PayloadTooLarge,
    UnsupportedMediaType,
    json_safe,
)

log = logging.getLogger("impactlab.api")


def _error(status_code: int, detail, headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"detail": json_safe(detail)}, status_code=status_code, headers=headers)


def _domain_status() -> list[tuple[type[BaseException], int]]:
    """(exception class, HTTP status), most specific first."""
    pairs: list[tuple[type[BaseException], int]] = [
        (NotFound, 404), (Conflict, 409), (PayloadTooLarge, 413), (UnsupportedMediaType, 415),
        (InvalidInput, 422),
    ]
    pairs += [(acquisition.CameraUnavailable, 503), (acquisition.TriggerTimeout, 503)]
    # NoRealDepth, ImpactNotFound, NoStripes, RecordingFormatError and the
    # argument checks of every package are ValueErrors: the input has no answer.
    pairs.append((ValueError, 422))
    return pairs


_UNION_TAGS = {"str", "int", "float", "bool", "list", "dict", "none"}


def _clean_loc(loc) -> list:
    """A pydantic error location without union-member tags (``str``, ``...Spec``)."""
    out = []
    for part in loc:
        if isinstance(part, int):
            out.append(part)
        elif part in _UNION_TAGS or "[" in part or part.endswith("Spec"):
            continue
        else:
            out.append(str(part))
    return out


def validation_issues(errors) -> list[dict]:
    """Request validation errors as JSON-safe {loc, msg, type}, union noise removed.

    A union's failed alternative (``str`` when an object was sent) is dropped
    when another issue points inside the same field.
    """
    issues = [{"loc": _clean_loc(err.get("loc", ())), "msg": str(err.get("msg", "")),
               "type": str(err.get("type", ""))} for err in errors]
    deeper = [i["loc"] for i in issues]
    kept = [issue for issue in issues
            if not any(len(other) > len(issue["loc"]) and other[:len(issue["loc"])] == issue["loc"]
                       for other in deeper)]
    unique = []
    for issue in kept:
        if issue not in unique:
            unique.append(issue)
    return unique


def install_exception_handlers(app: FastAPI) -> None:
    """Map domain errors to JSON ``{"detail": ...}`` answers (404, 409, 413, 415, 422, 503)."""

    async def validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        return _error(422, validation_issues(exc.errors()))

    async def http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        # FastAPI answers an unparsable body with 400; here every bad input is 422
        status_code = 422 if exc.status_code == 400 else exc.status_code
        return _error(status_code, exc.detail, getattr(exc, "headers", None))

    app.add_exception_handler(RequestValidationError, validation)
    app.add_exception_handler(StarletteHTTPException, http)
    for cls, status_code in _domain_status():
        async def handler(request: Request, exc: Exception, status_code=status_code):
            if status_code == 503:
                log.warning("camera unavailable: %s", exc)
            return _error(status_code, str(exc) or type(exc).__name__)

        app.add_exception_handler(cls, handler)
