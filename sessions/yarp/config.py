"""Where the YARP name server is: ``--yarp-server host:port``, else ``yarp.conf`` (docs/icub.md 5.1).

``yarp.conf`` lives in ``$YARP_CONFIG_HOME``, else ``$XDG_CONFIG_HOME/yarp``, else
``~/.config/yarp``. Its first line is ``<ip> <port> [yarp]``. A non-default namespace (``$YARP_NAMESPACE``
or the first line of ``yarp_namespace.conf``) has its own file, the namespace with every
non-alphanumeric character replaced by ``_`` plus ``.conf``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from perception.errors import ConfigError

DEFAULT_NAMESPACE = "/root"


@dataclass(frozen=True)
class NameServer:
    """Address of a YARP name server and where it was found."""

    host: str
    port: int
    origin: str

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def config_dir(env: dict[str, str] | None = None) -> Path:
    """The directory YARP keeps ``yarp.conf`` in (same rule as YARP's ``yarp::conf::dirs``)."""
    env = os.environ if env is None else env
    if env.get("YARP_CONFIG_HOME"):
        return Path(env["YARP_CONFIG_HOME"])
    if env.get("XDG_CONFIG_HOME"):
        return Path(env["XDG_CONFIG_HOME"]) / "yarp"
    return Path(env.get("HOME", str(Path.home()))) / ".config" / "yarp"


def _namespace(folder: Path, env) -> str:
    if env.get("YARP_NAMESPACE"):
        return env["YARP_NAMESPACE"].split()[0]
    ns_file = folder / "yarp_namespace.conf"
    if ns_file.is_file():
        words = ns_file.read_text().split()
        if words:
            return words[0]
    return DEFAULT_NAMESPACE


def parse_host_port(text: str, origin: str = "--yarp-server") -> NameServer:
    """``"host:port"`` -> ``NameServer`` (``ConfigError`` when malformed)."""
    host, sep, port = text.strip().rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"{origin}: expected host:port (e.g. 127.0.0.1:10000), got {text!r}")
    return NameServer(host, int(port), origin)


def find_name_server(yarp_server: str | None = None, env: dict[str, str] | None = None) -> NameServer:
    """The name server to use: ``yarp_server`` ("host:port") if given, else from ``yarp.conf``.

    Raises:
        ConfigError: no ``yarp.conf`` (saying where it was looked for), or one that is malformed.
    """
    if yarp_server:
        return parse_host_port(yarp_server)
    env = os.environ if env is None else env
    folder = config_dir(env)
    ns = _namespace(folder, env)
    name = "yarp.conf" if ns == DEFAULT_NAMESPACE else re.sub(r"[^A-Za-z0-9]", "_", ns) + ".conf"
    path = folder / name
    if not path.is_file():
        raise ConfigError(
            f"no YARP name server configured: {path} does not exist "
            "(run 'yarp conf <ip> <port>', set YARP_CONFIG_HOME, or give --yarp-server host:port)"
        )
    words = path.read_text().split()
    if len(words) < 2 or not words[1].isdigit():
        raise ConfigError(f"{path}: first line must be '<ip> <port> [yarp]', got {' '.join(words[:3])!r}")
    return NameServer(words[0], int(words[1]), str(path))
