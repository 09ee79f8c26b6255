"""A session served live to Foxglove: the foxglove-sdk WebSocket server on 127.0.0.1.

``McapSink`` mirrors every channel it registers and every message it writes here, so a live
client sees exactly the MCAP's topics, schemas and messages (same bytes, same log times).
Foxglove: Open connection -> Foxglove WebSocket -> ``ws://127.0.0.1:<port>``, then import the
layout ``docs/foxglove/touch_emotion_layout.json``. The SDK queues and sends from its own threads;
a slow or absent client never blocks recording (a failed send is counted, never raised).
"""

from __future__ import annotations

from typing import Any

from perception.errors import RecordingError

DEFAULT_PORT = 8765


class FoxgloveLive:
    """The WebSocket server and its channels (one per MCAP channel).

    Args:
        port: TCP port on 127.0.0.1 (0: any free port; see ``.port``).
        name: server name shown by Foxglove (the session id).
    """

    def __init__(self, port: int = DEFAULT_PORT, name: str = "touch-emotion"):
        import foxglove

        self._foxglove = foxglove
        self._ctx = foxglove.Context()  # never the SDK's global context (other code may log there)
        try:
            self.server = foxglove.start_server(name=name, host="127.0.0.1", port=int(port), context=self._ctx)
        except Exception as e:  # port in use, bad port: before the session starts, one line
            raise RecordingError(f"cannot serve Foxglove on 127.0.0.1:{port}: {e}") from None
        self.port = int(self.server.port)
        self.failed_sends = 0

    def channel(
        self,
        topic: str,
        message_encoding: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        metadata: dict[str, str] | None = None,
    ) -> Any:
        """A live channel matching an MCAP channel."""
        schema = self._foxglove.Schema(name=schema_name, encoding=schema_encoding, data=bytes(schema_data))
        return self._foxglove.Channel(
            topic,
            schema=schema,
            message_encoding=message_encoding,
            context=self._ctx,
            metadata={k: str(v) for k, v in (metadata or {}).items()},
        )

    def send(self, channel: Any, data: bytes, log_time_ns: int) -> None:
        try:
            channel.log(bytes(data), log_time=int(log_time_ns))
        except Exception:  # a live view must never stop the recording
            self.failed_sends += 1

    def close(self) -> None:
        try:
            self.server.stop()
        except Exception:
            pass
