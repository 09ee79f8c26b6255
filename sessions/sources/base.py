"""The one small interface every skin source implements."""
from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from perception.events import SkinFrame, StreamGap


@runtime_checkable
class SkinSource(Protocol):
    """An iterator of skin frames with a clock, plus ``close()``.

    Attributes:
        parts: the skin parts this source streams (keys of ``constants.SKIN_PART_SIZES``).
        rate_hz: nominal frame rate per part.
        description: one line saying what the source is (recorded in the session metadata).

    Iterating yields ``SkinFrame`` objects in source-time order (frames of several parts
    interleaved) and, for live sources, ``StreamGap`` events where frames were lost and (when
    opened with ``idle_ticks``) a ``SourceIdle`` every poll interval while no frame arrives, so
    that the consumer regains control however long the stream is silent. Iteration
    ends when the source is exhausted or closed. ``clock()`` is the current source time in s
    (what a time cap or a prompt is measured against).
    """

    parts: tuple[str, ...]
    rate_hz: float
    description: str

    def __iter__(self) -> Iterator[SkinFrame | StreamGap]: ...

    def clock(self) -> float: ...

    def close(self) -> None: ...


#: How often a live source opened with ``idle_ticks`` hands control back while no frame arrives, s.
IDLE_POLL_S = 0.2


@dataclass(frozen=True)
class SourceIdle:
    """Not an event: a live source saying that no frame has arrived for ``silent_s`` seconds
    (monotonic clock). It lets the session check for an abort or a stream timeout while the
    stream is down; nothing of it is recorded."""

    silent_s: float


class RecordedPace:
    """Realtime pacing of a recorded source: ``wait(t)`` sleeps until source time ``t`` is due on
    the wall clock (the first frame at once, the rest at their recorded spacing / ``speed``).

    Returns the wall time (``time.time()`` scale) the frame was due, its ``t_receive`` in a live run.
    Sleeps are measured on the monotonic clock, so a wall-clock step cannot stall a replay.
    """

    def __init__(self, speed: float = 1.0):
        self.speed = float(speed)
        self._start: tuple[float, float, float] | None = None  # (source t, monotonic, wall) of frame 1

    def wait(self, t: float) -> float:
        if self._start is None:
            self._start = (float(t), time.monotonic(), time.time())
        t0, mono0, wall0 = self._start
        offset = (float(t) - t0) / self.speed
        delay = mono0 + offset - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        return wall0 + offset


@dataclass(frozen=True)
class LabelledTrial:
    """One labelled trial of a recording replayed as a session (``run --source recorded:``).

    The trial starts at the first frame at or after ``t_start``; a contact counts for it when it
    starts and ends inside ``t_start .. t_end``; at the first frame after ``t_end`` it ends
    forced/undecided if the belief has not crossed the threshold: the recording's labels decide the
    trial boundaries, not the protocol's timing.

    Attributes:
        trial: trial number (1-based, as recorded where the recording numbers its trials).
        instructed: the label (a touch class), or None for an unlabelled stretch (unscored).
        threshold: belief threshold of the trial.
        t_start, t_end: the labelled window, source time s.
    """

    trial: int
    instructed: str | None
    threshold: float
    t_start: float
    t_end: float
