"""Every session event to the recorder and to consumers beside it (e.g. ``lsl_markers.MarkerOutlet``).

The runner knows one recorder (``record(event)``, ``close(status, ...)``); ``EventFanout`` is that
recorder for it, so the stages never learn who else listens. The recorder comes first: what it
raises (a write failure) stops the session as before, and it closes first, so a consumer outlives
the last event it was given.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class EventFanout:
    """``recorder`` plus ``consumers`` (each with ``record(event)`` and ``close()``) as one recorder;
    any other attribute is the recorder's (``failure``, ``foxglove``, ``segment``, ...)."""

    def __init__(self, recorder: Any, consumers: Sequence[Any]) -> None:
        self.recorder = recorder
        self.consumers = tuple(consumers)

    def record(self, event: Any) -> None:
        self.recorder.record(event)
        for consumer in self.consumers:
            consumer.record(event)

    def close(self, *args: Any, **kwargs: Any) -> Any:
        try:
            return self.recorder.close(*args, **kwargs)
        finally:
            for consumer in self.consumers:
                consumer.close()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.recorder, name)
