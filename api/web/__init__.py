"""The browser interface to the trial store: pages, the data they need beyond
the JSON API, and vendored assets (uPlot, swagger-ui).

:func:`install_web` adds it to an app made by ``api.http.create_app``;
:func:`install_offline_docs` serves /docs from the vendored swagger-ui.

Sits beside ``api.http``: may import ``api.core``, ``api.store``,
``api.pipeline``, ``api.jobs``, ``api.campaign`` and ``api.http`` (every such
import is in ``_bridge``); only ``api.cli`` imports it.
"""

from ._docs import install_offline_docs
from ._install import install_web

__all__ = ["install_offline_docs", "install_web"]
