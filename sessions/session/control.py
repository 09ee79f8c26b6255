"""Pause / resume / abort requests to a running session, from the keyboard thread or a signal."""

from __future__ import annotations

import contextlib
import queue
import signal
import threading


class SessionControl:
    """Thread-safe pause / abort / "done" requests (from the keyboard thread or a signal handler).

    ``request_done()`` is the operator's "done" key of a data-collection trial (``take_done()``
    reads and clears it); a deciding session ignores it. ``request_end()`` ends a free session as
    completed (the operator's "end"; a protocol session ignores it: its plan says when it ends).
    ``label(name, key)`` queues the operator's live label of what the participant does
    (``perception.events.LIVE_LABELS``); the runner takes them with ``take_labels()`` at each frame.
    """

    def __init__(self) -> None:
        self._abort = threading.Event()
        self._pause = threading.Event()
        self._done = threading.Event()
        self._end = threading.Event()
        self._labels: queue.SimpleQueue[tuple[str, str]] = queue.SimpleQueue()
        self.abort_reason: str | None = None
        self.abort_signal: int | None = None

    def abort(self, reason: str = "aborted by the operator", signum: int | None = None) -> None:
        if not self._abort.is_set():
            self.abort_reason, self.abort_signal = reason, signum
        self._abort.set()

    def toggle_pause(self) -> None:
        if self._pause.is_set():
            self._pause.clear()
        else:
            self._pause.set()

    def request_done(self) -> None:
        self._done.set()

    def take_done(self) -> bool:
        """True once per "done" request (cleared on reading)."""
        if self._done.is_set():
            self._done.clear()
            return True
        return False

    def request_end(self) -> None:
        self._end.set()

    @property
    def end_requested(self) -> bool:
        return self._end.is_set()

    def label(self, name: str, key: str = "") -> None:
        """Queue a live label (``(label, key)``), stamped by the runner with the current source time."""
        self._labels.put((name, key))

    def take_labels(self) -> list[tuple[str, str]]:
        """The live labels queued since the last call, in order."""
        out = []
        while True:
            try:
                out.append(self._labels.get_nowait())
            except queue.Empty:
                return out

    def set_paused(self, paused: bool) -> None:
        (self._pause.set if paused else self._pause.clear)()

    @property
    def aborted(self) -> bool:
        return self._abort.is_set()

    @property
    def paused(self) -> bool:
        return self._pause.is_set()

    @contextlib.contextmanager
    def signals(self):
        """While inside, SIGINT and SIGTERM request an orderly abort instead of killing the process."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return

        def handler(signum, _frame):
            self.abort(f"aborted by {signal.Signals(signum).name}", signum)

        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)
