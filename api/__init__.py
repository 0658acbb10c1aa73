"""Application layer: HTTP service, trial store, jobs, command line, figures.

The only package that composes ``acquisition``, ``velocimetry`` and ``fitting``.
Nothing runs at import time.
"""

from ._version import software_version

__all__ = ["software_version"]
