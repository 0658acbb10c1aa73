"""The HTTP service: the app factory, dependencies (settings, store, auth),
request and response schemas, the one exception-handler module and one
router per resource under ``/api/v1``.

May import every room below it (``core``, ``store``, ``pipeline``, ``jobs``,
``campaign``); nothing imports it but ``api.cli`` (``impactlab serve``).
"""

from ._app import create_app
from ._deps import Config, Reader, Runner, Store, Writer
from ._handlers import install_exception_handlers

__all__ = ["Config", "Reader", "Runner", "Store", "Writer", "create_app",
           "install_exception_handlers"]
