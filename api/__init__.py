"""Application layer: HTTP service, trial store, jobs, command line, figures.

The only package that composes ``acquisition``, ``velocimetry`` and ``fitting``.
Nothing runs at import time: :func:`create_app` builds the service and
:func:`get_settings` reads the environment when first called. The public names
below are imported on first use, so the ``impactlab`` command starts fast.
"""

from importlib import import_module

from ._version import software_version

_LAZY = {
    "create_app": "._app",
    "install_exception_handlers": "._app",
    "Settings": "._settings",
    "get_settings": "._settings",
    "TrialStore": "._store",
    "process_trial": "._pipeline",
    "fit_stored_trial": "._pipeline",
    "fit_stored_trials": "._pipeline",
    "Conflict": "._errors",
    "InvalidInput": "._errors",
    "NotFound": "._errors",
    "PayloadTooLarge": "._errors",
    "UnsupportedMediaType": "._errors",
}

__all__ = sorted([*_LAZY, "software_version"])


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
