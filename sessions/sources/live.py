"""Live sources from a ``--source`` spec: ``lsl:<name>`` and ``yarp:<port>[,<port>...]``.

For the session runner: ``live_source_config(spec)`` gives the JSON description kept in the
session metadata (so ``resume`` can reopen the same stream) and ``open_live_source(config)``
opens it. ``is_live_spec(spec)`` says whether a spec is one of these.
"""

from __future__ import annotations

from typing import Any

from perception.errors import ConfigError
from perception.constants import SKIN_RATE_HZ


def is_live_spec(spec: str) -> bool:
    return spec.startswith(("lsl:", "yarp:"))


def live_source_config(
    spec: str,
    *,
    yarp_server: str | None = None,
    lsl_parts: tuple[str, ...] | None = None,
    yarp_backend: str = "auto",
    arrays: tuple[str, ...] = (),
) -> dict[str, Any]:
    """``"lsl:sim-skin"`` -> ``{"kind": "lsl", "name": "sim-skin", ...}``; ``"yarp:/icub/skin/..."`` likewise.

    ``arrays``: registered arrays (``perception.layout``) that the YARP ports which are not iCub skin
    ports carry, in order (``"arrays": {port: array}`` in the config)."""
    kind, _, rest = spec.partition(":")
    if kind == "lsl":
        if not rest:
            raise ConfigError("--source lsl:<name> needs the LSL stream name")
        return {"kind": "lsl", "name": rest, "parts": list(lsl_parts) if lsl_parts else None, "realtime": True}
    if kind == "yarp":
        # each live source's modules only when asked for (a YARP source: threads, sockets)
        from sessions.yarp.ports import is_skin_port, resolve_ports

        ports = resolve_ports(rest, arrays=arrays)
        cfg = {"kind": "yarp", "ports": ports, "yarp_server": yarp_server, "backend": yarp_backend, "realtime": True}
        if arrays:
            cfg["arrays"] = dict(zip([p for p in ports if not is_skin_port(p)], arrays))
        return cfg
    raise ConfigError(f"not a live source: {spec!r} (use lsl:<name> or yarp:<port>[,<port>...])")


def open_live_source(config: dict[str, Any], idle_ticks: bool = True):
    """Open the source a ``live_source_config`` describes (for a session: with ``SourceIdle`` ticks
    while the stream is silent, see ``sessions.sources.base``)."""
    if config.get("kind") == "lsl":
        from sessions.sources.lsl_source import LslSource

        return LslSource(name=config["name"], parts=config.get("parts"), idle_ticks=idle_ticks)
    if config.get("kind") == "yarp":
        from sessions.sources.yarp_source import YarpSource

        # YARP announces no rate: the iCub ports' 50 Hz unless the session was told (--rate, an array's)
        return YarpSource(
            config["ports"],
            yarp_server=config.get("yarp_server"),
            backend=config.get("backend", "auto"),
            idle_ticks=idle_ticks,
            arrays=config.get("arrays"),
            rate_hz=float(config.get("nominal_rate_hz") or SKIN_RATE_HZ),
        )
    raise ConfigError(f"not a live source config: {config!r}")
