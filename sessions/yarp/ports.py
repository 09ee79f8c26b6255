"""iCub skin port names <-> our skin part names (docs/icub.md 1.1)."""

from __future__ import annotations

import re

from perception.constants import SKIN_PART_SIZES, SKIN_PORT_SUFFIX
from perception.errors import ConfigError

_SUFFIX_TO_PART = {suffix: part for part, suffix in SKIN_PORT_SUFFIX.items()}
_PORT_RE = re.compile(r"^/(?P<robot>[^/]+)/skin/(?P<suffix>[a-z_]+?)(?P<comp>_comp)?$")


def skin_port(part: str, robot: str = "icub") -> str:
    """The compensated port of ``part``, e.g. ``skin_port("left_upper_arm") == "/icub/skin/left_arm_comp"``."""
    if part not in SKIN_PORT_SUFFIX:
        raise ConfigError(f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PORT_SUFFIX)}")
    return f"/{robot}/skin/{SKIN_PORT_SUFFIX[part]}_comp"


def part_from_port(port: str) -> str:
    """Our part name for a skin port (``/icub/skin/left_arm_comp`` -> ``left_upper_arm``).

    Accepts any robot name (``/icub``, ``/icubSim``) and raw or ``_comp`` ports; also accepts a bare
    part name. Raises ``ConfigError`` for anything else.
    """
    if port in SKIN_PART_SIZES:
        return port
    m = _PORT_RE.match(port.strip())
    if not m or m.group("suffix") not in _SUFFIX_TO_PART:
        known = ", ".join(f"/icub/skin/{s}_comp" for s in _SUFFIX_TO_PART)
        raise ConfigError(f"not a known skin port: {port!r} (known: {known})")
    return _SUFFIX_TO_PART[m.group("suffix")]
