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
    """Add the browser interface to an app made by ``api.http.create_app``.

    Parameters
    ----------
    app : FastAPI
        Gets the pages (``/``, ``/trials``, ``/trials/{id}``, ``/campaign``,
        ``/predict``), their read-only data (``/web/api/...``: the trials
        table, a recording's frames and kymograph as PNG, a fit's v(z) samples
        and residuals, a track's HDF5 file, the campaign's numbers) and the
        static files (``/static``). None of them is in the OpenAPI document.

    Notes
    -----
    The pages use the app's own JSON API and auth: a key entered once per
    browser tab is kept in session storage and sent as
    ``Authorization: Bearer <key>``; the ``/web/api`` routes use the API's read
    dependency, so ``require_key_for_reads`` covers them too.

    Examples
    --------
    >>> from api.http import create_app
    >>> app = create_app()
    >>> install_web(app)
    >>> app.url_path_for("trial_page", trial_id="0123456789abcdef")
    '/trials/0123456789abcdef'
    >>> app.url_path_for("static", path="web.css")
    '/static/web.css'
    """
    from ._data import router as data_router
    from ._pages import router as pages_router

    app.include_router(data_router)
    app.include_router(pages_router)
    mount_static(app)
