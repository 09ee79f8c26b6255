"""Pause / resume / abort requests to a running session, from the keyboard thread or a signal."""

from __future__ import annotations

import contextlib
import signal
import threading


class SessionControl:
    """Thread-safe pause / abort / "done" requests (from the keyboard thread or a signal handler).

    ``request_done()`` is the operator's "done" key of a data-collection trial (``take_done()``
    reads and clears it); a deciding session ignores it.
    """

    def __init__(self) -> None:
        self._abort = threading.Event()
        self._pause = threading.Event()
        self._done = threading.Event()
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
