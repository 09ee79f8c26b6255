"""iCub skin port names <-> our skin part names (docs/icub.md 1.1), and the port names a
``--source yarp:`` spec names (``resolve_ports``)."""

from __future__ import annotations

import re
from collections.abc import Sequence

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


def is_skin_port(port: str) -> bool:
    """True for an iCub skin port (or bare part name) ``part_from_port`` knows."""
    try:
        part_from_port(port)
    except ConfigError:
        return False
    return True


def resolve_ports(spec: str | Sequence[str], robot: str = "icub", arrays: Sequence[str] = ()) -> list[str]:
    """``"/icub/skin/left_arm_comp,torso"`` -> full port names (a bare part name -> its ``_comp`` port).

    ``arrays``: the registered arrays (``perception.layout``) carried by the ports that are not iCub
    skin ports, one each, in order; without them every port must be an iCub skin port."""
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    ports = []
    for item in (s.strip() for s in items):
        if not item:
            continue
        ports.append(skin_port(item, robot) if item in SKIN_PART_SIZES else item)
        if not arrays:
            part_from_port(ports[-1])  # validates
    if not ports:
        raise ConfigError("no YARP skin port given (e.g. yarp:/icub/skin/left_arm_comp)")
    if arrays:
        others = [p for p in ports if not is_skin_port(p)]
        if len(others) != len(arrays):
            raise ConfigError(
                f"--layout gives {len(arrays)} array(s) for {len(others)} port(s) that are not iCub "
                f"skin ports ({', '.join(others) or 'none'}); give one port per array"
            )
        for p in others:
            if not p.startswith("/") or any(c.isspace() for c in p):
                raise ConfigError(f"not a YARP port name: {p!r} (e.g. /myrobot/tactile)")
    return ports
