"""Adding the web interface's routers and static files to an app."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from starlette.routing import Mount

from ._pages import HERE

STATIC_PATH = "/static"


def mount_static(app: FastAPI) -> None:
    """Mount the web interface's static files at /static (once)."""
    if any(isinstance(route, Mount) and route.path == STATIC_PATH for route in app.routes):
        return
    app.mount(STATIC_PATH, StaticFiles(directory=str(HERE / "static")), name="static")


def install_web(app: FastAPI) -> None:
    """Add the browser interface to ``app``: pages at /, /trials, /trials/{id},
    /campaign, /predict, their data at /web/api/..., static files at /static.

    The pages use the app's own JSON API and auth (a key entered once per
    browser session, sent as ``Authorization: Bearer``).
    """
    from ._data import router as data_router
    from ._pages import router as pages_router

    app.include_router(data_router)
    app.include_router(pages_router)
    mount_static(app)
