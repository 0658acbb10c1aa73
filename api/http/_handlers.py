"""The one place where domain errors become HTTP answers (JSON ``{"detail": ...}``).

Every detail passes through :func:`api.core._errors.public_message`: no
absolute path (the data directory becomes ``<data>``) or process id reaches
a client. A full disk is 507 for the write that met it (reads go on); an
SQLite index that stays locked is 503 with Retry-After; a queue over its
limit 429 with Retry-After.
"""

from __future__ import annotations

import errno
import logging
import sqlite3

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

import acquisition
import fitting
from api.core import (
    Conflict,
    InvalidInput,
    NotFound,
    PayloadTooLarge,
    UnsupportedMediaType,
    json_safe,
)
from api.core import DataDirBusy, InsufficientStorage, TooManyJobs, public_message

from ._deps import app_settings

log = logging.getLogger("impactlab.api")
_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
DISK_FULL = ("insufficient storage: the data directory's disk is full (or over quota); "
             "nothing was written, reads still work")


def _roots(request: Request | None) -> tuple[str, ...]:
    if request is None:
        return ()
    try:
        data_dir = app_settings(request.app).data_dir
    except Exception:  # settings that cannot be built: redact generic paths only
        return ()
    return (str(data_dir.resolve()), str(data_dir))


def _error(status_code: int, detail, headers: dict | None = None,
           request: Request | None = None) -> JSONResponse:
    if isinstance(detail, str):
        detail = public_message(detail, *_roots(request))
    return JSONResponse({"detail": json_safe(detail)}, status_code=status_code, headers=headers)


def disk_full(error: BaseException) -> bool:
    """Whether an OSError or SQLite error means the disk (or quota) is full."""
    if isinstance(error, OSError):
        return error.errno in _FULL_ERRNOS
    if isinstance(error, sqlite3.OperationalError):
        return "disk is full" in str(error)
    return False


def _domain_status() -> list[tuple[type[BaseException], int]]:
    """(exception class, HTTP status), most specific first."""
    pairs: list[tuple[type[BaseException], int]] = [
        (NotFound, 404), (Conflict, 409), (PayloadTooLarge, 413), (UnsupportedMediaType, 415),
        (InvalidInput, 422), (InsufficientStorage, 507),
    ]
    pairs += [(acquisition.CameraUnavailable, 503), (acquisition.TriggerTimeout, 503)]
    # a solver past its iteration budget: the input is too expensive to answer
    pairs.append((fitting.SolverBudgetExceeded, 422))
    # NoRealDepth, ImpactNotFound, NoStripes, RecordingFormatError and the
    # argument checks of every package are ValueErrors: the input has no answer.
    pairs.append((ValueError, 422))
    # inputs that pass validation but overflow a computation (a date at the
    # end of the calendar, a tiny diameter cubed): no answer for that input
    pairs.append((ArithmeticError, 422))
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
    """Map domain errors to JSON ``{"detail": ...}`` answers (404, 409, 413, 415, 422, 429,
    503, 507)."""

    async def validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        return _error(422, validation_issues(exc.errors()))

    async def http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        # FastAPI answers an unparsable body with 400; here every bad input is 422
        status_code = 422 if exc.status_code == 400 else exc.status_code
        return _error(status_code, exc.detail, getattr(exc, "headers", None), request)

    async def too_many(request: Request, exc: TooManyJobs) -> JSONResponse:
        return _error(429, str(exc), {"Retry-After": str(exc.retry_after_s)}, request)

    async def busy(request: Request, exc: DataDirBusy) -> JSONResponse:
        log.error("%s", exc)  # the log may name the pid; the client is not told
        return _error(503, "another impactlab server is using this data directory",
                      {"Retry-After": "30"}, request)

    async def storage(request: Request, exc: Exception) -> JSONResponse:
        if disk_full(exc):
            log.error("disk full: %s", exc)
            return _error(507, DISK_FULL, None, request)
        if isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc):
            log.warning("index busy: %s", exc)
            return _error(503, "the trial index is busy; retry shortly", {"Retry-After": "1"},
                          request)
        log.exception("unexpected %s", type(exc).__name__, exc_info=exc)
        return _error(500, "internal error (logged by the server)", None, request)

    app.add_exception_handler(RequestValidationError, validation)
    app.add_exception_handler(StarletteHTTPException, http)
    app.add_exception_handler(TooManyJobs, too_many)
    app.add_exception_handler(DataDirBusy, busy)
    app.add_exception_handler(OSError, storage)
    app.add_exception_handler(sqlite3.OperationalError, storage)
    for cls, status_code in _domain_status():
        async def handler(request: Request, exc: Exception, status_code=status_code):
            if status_code == 503:
                log.warning("camera unavailable: %s", exc)
            return _error(status_code, str(exc) or type(exc).__name__, None, request)

        app.add_exception_handler(cls, handler)
