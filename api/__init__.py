"""Application layer: HTTP service, trial store, jobs, command line, figures.

The only package that composes ``acquisition``, ``velocimetry`` and
``fitting``. It is cut into rooms with one-way arrows between them
(``docs/architecture.md``; ``tests/test_layering.py`` enforces them)::

    core <- store <- pipeline <- jobs <- campaign <- http <- cli

Nothing runs at import time: :func:`create_app` builds the service and
:func:`get_settings` reads the environment when first called. The names
below are imported from their rooms on first use, so that ``import api.cli``
(the ``impactlab`` command) does not pay for FastAPI, matplotlib and the
whole scientific stack (about 2 s on 2 cores) before it knows the command.
"""

from importlib import import_module

_HOME = {
    "Conflict": "api.core", "InvalidInput": "api.core", "NotFound": "api.core",
    "PayloadTooLarge": "api.core", "UnsupportedMediaType": "api.core", "Settings": "api.core",
    "get_settings": "api.core", "software_version": "api.core",
    "create_app": "api.http", "install_exception_handlers": "api.http",
    "create_site": "api.web",
    "process_trial": "api.pipeline", "fit_stored_trial": "api.pipeline",
    "fit_stored_trials": "api.pipeline", "TrialStore": "api.store",
}

__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name in _HOME:
        value = getattr(import_module(_HOME[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
