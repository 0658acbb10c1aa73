"""The browser interface to the trial store: pages, the data they need beyond
the JSON API, and vendored assets (uPlot, swagger-ui).

:func:`create_site` is what ``impactlab serve`` runs: the JSON API of
``api.http.create_app`` plus the pages (:func:`install_web`) and /docs served
from the vendored swagger-ui (:func:`install_offline_docs`), so nothing is
loaded from a CDN on an offline lab machine.

Sits beside ``api.http``: may import ``api.core``, ``api.store``,
``api.pipeline``, ``api.jobs``, ``api.campaign`` and ``api.http`` (every such
import is in ``_bridge``); only ``api.cli`` imports it.
"""

from ._bridge import Settings, create_app
from ._docs import install_offline_docs
from ._install import install_web

__all__ = ["create_site", "install_offline_docs", "install_web"]


def create_site(settings: Settings | None = None):
    """The whole service: ``/api/v1``, the browser pages at ``/`` and offline ``/docs``."""
    app = create_app(settings)
    install_web(app)
    install_offline_docs(app)
    return app
