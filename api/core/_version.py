"""The installed distribution's version, read once from its metadata."""

from importlib import metadata


def software_version() -> str:
    """Return the impactlab version string (``"0+unknown"`` when not installed)."""
    try:
        return metadata.version("impactlab")
    except metadata.PackageNotFoundError:
        return "0+unknown"
