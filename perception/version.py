"""The package's version and the software it runs with, in one place: the installed distributions'
metadata (pyproject.toml's ``version``), for ``touch-emotion --version``, session.json (``software``
and the recorder's block), a trained model, a study's dataset descriptions, the LSL markers and
every report."""

from __future__ import annotations

import platform
from importlib import metadata

import numpy as np

DISTRIBUTION = "touch-emotion"


def installed_version(dist: str) -> str:
    """The installed version of the distribution ``dist``; ``"unknown"`` when it is not installed."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"


def package_version() -> str:
    """``"0.1.0"``; ``"unknown"`` when the package is used from a checkout that was never installed."""
    return installed_version(DISTRIBUTION)


def software_versions() -> dict[str, str]:
    """touch-emotion, rerun-sdk, mcap, numpy, python and the platform, by name (session.json ``software``)."""
    return {
        DISTRIBUTION: package_version(),
        "rerun-sdk": installed_version("rerun-sdk"),
        "mcap": installed_version("mcap"),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
