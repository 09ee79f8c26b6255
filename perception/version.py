"""The package's version, in one place: the installed distribution's metadata (pyproject.toml's
``version``), for ``touch-emotion --version``, session.json and every report."""
from __future__ import annotations

from importlib import metadata

DISTRIBUTION = "touch-emotion"


def package_version() -> str:
    """``"0.1.0"``; ``"unknown"`` when the package is used from a checkout that was never installed."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown"
