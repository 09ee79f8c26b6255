"""The iCub face over YARP: send the emotion controller's command strings to ``/icub/face/emotions/in``.

Each command (``set all hap``, ``set raw M0B``, ... as built by ``face_renderer.controller``) goes
as one RPC over the text carrier with acknowledgements (``CONNACK``) and must be answered ``[ok]``
(docs/icub.md 4.2, 5.0). A missing port or a dropped connection is retried (re-asking the name
server each time, since a restarted ``emotionInterface`` listens on a new port); when it stays
missing the error says so in one line.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable

from perception.constants import FACE_EMOTIONS_PORT
from sessions.yarp.client import ConnectionLost, PortNotFound, RpcClient, YarpError, query_port
from sessions.yarp.config import find_name_server

#: RPC input of ``emotionInterface --name /icub/face/emotions`` (``/icubSim/face/emotions/in`` in simulation).
DEFAULT_FACE_PORT = FACE_EMOTIONS_PORT


class FaceSinkError(YarpError):
    """The face could not be set (port missing, connection lost, or the command refused)."""


class FaceSink:
    """Shows faces on the robot.

    Args:
        port: the face's RPC port.
        yarp_server: ``"host:port"`` of the name server; default from ``yarp.conf``.
        attempts: tries per command when the port is missing or the connection drops (>= 1).
        retry_delay: first wait between tries, s (doubles each time).
        timeout: time to wait for a reply, s.
        on_status: called with a line for every retry; default prints to stderr.

    Use ``send(commands)`` with a plain list of strings (e.g. ``FaceChange.commands``); it returns
    the replies (``["[ok]"]``) or raises ``FaceSinkError``.
    """

    def __init__(
        self,
        port: str = DEFAULT_FACE_PORT,
        yarp_server: str | None = None,
        attempts: int = 3,
        retry_delay: float = 0.5,
        timeout: float = 2.0,
        on_status: Callable[[str], None] | None = None,
    ) -> None:
        if attempts < 1:
            raise ValueError("attempts must be >= 1")
        self.port = port
        self.name_server = find_name_server(yarp_server)
        self.attempts, self.retry_delay, self.timeout = attempts, retry_delay, timeout
        self.on_status = on_status or (lambda text: print(f"face: {text}", file=sys.stderr, flush=True))
        self._client: RpcClient | None = None
        self.sent: list[tuple[str, str]] = []  # (command, reply), in order

    def _connect(self) -> RpcClient:
        if self._client is None:
            address = query_port(self.port, self.name_server)
            self._client = RpcClient(address, timeout=self.timeout)
        return self._client

    def _drop(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def call(self, command: str) -> str:
        """Send one command; returns the reply (``"[ok]"``)."""
        delay = self.retry_delay
        last: Exception | None = None
        for attempt in range(1, self.attempts + 1):
            try:
                reply = self._connect().call(command)
                break
            except (PortNotFound, ConnectionLost) as exc:
                self._drop()
                last = exc
                if attempt < self.attempts:
                    self.on_status(f"{exc}; retry {attempt}/{self.attempts - 1} in {delay:.2g} s")
                    time.sleep(delay)
                    delay *= 2
            except YarpError as exc:
                self._drop()
                raise FaceSinkError(f"face {self.port}: {exc}") from None
        else:
            hint = " (is emotionInterface running?)" if isinstance(last, PortNotFound) else ""
            raise FaceSinkError(f"cannot set the face with {command!r} after {self.attempts} tries: {last}{hint}")
        self.sent.append((command, reply))
        if reply.strip() != "[ok]":
            raise FaceSinkError(f"face {self.port} refused {command!r}: replied {reply.strip()!r}")
        return reply

    def send(self, commands: Iterable[str]) -> list[str]:
        """Send each command in order; returns the replies."""
        return [self.call(c) for c in commands]

    def close(self) -> None:
        self._drop()

    def __enter__(self) -> FaceSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
