"""The app factory: settings, exception handlers, one router per resource."""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from api.core import Settings, get_settings, software_version
from api.store import release_server_lock

from ._guards import RequestGuards
from ._handlers import install_exception_handlers
from .routes import ROUTERS

log = logging.getLogger("impactlab.api")


@asynccontextmanager
async def _lifespan(app: FastAPI):
    yield
    for _, runner in list(app.state.services.values()):
        # a thread pool finishes its running jobs; a process pool's workers are
        # left to exit (their jobs go back to the queue for the next server)
        runner.shutdown(wait=runner.settings.job_executor == "thread")
    app.state.services.clear()
    for data_dir in getattr(app.state, "locks", []):
        release_server_lock(data_dir)
    app.state.locks = []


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
        # no OpenTelemetry: FastAPI's per-request checks for a configured provider cost
        # ~0.05 ms of every answer (bench_api.py)
        telemetry={"tracing": False, "metrics": False, "logs": False,
                   "operation_spans": False, "auto_configure": False},
    )
    app.state.services = {}
    if settings is not None:
        app.dependency_overrides[get_settings] = lambda: settings
    install_exception_handlers(app)
    app.add_middleware(RequestGuards,
                       routes=[route for router in ROUTERS for route in router.routes])
    for router in ROUTERS:
        app.include_router(router)
    app.openapi = lambda: _openapi(app)
    return app


def _openapi(app: FastAPI) -> dict:
    """The OpenAPI document, with the API key marked optional on read operations.

    Read operations are those that cannot answer 403 (``_responses.READ``).
    Operations with a JSON body document the body limit (413, ``x-max-json-bytes``).
    """
    if app.openapi_schema is None:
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
                if "application/json" in body.get("content", {}):
                    body["x-max-json-bytes"] = settings.max_json_bytes
                    operation.setdefault("responses", {}).setdefault("413", {
                        "description": (f"JSON body over this server's limit of "
                                        f"{settings.max_json_bytes} bytes (max_json_bytes)."),
                        "content": {"application/json": {
                            "schema": {"$ref": "#/components/schemas/ErrorBody"}}}})
        app.openapi_schema = schema
    return app.openapi_schema
