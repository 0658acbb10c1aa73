"""/docs served from vendored swagger-ui-dist assets (works with no network)."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse

SWAGGER_JS = "/static/vendor/swagger-ui/swagger-ui-bundle.js"
SWAGGER_CSS = "/static/vendor/swagger-ui/swagger-ui.css"
SWAGGER_FAVICON = "/static/vendor/swagger-ui/favicon-32x32.png"


def install_offline_docs(app: FastAPI, *, path: str = "/docs") -> None:
    """Serve the interactive API docs at ``path`` from the vendored swagger-ui.

    Parameters
    ----------
    app : FastAPI
        Best created with ``docs_url=None``; a route already at ``path``
        (FastAPI's own /docs, which loads swagger-ui from a CDN) is replaced.
        The static files are mounted if :func:`api.web.install_web` has not
        done it yet.
    path : str, optional
        Where the docs page is served (default ``/docs``).

    Examples
    --------
    >>> from api.http import create_app
    >>> app = create_app()
    >>> install_offline_docs(app)
    >>> [r.endpoint.__name__ for r in app.routes if getattr(r, "path", "") == "/docs"]
    ['swagger_ui']
    """
    from ._install import mount_static

    mount_static(app)
    # FastAPI's own /docs (swagger-ui from a CDN) if the app was made with it
    app.router.routes[:] = [route for route in app.router.routes
                            if getattr(route, "path", None) != path]
    app.docs_url = None
    openapi_url = app.openapi_url or "/openapi.json"

    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url=openapi_url, title=f"{app.title} - API docs",
                                   swagger_js_url=SWAGGER_JS, swagger_css_url=SWAGGER_CSS,
                                   swagger_favicon_url=SWAGGER_FAVICON)

    app.add_api_route(path, swagger_ui, methods=["GET"], include_in_schema=False,
                      response_class=HTMLResponse)
