"""Showing faces on the robot without ever stalling the skin processing (a worker thread)."""

from __future__ import annotations

import threading
import queue

from perception.events import FaceChange


class FaceRelay:
    """Sends each face to a face sink (e.g. ``sessions.session.face_sink.FaceSink``: the iCub's LED face) from a
    worker thread, so a slow or missing robot face never stalls the skin processing.

    Args:
        sink: anything with ``send(commands)`` (and optionally ``close()``).
        max_pending: faces waiting at most; when full, the oldest waiting face is dropped (only the
            latest face matters to the participant) and counted.

    ``problems()`` returns (and forgets) the one-line errors met since the last call; the runner
    records them as operator notes, and the session goes on.
    """

    def __init__(self, sink, max_pending: int = 4):
        self.sink = sink
        self._q: queue.Queue = queue.Queue(maxsize=max_pending)
        self._problems: list[str] = []
        self._lock = threading.Lock()
        self.sent = 0
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name="face-sink", daemon=True)
        self._thread.start()

    def show(self, face: FaceChange) -> None:
        while True:
            try:
                self._q.put_nowait(tuple(face.commands))
                return
            except queue.Full:
                try:
                    self._q.get_nowait()
                    self.dropped += 1
                except queue.Empty:
                    pass

    def _run(self) -> None:
        while True:
            commands = self._q.get()
            if commands is None:
                return
            try:
                self.sink.send(commands)
                self.sent += 1
            except Exception as exc:  # noqa: BLE001 - a face problem must not end the session
                with self._lock:
                    self._problems.append(f"face not shown on the robot: {exc}")

    def problems(self) -> list[str]:
        with self._lock:
            out, self._problems = self._problems, []
        return out

    def close(self, timeout: float = 5.0) -> None:
        """Let the faces already queued go out (for at most ``timeout`` s), then close the sink."""
        self._q.put(None)
        self._thread.join(timeout)
        close = getattr(self.sink, "close", None)
        if close is not None and not self._thread.is_alive():
            close()
