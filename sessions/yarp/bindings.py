"""Starting the official YARP bindings against a given name server without touching the user's
YARP configuration.

``yarp.Network.setNameServerContact`` writes ``yarp_namespace.conf`` and a ``<namespace>.conf``
into the YARP config folder (``~/.config/yarp`` by default), which would change which name server
every later YARP program on the machine uses. With an explicit ``host:port`` we therefore point
``YARP_CONFIG_HOME`` of this process at a private temporary folder first (removed at exit).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path
import socket

from .config import parse_host_port


def import_yarp():
    """``import yarp`` with YARP's info lines silenced (``YARP_QUIET``, read once when the library
    loads): YARP prints them on stdout, which is a command's output (``run --json`` /
    ``collect --json`` would not parse); its warnings and errors still go to stderr. A user's own
    ``YARP_QUIET`` setting is kept."""
    os.environ.setdefault("YARP_QUIET", "1")
    import yarp

    return yarp


def init_bindings(yarp_server: str | None = None):
    """``import yarp``, ``Network.init()`` and, with ``yarp_server`` ("host:port"), use that name server."""
    yarp = import_yarp()

    if yarp_server:
        ns = parse_host_port(yarp_server)
        home = Path(tempfile.mkdtemp(prefix="touch-emotion-yarp-"))
        atexit.register(shutil.rmtree, home, True)
        (home / "yarp.conf").write_text(f"{ns.host} {ns.port} yarp\n")
        os.environ["YARP_CONFIG_HOME"] = str(home)
        if ns.host in ("127.0.0.1", "localhost"):
            # a name server on loopback means a one-machine setup: keep our ports on loopback too
            os.environ.setdefault("YARP_IP", "127.0.0.1")
        yarp.Network.init()
        yarp.Network.setNameServerContact(yarp.Contact(ns.host, ns.port))
    else:
        yarp.Network.init()
    return yarp


def open_port(port, name: str, attempts: int = 5) -> bool:
    """Open the bindings' ``port`` (a BufferedPortVector, RpcServer...) as ``name`` at a TCP port the
    operating system says is free, not the one the name server hands out: yarpserver allocates
    numbers one by one above its own, and on a busy machine another program may hold the next one
    (the open then fails with "address conflict", retried with the same result). A lost race for
    the chosen port is tried again on another. True when open."""
    yarp = import_yarp()
    for _ in range(attempts):
        with socket.socket() as s:
            s.bind(("", 0))
            free = s.getsockname()[1]
        contact = yarp.Contact(name)
        contact.setSocket("tcp", "", free)  # host: YARP's own choice (YARP_IP)
        if port.open(contact, True):
            return True
    return False


def bindings_available() -> tuple[bool, str]:
    """``(True, version)`` when the official YARP bindings import, else ``(False, reason)``."""
    try:
        yarp = import_yarp()
    except Exception as exc:  # ImportError, or an OSError for a missing libACE
        return False, f"{type(exc).__name__}: {exc}"
    return True, str(getattr(yarp, "__version__", "")) or "yarp"
