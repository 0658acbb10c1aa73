"""The app factory and the one place where domain errors become HTTP answers."""

from __future__ import annotations

import importlib
import importlib.util
import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

import acquisition
import fitting
import velocimetry

from ._errors import Conflict, InvalidInput, NotFound, PayloadTooLarge, UnsupportedMediaType
from ._jsonsafe import json_safe
from ._settings import Settings, get_settings
from ._version import software_version

log = logging.getLogger("impactlab.api")

_ROUTERS = ("_routes_system", "_routes_trials", "_routes_recording", "_routes_results",
            "_routes_predict", "_routes_figures")


def _error(status_code: int, detail, headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"detail": json_safe(detail)}, status_code=status_code, headers=headers)


def _domain_status() -> list[tuple[type[BaseException], int]]:
    """(exception class, HTTP status), most specific first."""
    pairs: list[tuple[type[BaseException], int]] = [
        (NotFound, 404), (Conflict, 409), (PayloadTooLarge, 413), (UnsupportedMediaType, 415),
        (InvalidInput, 422),
    ]
    for package in (acquisition, velocimetry, fitting):
        for name in ("CameraUnavailable", "TriggerTimeout"):
            cls = getattr(package, name, None)
            if isinstance(cls, type):
                pairs.append((cls, 503))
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


@asynccontextmanager
async def _lifespan(app: FastAPI):
    yield
    for _, runner in list(app.state.services.values()):
        runner.shutdown()
    app.state.services.clear()


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the HTTP service.

    Parameters
    ----------
    settings : Settings, optional
        Used instead of :func:`get_settings` (environment) when given; tests
        may also override ``get_settings`` through ``app.dependency_overrides``.
    """
    app = FastAPI(
        title="impactlab",
        version=software_version(),
        summary="Granular impact trials: recordings, striped-rod tracks, force-law fits, predictions.",
        description=(
            "Stores trials (one directory each, immutable raw recording, versioned tracks and "
            "fits), runs processing and fits as jobs, and predicts penetration depths from the "
            "Katsuragi-Durian force law m a = -m g + m v^2/d1 + k|z|. CGS units throughout. "
            "Writes need `Authorization: Bearer <key>` with scope write."
        ),
        lifespan=_lifespan,
    )
    app.state.services = {}
    if settings is not None:
        app.dependency_overrides[get_settings] = lambda: settings
    install_exception_handlers(app)
    for name in _ROUTERS:
        module_name = f"api.{name}"
        if importlib.util.find_spec(module_name) is None:
            continue
        try:
            module = importlib.import_module(module_name)
        except ImportError as error:  # a router whose optional dependency is missing
            log.warning("router %s not loaded: %s", name, error)
            continue
        app.include_router(module.router)
    app.openapi = lambda: _openapi(app)
    return app


def _openapi(app: FastAPI) -> dict:
    """The OpenAPI document, with the API key marked optional on read operations.

    Read operations are those that cannot answer 403 (``_responses.READ``).
    """
    if app.openapi_schema is None:
        from fastapi.openapi.utils import get_openapi

        schema = get_openapi(title=app.title, version=app.version, summary=app.summary,
                             description=app.description, routes=app.routes)
        settings = app.dependency_overrides.get(get_settings, get_settings)()
        for path in schema.get("paths", {}).values():
            for operation in path.values():
                if operation.get("security") and "403" not in operation.get("responses", {}):
                    operation["security"] = [{}, *operation["security"]]
                body = operation.get("requestBody", {})
                if any(media in body.get("content", {}) for media in ("application/x-npy",)):
                    body["description"] += (f" This server's limit: {settings.max_upload_bytes}"
                                            " bytes.")
                    body["x-max-upload-bytes"] = settings.max_upload_bytes
        app.openapi_schema = schema
    return app.openapi_schema
